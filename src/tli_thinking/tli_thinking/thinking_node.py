"""Thinking node: the ROS adapter of the thinking core (`tli_thinking.loop`).

The core runs Algorithm 1 for every learning object (inputs X_t, outputs and model Y_t / M_t,
action routines A_t / R_t^act) and owns O_t and Phi_t; this node declares the parameters,
wires the core's port over ROS (`tli_thinking.ros_port`) and the device tasks
(`tli_thinking.task_runner`), serves the Adapt and PerformTask actions, publishes O_t
(latched) and the thinking state, and keeps Phi_t, O_t and the kept rejections in its state
file. Every plan, evidence batch, candidate, open-set check and
verification is published, so that memory and the recorder keep it.

With an ``initial_routine`` parameter the node also runs device tasks (PerformTask): each task
executes the routine A_t holds for its goal through an ExecuteActions server (judge steps here,
on the display readings perception publishes), records the execution in memory, and hands it
to the core, which may adapt A_t.
"""

from __future__ import annotations

import base64
import json
import math
import time

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from tli_common import ros_async, topics
from tli_common.conversions import (execution_to_msg)
from tli_common.node_main import destroy_actions, run_node
from tli_common.qos import EVENT_QOS, LATCHED_QOS, LATCHED_WRITER_QOS
from tli_common.routines import (ACT, goal_key, kind_of, parse_routine,
                                 Routine, RoutineError)
from tli_msgs.action import Adapt, PerformTask
from tli_msgs.msg import (DeviceDescription, LearningObjects, RoutineExecution, ThinkingState)

from tli_thinking import convert
from tli_thinking.categories import CategoryCriteria
from tli_thinking.evidence_preferences import ThinkingMemory
from tli_thinking.loop import Config, ThinkingCore
from tli_thinking.port import PortError
from tli_thinking.reasoning import AccuracyWatch, Need, VerificationProtocol
from tli_thinking.ros_port import POLL, RosPort
from tli_thinking.task_runner import TaskRunner
from tli_thinking.vocabulary import (ACCEPTED, COLLECT, COLLECTED, CycleError, EVALUATE, IDLE,
                                     REJECTED, ROUTINE_STRATEGIES, Situation, STRATEGIES)

__all__ = ['STRATEGIES', 'ROUTINE_STRATEGIES', 'ThinkingNode', 'main']


def parse_routine_parameter(text: str, name: str = 'initial') -> Routine:
    """The initial routine from its parameter: JSON of the list form (see tli_common.routines)."""
    try:
        spec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RoutineError(f'initial_routine is not valid JSON: {exc}') from exc
    return parse_routine(name, spec)


class ThinkingNode(Node):
    """Runs the thinking-learning loop and owns the learning objects O_t."""

    def __init__(self, **kwargs) -> None:
        super().__init__('thinking_node', **kwargs)
        self._declare_parameters()
        config = self._config()
        self._state_file = str(self.get_parameter('state_file').value)
        memory = ThinkingMemory.load(self._state_file) if self._state_file else ThinkingMemory()
        if not memory.sources.counts_:   # a fresh Phi_0: its satisficing level from the parameter
            memory.sources.aspiration = float(self.get_parameter('evidence_aspiration').value)
        self.port = RosPort(self, lambda: self.core.objects.model.model_type)
        self.core = ThinkingCore(config, self.port, memory)
        restored = self._restore()
        self._busy = False
        self._checking = False     # the autonomous check is looking
        self._last_total = -1
        self._watch = AccuracyWatch()

        self._pub_objects = self.create_publisher(
            LearningObjects, topics.LEARNING_OBJECTS, LATCHED_WRITER_QOS)
        self._pub_state = self.create_publisher(ThinkingState, topics.THINKING_STATE,
                                                LATCHED_WRITER_QOS)
        self._goal_handle = None
        self.core.on_objects = self._publish_objects
        self.core.on_phase = self._on_phase
        self.core.on_state = self._save_state
        self._adapt_server = ActionServer(
            self, Adapt, topics.ADAPT, execute_callback=self._execute_adapt,
            goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT)
        self.runner: TaskRunner | None = None
        if self.get_parameter('initial_routine').value:
            initial = parse_routine_parameter(self.get_parameter('initial_routine').value)
            self.core.actions.initial = initial
            self.core.initial = self.core.initial.with_initial_routine(initial)
            if not restored:
                self.core.objects = self.core.objects.with_initial_routine(initial)
            self.runner = TaskRunner(self)
            self._pub_execution = self.create_publisher(RoutineExecution, topics.EXECUTIONS,
                                                        EVENT_QOS)
            self.create_subscription(DeviceDescription, topics.DEVICE_DESCRIPTION,
                                     self._on_description, LATCHED_QOS)
            self._task_server = ActionServer(
                self, PerformTask, topics.PERFORM_TASK, execute_callback=self._perform,
                goal_callback=self._on_task_goal,
                cancel_callback=lambda _: CancelResponse.ACCEPT)
        if self.get_parameter('autonomous').value:
            self._timer = self.create_timer(float(self.get_parameter('autonomous_period').value),
                                            self._on_timer)
        self._publish_objects()
        self._publish_state()
        self.get_logger().info(
            f'thinking with strategy {config.strategy!r}, '
            f'X_0={list(self.core.objects.input_features)}'
            + (f'; restored O_t revision {self.core.objects.revision} and Phi_t '
               f'({len(memory.sources.preferences())} preferences) from '
               f'{self._state_file}' if restored else ''))

    def destroy_node(self) -> None:
        destroy_actions(self)
        super().destroy_node()

    # ------------------------------------------------------------------ parameters

    def _declare_parameters(self) -> None:
        def d(text: str, read_only: bool = False, low: int | None = None) -> ParameterDescriptor:
            desc = ParameterDescriptor(description=text, read_only=read_only)
            if low is not None:
                desc.integer_range = [IntegerRange(from_value=low, to_value=100_000, step=1)]
            return desc

        ro = True
        self.declare_parameter('strategy', 'proposed', d(
            f'thinking strategy: {", ".join(STRATEGIES)} (fixed and random are the baselines of '
            'experiments 1-2; no_improvement and memory_only select evidence without learning '
            'from verification, the baselines of experiment 4)', ro))
        self.declare_parameter('initial_features', Parameter.Type.STRING_ARRAY, d(
            'X_0: the input features active at start (unset: none)', ro))
        self.declare_parameter('seed', 0, d('seed of every random choice', ro))
        self.declare_parameter('state_file', '', d(
            'JSON file keeping Phi_t, O_t and the kept rejections across restarts '
            "('': nothing kept; delete the file to reset)", ro))
        self.declare_parameter('sufficient_accuracy', 0.9, d(
            'cross-validated accuracy at which the current objects count as sufficient', ro))
        self.declare_parameter('min_samples', 12, d(
            'labelled observations needed before the objects are evaluated (fewer: the need is '
            'evidence itself, and the plan collects it)', ro, low=2))
        self.declare_parameter('cv_folds', 5, d('folds of the evaluation cross-validation', ro))
        self.declare_parameter('evidence_batch', 40, d(
            'world episodes collected as training evidence per plan', ro, low=0))
        self.declare_parameter('holdout_batch', 20, d(
            'fresh world episodes held out for verification per plan (0: none)', ro, low=0))
        self.declare_parameter('category_batch', -1, d(
            'unlabelled world episodes a new-category plan collects (-1: evidence_batch)', ro))
        self.declare_parameter('category_extensions', 0, d(
            'more such batches Verify may collect when a group fails only criteria more '
            'observations settle (stability, recall of the new category); the groups are '
            'formed and verified again on the grown pool (0: off)', ro, low=0))
        self.declare_parameter('category_dispute_views', 0, d(
            'times Verify may look once more at the disputed instances of a group that fails '
            'view consistency because of them (as many views in another cluster as in the '
            'group) and otherwise only what more observations settle; the groups are formed '
            'and verified again with the new views (0: off)', ro, low=0))
        self.declare_parameter('verify_repeats', 5, d('repeated train/check splits in Verify', ro))
        self.declare_parameter('verify_holdout_fraction', 0.3, d('check fraction per split', ro))
        self.declare_parameter('min_improvement', 0.03, d('minimum accuracy gain to accept', ro))
        self.declare_parameter('min_win_fraction', 0.8, d(
            'fraction of repeats a candidate must win', ro))
        self.declare_parameter('confidence', 0.95, d('one-sided confidence of the gain bound', ro))
        self.declare_parameter('holdout_confidence', 0.95, d(
            'one-sided confidence that the gain on the fresh held-out episodes is no chance (an '
            'exact sign test on the episodes the two models disagree on, its level shared among '
            'the 1 + holdout_extensions looks; 0: any gain)', ro))
        self.declare_parameter('holdout_extensions', 2, d(
            'more fresh held-out batches Verify may collect while the gain on them is large '
            'enough but may still be chance (decided again on all of them)', ro, low=0))
        self.declare_parameter('reverify_growth', 2.0, d(
            'a rejected candidate feature is a source again once the labelled evidence grew by '
            'this factor', ro))
        self.declare_parameter('evidence_budget', 3, d(
            'evidence selections per learning problem (one instance of a need)', ro, low=1))
        self.declare_parameter('screening', True, d(
            "Phi_t also weighs the evidence at hand (e.g. a candidate feature's mutual "
            'information with the labels) where verification has taught nothing yet', ro))
        self.declare_parameter('evidence_aspiration', 0.4, d(
            "Phi_t's satisficing level: a source whose posterior usefulness reaches it is "
            'exploited rather than searching on (a new state file starts with it)', ro))
        self.declare_parameter('min_screening', 0.2, d(
            'screening score a source needs to be preferred on it', ro))
        self.declare_parameter('control_sources', Parameter.Type.STRING_ARRAY, d(
            "controls offered as evidence sources besides the real ones (e.g. ['random_noise'])",
            ro))
        self.declare_parameter('situation_window', 500, d(
            'the most recent observations that make the situation when a goal names none',
            ro, low=1))
        self.declare_parameter('max_cycles', 6, d('default cycle limit of one Adapt goal'))
        self.declare_parameter('service_timeout', 120.0, d(
            '[s] how long a service call waits for its answer (an idempotent one is sent again '
            'meanwhile): a link to another host may be down this long'))
        self.declare_parameter('collect_timeout', 10.0, d(
            '[s] how long to wait for collected episodes to reach memory'))
        self.declare_parameter('collect_retries', 2, d(
            'times the world is asked again for collected episodes that did not reach memory',
            low=0))
        self.declare_parameter('max_outstanding', 8, d(
            'flow control: episodes requested from the world but not yet observed'))
        self.declare_parameter('autonomous', False, d(
            'run cycles by itself whenever enough new labelled evidence arrived', ro))
        self.declare_parameter('autonomous_period', 1.0, d('[s] autonomous check period', ro))
        self.declare_parameter('evaluate_every', 20, d(
            'autonomous mode: new labelled episodes between two evaluations'))
        self.declare_parameter('watch_window', 40, d(
            'autonomous mode: M_t is judged on its latest this many labelled episodes it was '
            'not trained on, and learned again at once when too few are right (0: no watch)',
            low=0))
        alpha = d('autonomous mode: significance of the binomial test that says M_t fell '
                  'below sufficient_accuracy on the watched episodes')
        alpha.floating_point_range = [FloatingPointRange(from_value=1e-6, to_value=0.5,
                                                         step=0.0)]
        self.declare_parameter('watch_alpha', 0.05, alpha)
        self.declare_parameter('open_set', True, d(
            'judge whether unlabelled observations are explained by Y_t (false: closed set)', ro))
        self.declare_parameter('min_unexplained', 3, d(
            'unexamined unexplained observations needed before a new category is considered', ro))
        self.declare_parameter('review_limit', 60, d(
            'most other views requested per plan (one per unexplained observation)', ro))
        self.declare_parameter('category_min_instances', 6, d(
            'distinct object instances a new category needs', ro))
        self.declare_parameter('category_min_view_consistency', 0.8, d(
            'share of instances none of whose views lies in another cluster (a view in no '
            'cluster, such as a glitched frame, is odd itself and does not count)', ro))
        self.declare_parameter('category_min_sources', 2, d(
            "evidence sources (before the plan, the plan's new episodes) a category must "
            'recur in', ro))
        self.declare_parameter('category_min_stability', 0.75, d(
            'mean best Jaccard of the group over subsampled re-clusterings', ro))
        self.declare_parameter('category_link_share', 0.25, d(
            'kinds whose look depends on the pose: clusters holding views of the same object '
            "instances join when they share this share of the smaller one's instances (0: "
            'never; README, experiment 2)', ro))
        self.declare_parameter('category_max_spread_ratio', 2.0, d(
            'group spread over the median spread of the known categories, in the inputs of '
            'M_t', ro))
        self.declare_parameter('category_min_novelty', 1.07, d(
            "members' median novelty score over the open-set threshold (the known categories' "
            "own odd observations lie just beyond the threshold; 1.07 at learning_node's "
            'novelty_margin 1.4 is the floor of 1.5 at margin 1.0)', ro))
        self.declare_parameter('category_min_recall', 0.9, d(
            'held-out members the candidate model must call the new category', ro))
        self.declare_parameter('category_max_forgetting', 0.05, d(
            'allowed mean loss of held-out accuracy on the known categories (one error in a '
            'check split of 14 known episodes is 0.07)', ro))
        self.declare_parameter('initial_routine', '', d(
            'A_0: the reactive routine as JSON of its list form (action names and {loop: [...], '
            "max: n}); '' disables the action-routine branch (no PerformTask server)", ro))
        self.declare_parameter('routine_strategy', '', d(
            f'how A_t adapts: {", ".join(ROUTINE_STRATEGIES)}; empty: the strategy parameter',
            ro))
        self.declare_parameter('routine_min_support', 2, d(
            'executions reaching the goal that must agree before learning proposes a routine',
            ro, low=1))
        self.declare_parameter('routine_verify_runs', 2, d(
            'successful repeated executions a candidate routine needs before it replaces A_t',
            ro, low=1))
        keep = d('an adopted routine that fails a task stays only when its record beats the '
                 "reactive routine's at this confidence (one-sided Fisher exact test); 1: any "
                 'failure drops it', ro)
        keep.floating_point_range = [FloatingPointRange(from_value=0.0, to_value=1.0, step=0.0)]
        self.declare_parameter('routine_keep_confidence', 0.95, keep)
        self.declare_parameter('routine_min_efficiency', 0.5, d(
            'a reactive routine whose acting steps are a smaller share of its steps is '
            'inefficient', ro))
        self.declare_parameter('routine_search_budget', 10, d(
            'trials of random action search (Q-learning gets three times as many)', ro, low=1))
        self.declare_parameter('action_timeout', 60.0, d(
            '[s] wall time allowed for one ExecuteActions goal'))
        self.declare_parameter('reading_timeout', 10.0, d(
            '[s] wall time an observe step waits for the display reading of its image; then '
            'it counts as unreadable and the step looks again'))

    def _config(self) -> Config:
        gp = self.get_parameter

        def strings(name: str) -> tuple[str, ...]:
            try:
                return tuple(gp(name).value)
            except ParameterUninitializedException:
                return ()

        protocol = VerificationProtocol(
            repeats=int(gp('verify_repeats').value),
            holdout_fraction=float(gp('verify_holdout_fraction').value),
            min_improvement=float(gp('min_improvement').value),
            min_win_fraction=float(gp('min_win_fraction').value),
            confidence=float(gp('confidence').value),
            use_fresh_holdout=int(gp('holdout_batch').value) > 0,
            holdout_confidence=float(gp('holdout_confidence').value),
            holdout_extensions=int(gp('holdout_extensions').value))
        criteria = CategoryCriteria(
            min_instances=int(gp('category_min_instances').value),
            min_view_consistency=float(gp('category_min_view_consistency').value),
            min_sources=int(gp('category_min_sources').value),
            min_stability=float(gp('category_min_stability').value),
            max_spread_ratio=float(gp('category_max_spread_ratio').value),
            link_share=float(gp('category_link_share').value),
            min_novelty=float(gp('category_min_novelty').value),
            min_new_recall=float(gp('category_min_recall').value),
            max_forgetting=float(gp('category_max_forgetting').value))
        return Config(
            strategy=gp('strategy').value, routine_strategy=gp('routine_strategy').value,
            seed=int(gp('seed').value), initial_features=strings('initial_features'),
            sufficient_accuracy=float(gp('sufficient_accuracy').value),
            min_samples=int(gp('min_samples').value), cv_folds=int(gp('cv_folds').value),
            evidence_batch=int(gp('evidence_batch').value),
            holdout_batch=int(gp('holdout_batch').value), protocol=protocol,
            reverify_growth=float(gp('reverify_growth').value),
            budget=int(gp('evidence_budget').value), screening=bool(gp('screening').value),
            min_screen=float(gp('min_screening').value),
            control_sources=strings('control_sources'),
            situation_window=int(gp('situation_window').value),
            open_set=bool(gp('open_set').value), min_unexplained=int(gp('min_unexplained').value),
            review_limit=int(gp('review_limit').value),
            category_batch=int(gp('category_batch').value),
            category_extensions=int(gp('category_extensions').value),
            dispute_views=int(gp('category_dispute_views').value), criteria=criteria,
            routine_min_support=int(gp('routine_min_support').value),
            routine_verify_runs=int(gp('routine_verify_runs').value),
            routine_keep_confidence=float(gp('routine_keep_confidence').value),
            routine_min_efficiency=float(gp('routine_min_efficiency').value),
            routine_search_budget=int(gp('routine_search_budget').value))

    # ------------------------------------------------------------------ state
    def stamp(self):
        return self.get_clock().now().to_msg()

    def _publish_objects(self) -> None:
        msg = convert.objects_to_msg(self.core.objects)
        msg.header.stamp = self.stamp()
        self._save_state()
        self._pub_objects.publish(msg)

    def _restore(self) -> bool:
        """O_t and the kept rejections from the state file's last save (False: nothing)."""
        extra = self.core.memory.extra
        saved = extra.get('objects')
        if not saved:
            return False
        msg = deserialize_message(base64.b64decode(saved), LearningObjects)
        self.core.objects = convert.objects_from_msg(msg)
        self.core.offered |= set(msg.input_features) | set(msg.candidate_features)
        self.core.book.rejected_ = {str(k): int(v) for k, v in extra.get('rejected', {}).items()}
        self.core.outputs.rejected_groups = {str(k): int(v) for k, v in
                                             extra.get('rejected_groups', {}).items()}
        self.core.outputs.names = set(extra.get('category_names', []))
        self.core.actions.rejected_ = {str(k): (str(v[0]), int(v[1])) for k, v in
                                       extra.get('rejected_routines', {}).items()}
        return True

    def _save_state(self) -> None:
        """Phi_t, O_t and the kept rejections, written atomically before O_t is published and
        after every verification: what the graph has been told survives a kill."""
        if not self._state_file:
            return
        core = self.core
        extra = core.memory.extra
        extra['objects'] = base64.b64encode(
            serialize_message(convert.objects_to_msg(core.objects))).decode()
        extra['rejected'] = dict(core.book.rejected_)
        extra['rejected_groups'] = dict(core.outputs.rejected_groups)
        extra['category_names'] = sorted(core.outputs.names)
        extra['rejected_routines'] = {k: list(v) for k, v in core.actions.rejected_.items()}
        core.memory.save(self._state_file)

    def _on_phase(self, phase: int, detail: str) -> None:
        self._publish_state()
        if self._goal_handle is not None:
            self._goal_handle.publish_feedback(Adapt.Feedback(
                phase=phase, plan_id=self.core.plan_id, detail=detail))

    def _publish_state(self) -> None:
        core = self.core
        prefs = core.memory.sources.preferences()
        rejected_at = {**core.book.rejected_, **core.outputs.rejected_groups,
                       **{k: n for k, (_, n) in core.actions.rejected_.items()}}
        rejected = sorted(rejected_at)
        msg = ThinkingState(
            phase=core.phase, strategy=core.config.strategy, active_plan_id=core.plan_id,
            need=convert.need_to_msg(core.need), evaluated_score=float(core.score),
            cycles=core.cycles, accepted_updates=core.accepted, rejected_updates=core.rejected,
            evidence_cost=float(core.cost), pending_candidates=list(core.pending),
            rejected_candidates=rejected,
            rejected_at_evidence=[int(rejected_at[n]) for n in rejected],
            preference_keys=list(prefs), preference_values=[float(v) for v in prefs.values()])
        msg.header.stamp = self.stamp()
        self._pub_state.publish(msg)

    # ------------------------------------------------------------------ Adapt
    def _on_goal(self, goal) -> GoalResponse:
        if self._busy:
            self.get_logger().warning('Adapt goal rejected: a cycle is already in progress')
            return GoalResponse.REJECT
        if goal.initial_features and not goal.restart:
            self.get_logger().warning('Adapt goal rejected: initial_features without restart '
                                      '(X_0 is set only when a new task starts)')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute_adapt(self, goal_handle) -> Adapt.Result:
        request = goal_handle.request
        result = Adapt.Result()
        if self._busy:
            goal_handle.abort()
            result.message = 'a cycle is already in progress'
            return result
        max_cycles = request.max_cycles or int(self.get_parameter('max_cycles').value)
        self._busy = True
        self._goal_handle = goal_handle
        core = self.core
        core.problem_ids = []
        try:
            if request.restart:
                core.restart(tuple(request.initial_features))
            situation = Situation(list(request.episode_ids) or None)
            self.port.take_collected()
            closed_before = len(core.closed_problems)
            for _ in range(max_cycles):
                if goal_handle.is_cancel_requested:
                    goal_handle.canceled()
                    result.message = 'cancelled'
                    return self._fill_result(result)
                outcome = await core.cycle(situation)
                situation.add(self.port.take_collected())
                if outcome not in (ACCEPTED, REJECTED, COLLECTED):
                    break
                if request.max_problems and \
                        len(core.closed_problems) - closed_before >= request.max_problems:
                    break
            goal_handle.succeed()
            result.success = True
            result.need_open = core.need is not None
            result.message = 'objects sufficient' if core.need is None else (
                'stopped with an open need: ' + core.need.description)
        except (CycleError, PortError, TimeoutError, ValueError) as exc:
            self.get_logger().error(f'adaptation cycle failed: {exc}')
            goal_handle.abort()
            result.message = str(exc)
        finally:
            self._busy = False
            self._goal_handle = None
            core.set_phase(IDLE)
        return self._fill_result(result)

    def _fill_result(self, result: Adapt.Result) -> Adapt.Result:
        core = self.core
        result.cycles = core.cycles
        result.accepted_updates = core.accepted
        result.rejected_updates = core.rejected
        result.revision = core.objects.revision
        result.evaluated_score = float(core.score)
        result.problem_ids = list(core.problem_ids)
        return result

    def _on_timer(self) -> None:
        # The check awaits services, so it runs as an executor task: a coroutine callback would
        # hold this node's callback group, and with it the service responses it waits for.
        # Looking (counts, the accuracy watch) does not hold thinking: an Adapt goal may start
        # meanwhile, and the check then leaves the cycles to it.
        if not self._busy and not self._checking:
            self._checking = True
            self.executor.create_task(self._autonomous_check())

    async def _autonomous_check(self) -> None:
        ran = False
        try:
            every = int(self.get_parameter('evaluate_every').value)
            total = await self.port.count_labelled()
            if total - max(self._last_total, 0) < every:
                need = await self._watch_accuracy(total)
                if need is None:
                    return
                self.get_logger().info(f'{need.description}: learning M_t again')
            if self._busy:      # a goal started while we looked
                return
            self._busy = ran = True
            self._last_total = total
            self._watch.clear()
            situation = Situation()
            for _ in range(int(self.get_parameter('max_cycles').value)):
                if await self.core.cycle(situation) not in (ACCEPTED, REJECTED, COLLECTED):
                    break
        except (CycleError, PortError, TimeoutError, ValueError) as exc:
            self.get_logger().error(f'autonomous cycle failed: {exc}')
        finally:
            self._checking = False
            if ran:
                self._busy = False
                self.core.set_phase(IDLE)

    async def _watch_accuracy(self, total: int) -> Need | None:
        """Judge the deployed M_t on the labelled episodes memory received since the last look
        (none it was trained on: what memory held when M_t was adopted counts as seen); the
        need when the latest `watch_window` of them say it no longer holds."""
        window = int(self.get_parameter('watch_window').value)
        model_id = self.core.objects.model.model_id
        watch = self._watch
        if window <= 0 or not model_id:
            return None
        if (model_id, window) != (watch.model_id, watch.window):
            watch.adopt(model_id, window, list(await self.port.labels(labelled_only=True)),
                        total)
            return None
        if not watch.due(total):
            return None
        labels = await self.port.labels(labelled_only=True)
        fresh = watch.take(list(labels), total)
        samples = await self.port.observations(fresh) if fresh else []
        if samples:
            answer = await self.port.recognize_open(samples, model_id)
            watch.record([predicted == labels[s.episode_id]
                          for s, predicted in zip(samples, answer.labels)])
        return watch.need(self.core.config.sufficient_accuracy,
                          float(self.get_parameter('watch_alpha').value))

    # ------------------------------------------------------------------ PerformTask
    def _on_description(self, msg: DeviceDescription) -> None:
        self.core.actions.device_actions = tuple(a for a in msg.actions if kind_of(a) == ACT)

    def _on_task_goal(self, goal) -> GoalResponse:
        if self._busy:
            self.get_logger().warning('PerformTask goal rejected: a task is in progress')
            return GoalResponse.REJECT
        if not goal.target:
            self.get_logger().warning('PerformTask goal rejected: no target label')
            return GoalResponse.REJECT
        if not math.isfinite(goal.time_limit) or goal.time_limit < 0:
            self.get_logger().warning(
                f'PerformTask goal rejected: time_limit {goal.time_limit} is not a finite '
                'number >= 0')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _perform(self, goal_handle) -> PerformTask.Result:
        request = goal_handle.request
        result = PerformTask.Result()
        done = tuple(request.done_labels) or (request.target,)
        goal = goal_key(request.target, done)
        core = self.core
        self._busy = True
        try:
            if request.restart:
                core.actions.reset(goal)
            routine, purpose = core.actions.choose(goal)
            revision = core.objects.revision
            core.set_phase(COLLECT if purpose != 'task' else EVALUATE)
            execution = await self.runner.run(routine, request.target, done,
                                              request.time_limit, purpose, goal, goal_handle)
            self._pub_execution.publish(execution_to_msg(
                execution, self.get_clock().now().nanoseconds, revision))
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                result.execution_id = execution.execution_id
                result.message = f'cancelled after {len(execution.steps)} steps'
                return result
            await self._stored(execution.execution_id, routine.name, goal)
            outcome = await core.actions.after_task(goal, routine, execution,
                                                    learn=not request.skip_learning)
        except (CycleError, PortError, TimeoutError, RuntimeError, RoutineError,
                ValueError) as exc:
            result.message = f'{type(exc).__name__}: {exc}'.rstrip(': ')
            self.get_logger().error(f'task failed: {result.message}')
            goal_handle.abort()
            return result
        finally:
            self._busy = False
            core.set_phase(IDLE)
        result.success = execution.success
        result.goal_reached = execution.goal_reached
        result.in_time = execution.in_time
        result.duration = execution.duration
        result.routine = routine.name
        result.routine_length = len(execution.steps)
        result.execution_id = execution.execution_id
        result.revision = core.objects.revision
        result.adapted = outcome.adapted
        result.problem_id = outcome.problem_id
        result.problem_open = outcome.problem_open
        result.message = (f'{purpose} with {routine.name!r}: '
                          + ('goal reached' if execution.goal_reached else 'goal not reached')
                          + (' in time' if execution.in_time else ' too late'))
        # a task whose goal was not reached in time ends aborted (its result says why), as
        # a ROS action client expects; the execution is recorded and learned from either way
        if execution.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    async def _stored(self, execution_id: str, routine: str, goal: str) -> None:
        """Until memory holds the execution just published (the evaluation recalls it)."""
        deadline = time.monotonic() + float(self.get_parameter('collect_timeout').value)
        while time.monotonic() < deadline:
            if any(e.execution_id == execution_id
                   for e in await self.port.executions(routine=routine, goal=goal)):
                return
            await ros_async.sleep(self, POLL)
        self.get_logger().warning(f'execution {execution_id} not in memory yet')


def main(args=None) -> None:
    run_node(ThinkingNode, args)


if __name__ == '__main__':
    main()

