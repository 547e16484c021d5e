"""Thinking node: Evaluate -> IdentifyNeed -> PlanEvidence -> Collect -> Verify -> UpdateObject.

Owns O_t (published latched) and the thinking strategy Phi_t. Learning (ConstructData, Learn) is
requested from the learning node, evidence from the world and the memory node; every plan,
evidence batch, open-set check and verification is published so that memory and the recorder
keep it.

Two kinds of need are handled: the inputs X_t (accuracy on labelled evidence too low: verify
candidate features) and the outputs Y_t (unlabelled observations the current categories do not
explain: look again, collect more, group, verify, and add a generated category with a model
reselected by validation).

With an `initial_routine` parameter the node also owns A_t and R_t^act and serves PerformTask
(see routine_branch.py): it runs device tasks through an ExecuteActions server, keeps their
executions in memory, and reconstructs a shorter routine from them, verified by repeated
execution before it replaces A_t.
"""

from __future__ import annotations

import base64
import math

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from tli_common import ros_async, topics
from tli_common.conversions import observation_from_msg
from tli_common.features import FeatureSet
from tli_common.node_main import run_node
from tli_common.qos import EVENT_QOS, LATCHED_QOS
from tli_msgs.action import Adapt
from tli_msgs.msg import (CandidateUpdate, Evidence, EvidenceRequest, LabelFeedback,
                          LearningNeed, LearningObjects, LearningPlan, Observation, OpenSetCheck,
                          ThinkingState, VerificationResult)
from tli_msgs.srv import Learn, PlaceObject, Recall, Recognize

from tli_thinking.categories import (category_name, category_verdict, CategoryCriteria,
                                     find_groups, instance_keys, instance_splits, random_groups,
                                     screen_group, split_persistent)

from tli_thinking.convert import (model_from_msg, need_to_msg, objects_from_msg, objects_to_msg,
                                  protocol_to_msg, verdict_to_msg)
from tli_thinking.evidence_policy import context_key, ThinkingMemory
from tli_thinking.objects import LearningObjectSet
from tli_thinking.routine_branch import (declare_routine_parameters, parse_routine_parameter,
                                         RoutineBranch)
from tli_thinking.policy import CandidateBook, random_expansion
from tli_thinking.reasoning import (accuracy, Evaluation, identify_need, identify_output_need,
                                    make_splits, Need, Protocol, screen_candidates, verify)

STRATEGIES = ('proposed', 'fixed', 'random')


class CycleError(RuntimeError):
    """A step of the loop could not be carried out (a service failed or timed out)."""


class ThinkingNode(Node):
    """Runs the thinking-learning loop and owns the learning objects O_t."""

    def __init__(self, **kwargs) -> None:
        super().__init__('thinking_node', **kwargs)
        self._declare_parameters()
        gp = self.get_parameter
        self._strategy = gp('strategy').value
        if self._strategy not in STRATEGIES:
            raise ValueError(f'strategy {self._strategy!r} is not one of {STRATEGIES}')
        self._seed = int(gp('seed').value)
        self._rng = np.random.default_rng(self._seed)
        self._protocol = Protocol(
            repeats=int(gp('verify_repeats').value),
            holdout_fraction=float(gp('verify_holdout_fraction').value),
            min_improvement=float(gp('min_improvement').value),
            min_win_fraction=float(gp('min_win_fraction').value),
            confidence=float(gp('confidence').value),
            use_fresh_holdout=int(gp('holdout_batch').value) > 0)
        try:
            initial_features = tuple(gp('initial_features').value)
        except ParameterUninitializedException:   # a robot without recognition (device tasks)
            initial_features = ()
        self._objects = LearningObjectSet(input_features=initial_features)
        self._book = CandidateBook(regrowth=float(gp('reverify_growth').value))
        # Phi_t (and O_t, the kept rejections) survive a restart in the state file.
        self._state_file = str(gp('state_file').value)
        self._memory = ThinkingMemory.load(self._state_file) if self._state_file \
            else ThinkingMemory()
        restored = self._restore()
        self._timeout = float(gp('service_timeout').value)
        self._phase = ThinkingState.PHASE_IDLE
        self._need: Need | None = None
        self._score = float('nan')
        self._cycles = 0
        self._accepted = 0
        self._rejected = 0
        self._cost = 0.0
        self._plan_id = ''
        self._pending: list[str] = []
        self._busy = False
        self._last_evaluated_size = -1
        self._last_total = -1
        self._observed: set[str] = set()   # episode ids perception has published
        self._open_set = bool(gp('open_set').value)
        self._criteria = CategoryCriteria(
            min_instances=int(gp('category_min_instances').value),
            min_view_consistency=float(gp('category_min_view_consistency').value),
            min_sources=int(gp('category_min_sources').value),
            min_stability=float(gp('category_min_stability').value),
            max_spread_ratio=float(gp('category_max_spread_ratio').value),
            min_new_recall=float(gp('category_min_recall').value),
            max_forgetting=float(gp('category_max_forgetting').value))
        self._views: dict[str, str] = {}     # other-view episode -> the episode it shows again
        self._source_of: dict[str, str] = {}  # episode -> evidence it was collected as
        self._examined: set[str] = set()     # unexplained episodes already judged
        self._rejected_groups: dict[str, int] = {}  # rejected group -> pool size at rejection
        self._unexplained: set[str] = set()          # of the last open-set check ...
        self._checked: dict[str, FeatureSet] = {}     # ... and the observations it judged

        self._pub_plan = self.create_publisher(LearningPlan, topics.PLANS, EVENT_QOS)
        self._pub_evidence = self.create_publisher(Evidence, topics.EVIDENCE, EVENT_QOS)
        self._pub_verification = self.create_publisher(
            VerificationResult, topics.VERIFICATIONS, EVENT_QOS)
        self._pub_objects = self.create_publisher(
            LearningObjects, topics.LEARNING_OBJECTS, LATCHED_QOS)
        self._pub_state = self.create_publisher(ThinkingState, topics.THINKING_STATE, LATCHED_QOS)
        self.create_subscription(Observation, topics.OBSERVATIONS,
                                 lambda m: self._observed.add(m.episode_id), EVENT_QOS)
        self._pub_open_set = self.create_publisher(OpenSetCheck, topics.OPEN_SET_CHECKS,
                                                   EVENT_QOS)
        self._pub_label = self.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)
        # Learning publishes the candidates it trains; thinking the categories it forms.
        self._pub_candidate = self.create_publisher(CandidateUpdate, topics.CANDIDATES,
                                                    EVENT_QOS)
        self._learn_client = self.create_client(Learn, topics.LEARN)
        self._recall = self.create_client(Recall, topics.RECALL)
        self._recognize = self.create_client(Recognize, topics.RECOGNIZE)
        self._place = self.create_client(PlaceObject, topics.PLACE_OBJECT)
        self._adapt_server = ActionServer(
            self, Adapt, topics.ADAPT, execute_callback=self._execute_adapt,
            goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT)
        self.routines: RoutineBranch | None = None
        if gp('initial_routine').value:
            initial = parse_routine_parameter(gp('initial_routine').value)
            if not restored:
                self._objects = self._objects.with_initial_routine(initial)
            self.routines = RoutineBranch(
                self, initial, gp('routine_strategy').value or self._strategy, self._seed,
                lambda: self._objects, self._replace_objects)
        if gp('autonomous').value:
            self._timer = self.create_timer(float(gp('autonomous_period').value), self._on_timer)
        self._publish_objects()
        self._publish_state()
        self.get_logger().info(
            f'thinking with strategy {self._strategy!r}, X_0={list(self._objects.input_features)}'
            + (f'; restored O_t revision {self._objects.revision} and Phi_t '
               f'({len(self._memory.sources.preferences())} preferences) from '
               f'{self._state_file}' if restored else ''))

    # ------------------------------------------------------------------ parameters
    def _declare_parameters(self) -> None:
        def d(text: str, read_only: bool = False) -> ParameterDescriptor:
            return ParameterDescriptor(description=text, read_only=read_only)

        declare_routine_parameters(self)
        self.declare_parameter('strategy', 'proposed', d(
            f'thinking strategy: {", ".join(STRATEGIES)} (fixed and random are the paper '
            'baselines)', read_only=True))
        self.declare_parameter('initial_features', Parameter.Type.STRING_ARRAY, d(
            'X_0: the input features active at start (unset: none)', read_only=True))
        self.declare_parameter('seed', 0, d('seed of every random choice', read_only=True))
        self.declare_parameter('state_file', '', d(
            'JSON file keeping Phi_t, O_t and the kept rejections across restarts '
            "('': nothing kept; delete the file to reset)", read_only=True))
        self.declare_parameter('sufficient_accuracy', 0.9, d(
            'cross-validated accuracy at which the current objects count as sufficient'))
        self.declare_parameter('min_samples', 12, d('labelled episodes needed before evaluating'))
        self.declare_parameter('cv_folds', 5, d('folds of the evaluation cross-validation'))
        self.declare_parameter('evidence_batch', 40, d('world episodes collected as training '
                                                      'evidence per plan'))
        self.declare_parameter('holdout_batch', 20, d('fresh world episodes held out for '
                                                     'verification per plan (0: none)'))
        self.declare_parameter('verify_repeats', 5, d('repeated train/check splits in Verify'))
        self.declare_parameter('verify_holdout_fraction', 0.3, d('check fraction per split'))
        self.declare_parameter('min_improvement', 0.03, d('minimum accuracy gain to accept'))
        self.declare_parameter('min_win_fraction', 0.8, d('fraction of repeats a candidate '
                                                         'must win'))
        self.declare_parameter('confidence', 0.95, d('one-sided confidence of the gain bound'))
        self.declare_parameter('reverify_growth', 2.0, d(
            'a rejected candidate is re-verified once labelled evidence grew by this factor'))
        self.declare_parameter('preference_weight', 0.05, d(
            'influence of the learned preference (Phi_t) when candidates are ranked'))
        self.declare_parameter('max_cycles', 6, d('default cycle limit of one Adapt goal'))
        self.declare_parameter('service_timeout', 30.0, d('[s] timeout of each service call'))
        self.declare_parameter('collect_timeout', 10.0, d(
            '[s] how long to wait for collected episodes to reach memory'))
        self.declare_parameter('max_outstanding', 8, d(
            'flow control: episodes requested from the world but not yet observed'))
        self.declare_parameter('autonomous', False, d(
            'run a cycle by itself whenever enough new labelled evidence arrived'))
        self.declare_parameter('autonomous_period', 1.0, d('[s] autonomous check period'))
        self.declare_parameter('evaluate_every', 20, d(
            'autonomous mode: new episodes between two evaluations'))
        self.declare_parameter('open_set', True, d(
            'judge whether unlabelled observations are explained by Y_t (false: closed set)',
            read_only=True))
        self.declare_parameter('min_unexplained', 3, d(
            'unexamined unexplained observations needed before a new category is considered'))
        self.declare_parameter('review_limit', 60, d(
            'most other views requested per plan (one per unexplained observation)'))
        self.declare_parameter('category_min_instances', 6, d(
            'distinct object instances a new category needs', read_only=True))
        self.declare_parameter('category_min_view_consistency', 0.7, d(
            'share of instances whose views all fall into the group (a glitched view of '
            'one instance falls outside it)', read_only=True))
        self.declare_parameter('category_min_sources', 2, d(
            "evidence sources (before the plan, the plan's new episodes) a category must "
            'recur in', read_only=True))
        self.declare_parameter('category_min_stability', 0.75, d(
            'mean best Jaccard of the group over subsampled re-clusterings', read_only=True))
        self.declare_parameter('category_max_spread_ratio', 2.0, d(
            'group spread over the median spread of the known categories', read_only=True))
        self.declare_parameter('category_min_recall', 0.9, d(
            'held-out members the candidate model must call the new category', read_only=True))
        self.declare_parameter('category_max_forgetting', 0.05, d(
            'allowed mean loss of held-out accuracy on the known categories (one error in a '
            'check split of 14 known episodes is 0.07)', read_only=True))

    # ------------------------------------------------------------------ publishing
    def _replace_objects(self, objects: LearningObjectSet) -> None:
        self._objects = objects
        self._publish_objects()

    def _stamp(self):
        return self.get_clock().now().to_msg()

    def _publish_objects(self) -> None:
        msg = objects_to_msg(self._objects)
        msg.header.stamp = self._stamp()
        self._save_state()
        self._pub_objects.publish(msg)

    def _restore(self) -> bool:
        """O_t and the kept rejections from the state file's last save (False: nothing)."""
        saved = self._memory.extra.get('objects')
        if not saved:
            return False
        msg = deserialize_message(base64.b64decode(saved), LearningObjects)
        self._objects = objects_from_msg(msg)
        self._book.rejected_ = {str(k): int(v)
                                for k, v in self._memory.extra.get('rejected', {}).items()}
        return True

    def _save_state(self) -> None:
        """Write Phi_t, O_t and the kept rejections (atomically) before O_t is published: what
        the graph has been told survives a kill."""
        if not self._state_file:
            return
        self._memory.extra['objects'] = base64.b64encode(
            serialize_message(objects_to_msg(self._objects))).decode()
        self._memory.extra['rejected'] = dict(self._book.rejected_)
        self._memory.save(self._state_file)

    def _input_context(self) -> str:
        return context_key('inputs', self._need.kind if self._need else 'insufficient_accuracy')

    def _input_preferences(self, names) -> dict[str, float]:
        context = self._input_context()
        return {n: self._memory.sources.mean(context, n) for n in names}

    def _publish_state(self) -> None:
        prefs = self._memory.sources.preferences()
        rejected_at = {**self._book.rejected_, **self._rejected_groups}
        if self.routines is not None:   # routine candidates: executions in the history then
            rejected_at.update({k: n for k, (_, n) in self.routines.rejected.items()})
        rejected = sorted(rejected_at)
        msg = ThinkingState(
            phase=self._phase, strategy=self._strategy, active_plan_id=self._plan_id,
            need=need_to_msg(self._need), evaluated_score=self._score, cycles=self._cycles,
            accepted_updates=self._accepted, rejected_updates=self._rejected,
            evidence_cost=self._cost, pending_candidates=list(self._pending),
            rejected_candidates=rejected,
            rejected_at_evidence=[rejected_at[n] for n in rejected],
            preference_keys=list(prefs), preference_values=list(prefs.values()))
        msg.header.stamp = self._stamp()
        self._pub_state.publish(msg)

    def _set_phase(self, phase: int, goal_handle=None, detail: str = '') -> None:
        self._phase = phase
        self._publish_state()
        if goal_handle is not None:
            goal_handle.publish_feedback(Adapt.Feedback(phase=phase, plan_id=self._plan_id,
                                                        detail=detail))

    # ------------------------------------------------------------------ triggers
    def _on_goal(self, _goal) -> GoalResponse:
        if self._busy:
            self.get_logger().warning('Adapt goal rejected: a cycle is already in progress')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute_adapt(self, goal_handle) -> Adapt.Result:
        result = Adapt.Result()
        if self._busy:
            goal_handle.abort()
            result.message = 'a cycle is already in progress'
            return result
        max_cycles = goal_handle.request.max_cycles or int(self.get_parameter('max_cycles').value)
        self._busy = True
        try:
            for _ in range(max_cycles):
                if goal_handle.is_cancel_requested:
                    goal_handle.canceled()
                    result.message = 'cancelled'
                    return self._fill_result(result)
                if not await self._cycle(goal_handle):
                    break
            goal_handle.succeed()
            result.success = True
            result.message = 'objects sufficient' if self._need is None else (
                'stopped with an open need: ' + self._need.description)
        except (CycleError, TimeoutError, ValueError) as exc:
            self.get_logger().error(f'adaptation cycle failed: {exc}')
            goal_handle.abort()
            result.message = str(exc)
        finally:
            self._busy = False
            self._set_phase(ThinkingState.PHASE_IDLE)
        return self._fill_result(result)

    def _fill_result(self, result: Adapt.Result) -> Adapt.Result:
        result.cycles = self._cycles
        result.accepted_updates = self._accepted
        result.rejected_updates = self._rejected
        result.revision = self._objects.revision
        result.evaluated_score = self._score
        return result

    def _on_timer(self) -> None:
        # The check awaits services, so it runs as an executor task: a coroutine callback would
        # hold this node's callback group, and with it the service responses it waits for.
        if not self._busy:
            self._busy = True
            self.executor.create_task(self._autonomous_check())

    async def _autonomous_check(self) -> None:
        ran = False
        try:
            every = int(self.get_parameter('evaluate_every').value)
            response = await self._call(self._recall, Recall.Request(
                kind=Recall.Request.KIND_OBSERVATIONS, labelled_only=True, max_results=1))
            grown = int(response.total_observations) - max(self._last_total, 0)
            if grown < every:
                return
            self._last_total = int(response.total_observations)
            ran = True
            while await self._cycle(None):
                pass
        except (CycleError, TimeoutError, ValueError) as exc:
            self.get_logger().error(f'autonomous cycle failed: {exc}')
        finally:
            self._busy = False
            if ran:
                self._set_phase(ThinkingState.PHASE_IDLE)

    # ------------------------------------------------------------------ service helpers
    async def _call(self, client, request):
        response = await ros_async.call(self, client, request, self._timeout)
        if hasattr(response, 'success') and not response.success:
            raise CycleError(f'{client.srv_name}: {response.message}')
        return response

    async def _recall_labelled(self) -> list[FeatureSet]:
        response = await self._call(self._recall, Recall.Request(
            kind=Recall.Request.KIND_OBSERVATIONS, labelled_only=True))
        samples = []
        for msg, label in zip(response.observations, response.labels):
            try:
                samples.append(observation_from_msg(msg, label))
            except ValueError as exc:
                self.get_logger().warning(f'ignoring a recalled observation: {exc}')
        return samples

    async def _learn(self, features, train_ids, check_ids=(), cv_folds=0, candidate_id='',
                     changed=(), operation=CandidateUpdate.OP_REPLACE_MODEL, publish=False,
                     evidence_ids=(), seed=None, model_type=None, select_model_type=False,
                     assigned: dict[str, str] | None = None) -> Learn.Response:
        assigned = assigned or {}
        request = Learn.Request(
            plan_id=self._plan_id, candidate_id=candidate_id, operation=operation,
            features=list(features), changed_features=list(changed),
            train_episode_ids=list(train_ids), check_episode_ids=list(check_ids),
            evidence_ids=list(evidence_ids), cv_folds=cv_folds,
            seed=self._seed if seed is None else seed, publish_candidate=publish,
            model_type=self._objects.model.model_type if model_type is None else model_type,
            select_model_type=select_model_type,
            assigned_episode_ids=list(assigned), assigned_labels=list(assigned.values()))
        return await self._call(self._learn_client, request)

    # ------------------------------------------------------------------ the loop
    async def _cycle(self, goal_handle) -> bool:
        """One pass of the loop. Returns True when an update was accepted (evaluate again)."""
        self._cycles += 1
        cycle_seed = self._seed * 1000 + self._cycles
        self._plan_id = ''
        self._pending = []

        # Evaluate: q_t from cross-validation of the current objects on the labelled evidence.
        self._set_phase(ThinkingState.PHASE_EVALUATE, goal_handle)
        samples = await self._recall_labelled()
        self._last_evaluated_size = len(samples)
        if not samples:
            self._need = None
            return False
        offered = set.intersection(*(set(s.features) for s in samples))
        self._objects = self._objects.with_offered(offered)
        missing = [f for f in self._objects.input_features if f not in offered]
        if missing:
            raise CycleError(f'active features {missing} are not in the observations '
                             f'(observed: {sorted(offered)})')
        evaluation, model = await self._evaluate(samples, cycle_seed)
        self._score = evaluation.accuracy
        self._adopt_model(model, evaluation.accuracy)

        # IdentifyNeed.
        self._set_phase(ThinkingState.PHASE_IDENTIFY_NEED, goal_handle)
        candidates = self._book.eligible(sorted(offered - set(self._objects.input_features)),
                                         len(samples))
        need = identify_need(evaluation, self._objects.input_features, candidates,
                             float(self.get_parameter('sufficient_accuracy').value),
                             int(self.get_parameter('min_samples').value))
        if self._strategy == 'fixed':
            need = None  # the fixed baseline never changes its inputs
        if need is None and self._open_set and self._objects.model.model_id:
            need = await self._identify_output_need()
            if need is not None:
                self._need = need
                if self._strategy == 'fixed':
                    # Open-set detection only: the need is reported, the objects stay.
                    self._publish_state()
                    return False
                return await self._adapt_outputs(need, samples, cycle_seed, goal_handle)
        self._need = need
        if need is None:
            self._publish_state()
            return False

        # PlanEvidence.
        self._set_phase(ThinkingState.PHASE_PLAN_EVIDENCE, goal_handle)
        plan = self._plan(need, samples, evaluation, candidates, cycle_seed)
        self._pub_plan.publish(plan)

        # Collect.
        self._set_phase(ThinkingState.PHASE_COLLECT, goal_handle, f'{len(plan.evidence)} batches')
        batches = []
        for request in plan.evidence:
            batches.append(await self._collect(request))
        train_ids = [s.episode_id for s in samples]
        evidence_ids = []
        holdout_ids: list[str] = []
        for request, (evidence_id, ids) in zip(plan.evidence, batches):
            evidence_ids.append(evidence_id)
            if request.purpose == EvidenceRequest.PURPOSE_HOLDOUT:
                holdout_ids.extend(ids)
            else:
                train_ids.extend(ids)
        everything = await self._recall_labelled()
        held_out = set(holdout_ids)
        pool = [s for s in everything if s.episode_id not in held_out]
        labels = {s.episode_id: s.label for s in everything}
        # Only labelled episodes can verify an input change (the teacher may not know some).
        holdout_ids = [i for i in holdout_ids if i in labels]

        if self._strategy == 'random':
            return await self._expand_unverified(list(plan.candidate_features), pool,
                                                 evidence_ids, goal_handle)
        return await self._verify_in_order(list(plan.candidate_features), pool, holdout_ids,
                                           labels, evidence_ids, cycle_seed, goal_handle)

    async def _evaluate(self, samples: list[FeatureSet], seed: int):
        folds = int(self.get_parameter('cv_folds').value)
        response = await self._learn(self._objects.input_features,
                                     [s.episode_id for s in samples], cv_folds=folds,
                                     candidate_id=f'eval-{self._cycles}', seed=seed)
        classes = tuple(response.classes)
        n = len(classes)
        confusion = (np.asarray(response.confusion, dtype=float).reshape(n, n)
                     if n and len(response.confusion) == n * n else np.zeros((n, n)))
        evaluation = Evaluation(accuracy=float(response.cv_accuracy), classes=classes,
                                confusion=confusion, samples=len(samples))
        return evaluation, response.candidate.model

    def _adopt_model(self, model_msg, reliability: float) -> None:
        """Refresh M_t with the model trained on all labelled evidence for the current X_t."""
        model = model_from_msg(model_msg)
        if model.model_id and model.model_id != self._objects.model.model_id:
            self._objects = self._objects.with_model(
                model, reliability if math.isfinite(reliability) else 0.0)
            self._publish_objects()

    def _plan(self, need: Need, samples, evaluation: Evaluation, candidates, seed) -> LearningPlan:
        gp = self.get_parameter
        self._plan_id = f'plan-{self._seed}-{self._cycles}'
        plan = LearningPlan(plan_id=self._plan_id, strategy=self._strategy,
                            need=need_to_msg(need), target=need.component)
        plan.header.stamp = self._stamp()
        if self._strategy == 'random':
            chosen = random_expansion(candidates, self._rng)
            plan.candidate_features = chosen
            plan.candidate_scores = [float('nan')] * len(chosen)
            plan.evidence = [EvidenceRequest(
                source=EvidenceRequest.SOURCE_WORLD, count=int(gp('evidence_batch').value),
                purpose=EvidenceRequest.PURPOSE_TRAIN, labelled=True,
                description='training material for the expanded feature set')]
            self._pending = list(chosen)
            return plan
        ranked = screen_candidates(samples, candidates, evaluation.confused_classes(), seed,
                                   self._input_preferences(candidates),
                                   float(gp('preference_weight').value))
        plan.candidate_features = [name for name, _ in ranked]
        plan.candidate_scores = [score for _, score in ranked]
        plan.evidence = [EvidenceRequest(
            source=EvidenceRequest.SOURCE_WORLD, count=int(gp('evidence_batch').value),
            purpose=EvidenceRequest.PURPOSE_TRAIN, labelled=True,
            description='more labelled episodes, all candidate features observed')]
        if self._protocol.use_fresh_holdout:
            plan.evidence.append(EvidenceRequest(
                source=EvidenceRequest.SOURCE_WORLD, count=int(gp('holdout_batch').value),
                purpose=EvidenceRequest.PURPOSE_HOLDOUT, labelled=True,
                description='fresh episodes never used for training, to verify on'))
        plan.verification = protocol_to_msg(self._protocol)
        self._pending = list(plan.candidate_features)
        return plan

    async def _collect(self, request: EvidenceRequest) -> tuple[str, list[str]]:
        """Collect: episodes from the world (new ones, or other views of earlier ones),
        confirmed to be in memory (with their label when the world said one follows)."""
        ids: list[str] = []
        labelled: set[str] = set()
        revisit_of: dict[str, str] = {}
        limit = int(self.get_parameter('max_outstanding').value)
        timeout = float(self.get_parameter('collect_timeout').value)
        targets = list(request.episode_ids) or [''] * request.count
        for target in targets:
            await ros_async.wait_until(
                self, lambda: sum(i not in self._observed for i in ids) < limit, timeout)
            response = await ros_async.call(
                self, self._place, PlaceObject.Request(provide_label=request.labelled,
                                                       revisit_episode_id=target),
                self._timeout)
            if not response.success:
                self.get_logger().warning(f'world could not present an object: '
                                          f'{response.message}')
                continue
            ids.append(response.episode_id)
            if response.labelled:
                labelled.add(response.episode_id)
            if target:
                revisit_of[response.episode_id] = target
        wanted = set(ids)
        present: set[str] = set()

        async def arrived() -> bool:
            response = await self._call(self._recall, Recall.Request(
                kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=sorted(wanted - present)))
            present.update(m.episode_id for m, label in zip(response.observations,
                                                            response.labels)
                           if label or m.episode_id not in labelled)
            return present >= wanted

        deadline = self.get_parameter('collect_timeout').value
        waited = 0.0
        while not await arrived() and waited < deadline:
            await ros_async.sleep(self, 0.02)
            waited += 0.02
        lost = sorted(wanted - present)
        if lost:
            self.get_logger().warning(f'{len(lost)} collected episodes never reached memory '
                                      f'(rejected by perception?): {lost[:5]}')
        ids = [i for i in ids if i in present]
        kind = 'views' if request.episode_ids else ('holdout' if request.purpose else 'train')
        evidence_id = f'{self._plan_id}-{kind}'
        msg = Evidence(evidence_id=evidence_id, plan_id=self._plan_id, source=request.source,
                       purpose=request.purpose, episode_ids=ids, cost=float(len(targets)),
                       revisit_of=[revisit_of[i] for i in ids] if revisit_of else [])
        msg.header.stamp = self._stamp()
        self._pub_evidence.publish(msg)
        self._cost += float(len(targets))
        self._views.update({i: revisit_of[i] for i in ids if i in revisit_of})
        for i in ids:
            self._source_of.setdefault(i, evidence_id)
        return evidence_id, ids

    async def _verify_in_order(self, ranked: list[str], pool: list[FeatureSet],
                               holdout_ids: list[str], labels: dict[str, str],
                               evidence_ids: list[str], seed: int, goal_handle) -> bool:
        active = list(self._objects.input_features)
        pool_ids = [s.episode_id for s in pool]
        pool_labels = [s.label for s in pool]
        for name in ranked:
            candidate_id = f'{self._plan_id}-add-{name}'
            self._set_phase(ThinkingState.PHASE_LEARN, goal_handle, candidate_id)
            splits = make_splits(pool_ids, pool_labels, self._protocol.repeats,
                                 self._protocol.holdout_fraction, seed)
            base_scores, cand_scores = [], []
            for k, (train, check) in enumerate(splits):
                for features, scores in ((active, base_scores), (active + [name], cand_scores)):
                    r = await self._learn(features, train, check, seed=seed + k)
                    scores.append(accuracy(list(r.check_predictions),
                                           [labels[e] for e in r.check_episode_ids]))
            self._set_phase(ThinkingState.PHASE_VERIFY, goal_handle, candidate_id)
            hb = hc = float('nan')
            final = None
            if holdout_ids:
                rb = await self._learn(active, pool_ids, holdout_ids, seed=seed)
                hb = accuracy(list(rb.check_predictions),
                              [labels[e] for e in rb.check_episode_ids])
                final = await self._learn(
                    active + [name], pool_ids, holdout_ids, candidate_id=candidate_id,
                    changed=[name], operation=CandidateUpdate.OP_ADD_INPUT_FEATURES,
                    publish=True, evidence_ids=evidence_ids, seed=seed)
                hc = accuracy(list(final.check_predictions),
                              [labels[e] for e in final.check_episode_ids])
            verdict = verify(base_scores, cand_scores, self._protocol, hb, hc)
            result = verdict_to_msg(verdict, candidate_id, self._plan_id, evidence_ids)
            result.header.stamp = self._stamp()
            self._pub_verification.publish(result)
            self._memory.sources.update(self._input_context(), name, verdict.accepted)
            self._save_state()
            self._pending = [p for p in self._pending if p != name]
            if verdict.accepted:
                self._accepted += 1
                self._book.accept(name)
                self._set_phase(ThinkingState.PHASE_UPDATE, goal_handle, candidate_id)
                self._objects = self._objects.with_inputs(tuple(active + [name]), candidate_id)
                if final is not None:
                    self._objects = self._objects.with_model(
                        model_from_msg(final.candidate.model), hc, candidate_id)
                self._publish_objects()
                self.get_logger().info(f'accepted {candidate_id}: {verdict.reason}')
                return True
            self._rejected += 1
            self._book.reject(name, len(pool_ids))
            self.get_logger().info(f'rejected {candidate_id}: {verdict.reason}')
            self._publish_state()
        return False

    async def _expand_unverified(self, chosen: list[str], pool: list[FeatureSet],
                                 evidence_ids: list[str], goal_handle) -> bool:
        """The random-expansion baseline: adopt the chosen features without verification."""
        if not chosen:
            return False
        candidate_id = f'{self._plan_id}-add-{"+".join(chosen)}'
        self._set_phase(ThinkingState.PHASE_LEARN, goal_handle, candidate_id)
        features = list(self._objects.input_features) + chosen
        response = await self._learn(features, [s.episode_id for s in pool], cv_folds=0,
                                     candidate_id=candidate_id, changed=chosen,
                                     operation=CandidateUpdate.OP_ADD_INPUT_FEATURES,
                                     publish=True, evidence_ids=evidence_ids)
        self._set_phase(ThinkingState.PHASE_UPDATE, goal_handle, candidate_id)
        self._accepted += len(chosen)
        self._objects = self._objects.with_inputs(tuple(features), candidate_id)
        model = model_from_msg(response.candidate.model)
        self._objects = self._objects.with_model(model, model.validation_score, candidate_id)
        self._pending = []
        self._publish_objects()
        self._need = None
        return False

    # ------------------------------------------------------------------ outputs Y_t
    async def _open_set_check(self) -> tuple[set[str], dict[str, FeatureSet]]:
        """Open-set evaluation of every unlabelled observation in memory with M_t.

        Returns the unexplained episode ids and the checked observations; the check is
        published (and so recorded). Observations M_t cannot read (a missing feature, NaN) are
        logged and left out.
        """
        response = await self._call(self._recall, Recall.Request(
            kind=Recall.Request.KIND_OBSERVATIONS))
        msgs, sets = [], {}
        needed = set(self._objects.model.input_features)
        for msg, label in zip(response.observations, response.labels):
            if label:
                continue
            try:
                fs = observation_from_msg(msg)
            except ValueError as exc:
                self.get_logger().warning(f'open-set check skips an observation: {exc}')
                continue
            if not needed <= set(fs.features):
                self.get_logger().warning(
                    f'open-set check skips {fs.episode_id}: it lacks '
                    f'{sorted(needed - set(fs.features))}')
                continue
            msgs.append(msg)
            sets[fs.episode_id] = fs
        if not msgs:
            return set(), {}
        answer = await self._call(self._recognize, Recognize.Request(
            observations=msgs, model_id=self._objects.model.model_id, open_set=True))
        ids = [m.episode_id for m in msgs]
        report = OpenSetCheck(model_id=answer.model_id, outputs=list(self._objects.outputs),
                              episode_ids=ids, novelty_scores=list(answer.novelty_scores),
                              explained=list(answer.explained),
                              threshold=float(answer.novelty_threshold))
        report.header.stamp = self._stamp()
        self._pub_open_set.publish(report)
        unexplained = {e for e, ok in zip(ids, answer.explained) if not ok}
        self._unexplained, self._checked = unexplained, sets
        return unexplained, sets

    async def _identify_output_need(self) -> Need | None:
        unexplained, checked = await self._open_set_check()
        fresh = unexplained - self._examined
        return identify_output_need(len(unexplained), len(fresh), len(checked),
                                    self._objects.outputs,
                                    int(self.get_parameter('min_unexplained').value))

    def _output_plan(self, need: Need, views: list[str]) -> LearningPlan:
        self._plan_id = f'plan-{self._seed}-{self._cycles}'
        plan = LearningPlan(plan_id=self._plan_id, strategy=self._strategy,
                            need=need_to_msg(need), target=LearningNeed.COMPONENT_OUTPUTS)
        plan.header.stamp = self._stamp()
        world, memory = EvidenceRequest.SOURCE_WORLD, EvidenceRequest.SOURCE_MEMORY
        train = EvidenceRequest.PURPOSE_TRAIN
        plan.evidence = [
            EvidenceRequest(source=world, purpose=train, labelled=False,
                            count=int(self.get_parameter('evidence_batch').value),
                            description='more unlabelled episodes: does the unexplained kind '
                                        'recur, and in how many instances?'),
            EvidenceRequest(source=world, purpose=train, count=len(views), episode_ids=views,
                            labelled=False,
                            description='another view of every unexplained observation: a '
                                        'transient anomaly does not persist (the list grows '
                                        'with the unexplained episodes of the new batch)'),
            EvidenceRequest(source=memory, purpose=train, count=0,
                            description='the labelled known categories, to compare the groups '
                                        'with and to check for forgetting')]
        plan.verification = protocol_to_msg(self._protocol)
        return plan

    def _needs_view(self, unexplained: set[str]) -> list[str]:
        seen = set(self._views.values()) | set(self._views)
        limit = int(self.get_parameter('review_limit').value)
        return sorted(e for e in unexplained if e not in seen)[:limit]

    async def _adapt_outputs(self, need: Need, samples: list[FeatureSet], seed: int,
                             goal_handle) -> bool:
        """PlanEvidence -> Collect -> group -> Verify -> UpdateObject for a new category."""
        self._set_phase(ThinkingState.PHASE_PLAN_EVIDENCE, goal_handle)
        if self._strategy == 'random':
            return await self._expand_outputs_unverified(samples, goal_handle)
        plan = self._output_plan(need, self._needs_view(self._unexplained))
        self._pub_plan.publish(plan)
        before = {e for e in self._unexplained if e not in self._source_of}
        for e in before:
            self._source_of[e] = 'before-plan'

        # Collect: new episodes, then other views of every unexplained episode without one.
        self._set_phase(ThinkingState.PHASE_COLLECT, goal_handle, 'new episodes')
        evidence_ids = [(await self._collect(plan.evidence[0]))[0]]
        unexplained, _ = await self._open_set_check()
        views = self._needs_view(unexplained)
        self._set_phase(ThinkingState.PHASE_COLLECT, goal_handle, f'{len(views)} other views')
        request = plan.evidence[1]
        request.episode_ids = views
        request.count = len(views)
        if views:
            evidence_ids.append((await self._collect(request))[0])
        unexplained, checked = await self._open_set_check()

        # ConstructData: persistent unexplained views against the known labelled categories.
        self._set_phase(ThinkingState.PHASE_LEARN, goal_handle, 'grouping')
        persistent, transient = split_persistent(
            unexplained, {a: b for a, b in self._views.items() if a in checked and b in checked})
        features = list(self._objects.model.input_features)
        known = [s for s in samples if s.label]
        reference = np.vstack([s.vector(features) for s in known])
        pool = {e: checked[e].vector(features) for e in persistent}
        keys = instance_keys(persistent, self._views)
        source_of = {k: self._source_of.get(k, 'before-plan') for k in set(keys.values())}
        groups = find_groups(pool, reference, [s.label for s in known], self._views, source_of,
                             self._criteria, seed, prefix=f'{self._plan_id}-group')
        self.get_logger().info(
            f'{len(unexplained)} unexplained, {len(transient)} transient, {len(persistent)} '
            f'persistent views in {len(groups)} group(s)')
        grouped = {e for g in groups for e in g.members}
        # Judged now: transient episodes, and persistent ones that belong to no group (noise).
        self._examined |= set(transient) | (unexplained - grouped)
        groups.sort(key=lambda g: (-len(g.instances), g.group_id))
        for group in groups:
            accepted = await self._verify_group(group, known, features, evidence_ids, seed,
                                                goal_handle)
            self._examined |= set(group.members)
            if accepted:
                return True
        self._examined |= set(persistent)
        self._publish_state()
        return False

    async def _verify_group(self, group, known: list[FeatureSet], features: list[str],
                            evidence_ids: list[str], seed: int, goal_handle) -> bool:
        candidate_id = f'{group.group_id}-add-output'
        name = category_name(self._objects.outputs)
        screen = screen_group(group, self._criteria)
        recalls, base, cand = [], [], []
        # The candidate category itself goes to memory (and the bag) before it is judged, so
        # that rejected groups stay on record with their members for later evidence.
        record = CandidateUpdate(candidate_id=candidate_id, plan_id=self._plan_id,
                                 operation=CandidateUpdate.OP_ADD_OUTPUTS, outputs=[name],
                                 episode_ids=list(group.members), evidence_ids=evidence_ids)
        record.header.stamp = self._stamp()
        self._pub_candidate.publish(record)
        self._set_phase(ThinkingState.PHASE_VERIFY, goal_handle, candidate_id)
        if all(c.passed for c in screen):
            keys = instance_keys(group.members, self._views)
            by_instance: dict[str, list[str]] = {}
            for e in group.members:
                by_instance.setdefault(keys[e], []).append(e)
            assigned = {e: name for e in group.members}
            labels = {s.episode_id: s.label for s in known}
            splits = instance_splits([s.episode_id for s in known], [s.label for s in known],
                                     by_instance, self._protocol.repeats,
                                     self._protocol.holdout_fraction, seed)
            members = set(group.members)
            for k, (train, check) in enumerate(splits):
                known_train = [e for e in train if e not in members]
                known_check = [e for e in check if e not in members]
                rb = await self._learn(features, known_train, known_check, seed=seed + k)
                rc = await self._learn(features, train, check, seed=seed + k, assigned=assigned)
                base.append(accuracy(list(rb.check_predictions),
                                     [labels[e] for e in rb.check_episode_ids]))
                predicted = dict(zip(rc.check_episode_ids, rc.check_predictions))
                cand.append(accuracy([predicted[e] for e in known_check if e in predicted],
                                     [labels[e] for e in known_check if e in predicted]))
                held = [e for e in check if e in members and e in predicted]
                recalls.append(float(np.mean([predicted[e] == name for e in held]))
                               if held else 0.0)
        verdict = category_verdict(screen, recalls, base, cand, self._criteria)
        result = VerificationResult(
            candidate_id=candidate_id, plan_id=self._plan_id, accepted=verdict.accepted,
            baseline_scores=base, candidate_scores=cand,
            mean_improvement=float(np.mean(np.subtract(cand, base))) if base else math.nan,
            lower_bound=math.nan, win_fraction=math.nan, holdout_baseline=math.nan,
            holdout_candidate=float(np.mean(recalls)) if recalls else math.nan,
            reason=verdict.reason, evidence_ids=evidence_ids,
            criteria=[c.name for c in verdict.criteria],
            criterion_values=[float(c.value) for c in verdict.criteria],
            criterion_thresholds=[float(c.threshold) for c in verdict.criteria],
            criterion_passed=[bool(c.passed) for c in verdict.criteria])
        result.header.stamp = self._stamp()
        self._pub_verification.publish(result)
        self._pending = []
        if not verdict.accepted:
            self._rejected += 1
            self._rejected_groups[group.group_id] = len(group.members)
            self.get_logger().info(f'rejected {candidate_id}: {verdict.reason}')
            self._publish_state()
            return False
        self._accepted += 1
        self.get_logger().info(f'accepted {candidate_id} as {name!r}: {verdict.reason}')
        # One view per instance becomes a labelled member: two views of one object are not two
        # samples, and twins would make every cross-validation (model selection, the novelty
        # calibration) optimistic.
        keys = instance_keys(group.members, self._views)
        first: dict[str, str] = {}
        for e in sorted(group.members, key=lambda e: (e != keys[e], e)):
            first.setdefault(keys[e], e)
        await self._add_category(name, sorted(first.values()), [s.episode_id for s in known],
                                 features, candidate_id, evidence_ids,
                                 float(np.mean(recalls)), goal_handle)
        return True

    async def _add_category(self, name: str, members: list[str], known_ids: list[str],
                            features: list[str], candidate_id: str, evidence_ids: list[str],
                            reliability: float, goal_handle) -> None:
        """UpdateObject: Y_t + {name}, M_t retrained with the model type reselected by
        validation, R_t rebuilt; the members' labels go to memory as thinking's feedback."""
        self._set_phase(ThinkingState.PHASE_UPDATE, goal_handle, candidate_id)
        assigned = {e: name for e in members}
        response = await self._learn(
            features, known_ids + members, cv_folds=int(self.get_parameter('cv_folds').value),
            candidate_id=candidate_id, operation=CandidateUpdate.OP_ADD_OUTPUTS, publish=True,
            evidence_ids=evidence_ids, model_type='', select_model_type=True, assigned=assigned)
        for e in members:
            label = LabelFeedback(episode_id=e, label=name, source=LabelFeedback.SOURCE_THINKING)
            label.header.stamp = self._stamp()
            self._pub_label.publish(label)
        model = model_from_msg(response.candidate.model)
        self._objects = self._objects.with_model(
            model, model.validation_score if math.isfinite(model.validation_score)
            else reliability, candidate_id)
        self._publish_objects()
        wanted = set(members)

        async def stored() -> bool:
            r = await self._call(self._recall, Recall.Request(
                kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=sorted(wanted),
                labelled_only=True))
            return {m.episode_id for m in r.observations} >= wanted

        waited, deadline = 0.0, float(self.get_parameter('collect_timeout').value)
        while not await stored() and waited < deadline:
            await ros_async.sleep(self, 0.02)
            waited += 0.02
        tried = ', '.join(f'{t} {a:.3f}' for t, a in zip(response.model_types_tried,
                                                          response.model_type_scores))
        self.get_logger().info(f'Y_t now {list(self._objects.outputs)}; model type '
                               f'{model.model_type!r} selected by validation ({tried})')

    async def _expand_outputs_unverified(self, samples: list[FeatureSet], goal_handle) -> bool:
        """The random-expansion baseline: decide at random whether to create a category and
        which first-look candidate becomes it, without more evidence and without verification."""
        self._plan_id = f'plan-{self._seed}-{self._cycles}'
        # The check IdentifyNeed just ran is what the baseline decides on: no more evidence.
        unexplained, checked = self._unexplained, self._checked
        features = list(self._objects.model.input_features)
        known = [s for s in samples if s.label]
        pool = {e: checked[e].vector(features) for e in unexplained}
        groups = random_groups(pool, np.vstack([s.vector(features) for s in known]),
                               [s.label for s in known], self._rng, self._criteria)
        self._examined |= unexplained
        self._need = None
        for index, members in enumerate(groups):
            name = category_name(self._objects.outputs)
            candidate_id = f'{self._plan_id}-random-{index}-add-output'
            self._accepted += 1
            await self._add_category(name, members, [s.episode_id for s in known], features,
                                     candidate_id, [], math.nan, goal_handle)
        self._publish_state()
        return False

def main(args=None) -> None:
    run_node(ThinkingNode, args)


if __name__ == '__main__':
    main()
