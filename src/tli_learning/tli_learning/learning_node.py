"""Learning node: the Learn service (ConstructData + Learn on recalled evidence), the Recognize
service, activation of the model O_t names, and ProposeRoutine (a shorter routine inferred from
the execution history thinking sends)."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
import dataclasses
import math
import time
from typing import Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.serialization import serialize_message
from tli_msgs.msg import CandidateUpdate, LearningObjects, ModelInfo
from tli_msgs.srv import Learn, ProposeRoutine, Recall, Recognize

from tli_common import ros_async, topics
from tli_common.cache import FeatureCache
from tli_common.conversions import (execution_from_msg, observation_from_msg, routine_from_msg,
                                    routine_to_msg)
from tli_common.features import FeatureSet
from tli_common.node_main import run_node
from tli_common.parameters import Param, ParameterTable
from tli_common.qos import EVENT_QOS, LATCHED_QOS
from tli_common.routines import RoutineError
from tli_learning.learner import (construct_data, construct_pairs, DEFAULT_MODEL_TYPE,
                                  distinct_feature_names, make_estimator, MODEL_TYPES,
                                  ModelStore, select_model_type, train_model, TrainedModel)
from tli_learning.novelty import ClassNovelty, DEFAULT_LOOK_MIN, DEFAULT_MARGIN, DEFAULT_QUANTILE
from tli_learning.variations import (DEFAULT_COPIES, DEFAULT_FACTOR, DEFAULT_LIMIT,
                                     VariationSettings)
from tli_learning.routines import reconstruct

# Pause between Recall attempts while memory catches up with the topics [s].
_RECALL_RETRY_PERIOD = 0.02
# Least time given to memory to answer one Recall [s]; a Recall unanswered after
# _RETRY_AFTER is sent again (an answer lost right after discovery, see ros_async.call).
_ANSWER_TIMEOUT = 10.0
_RETRY_AFTER = 3.0


def feature_sets_from_recall(response: Recall.Response) -> tuple[list[FeatureSet], dict[str, str]]:
    """Convert recalled observations with their labels; unconvertible ones come back as rejected.

    Non-finite values are let through so that ConstructData reports them per sample.
    """
    sets: list[FeatureSet] = []
    rejected: dict[str, str] = {}
    for msg, label in zip(response.observations, response.labels, strict=True):
        try:
            sets.append(observation_from_msg(msg, label, allow_nonfinite=True))
        except ValueError as err:
            rejected[msg.episode_id] = str(err)
    return sets, rejected


def model_info(model: TrainedModel) -> ModelInfo:
    """ModelInfo of a trained model (validation_score is NaN when it was not cross-validated)."""
    return ModelInfo(model_id=model.model_id, model_type=model.model_type,
                     input_features=list(model.features), classes=list(model.classes_),
                     validation_score=float(model.cv_accuracy_),
                     training_samples=model.training_samples_,
                     novelty_threshold=model.novelty_threshold_)


def _key_error_text(err: KeyError) -> str:
    """The message of a KeyError without the quotes str() adds."""
    return str(err.args[0]) if err.args else str(err)


# Learn answers kept for requests sent again (by their bytes); a request repeats within seconds
ANSWERS_KEPT = 16

def _look_min_problem(value: int) -> str:
    return '' if value != 1 else 'must be 0 (one look a class) or >= 2: one far member is a glitch'


PARAMETERS = ParameterTable((
    Param('default_model_type', DEFAULT_MODEL_TYPE, 'Model type used when a Learn request names '
          'none', choices=tuple(MODEL_TYPES), dynamic=True),
    Param('n_estimators', 100, 'Number of trees of the tree-ensemble model types', low=1,
          high=10_000, dynamic=True),
    Param('max_models', 50,
          'How many trained models are kept (least recently used evicted first)', low=1,
          high=10_000),
    Param('recall_timeout', 2.0,
          'How long to wait for memory to answer and to hold every requested episode [s]',
          low=0.0, high=600.0, dynamic=True),
    Param('seed', 0, 'Seed for models retrained without a request (e.g. after a restart)',
          low=0, high=2**31 - 1, dynamic=True),
    Param('novelty_quantile', DEFAULT_QUANTILE,
          'Open set: quantile of the chi distribution, scaled to the median out-of-fold novelty '
          'score of known data, that sets the threshold', low=0.5, high=0.999999, dynamic=True),
    Param('novelty_margin', DEFAULT_MARGIN, 'Open set: the threshold is multiplied by this margin',
          low=1.0, high=10.0, dynamic=True),
    Param('novelty_class_scales', True,
          'Open set: every class its own out-of-fold scale (false: one pooled scale for all '
          'classes)', dynamic=True),
    Param('novelty_look_min', DEFAULT_LOOK_MIN,
          'Open set: members of a class far from its mean but near each other, at least this '
          'many, are another look of it (a component of their own), not glitches; 0: one look '
          'a class (1 is refused)', low=0, high=1000, check=_look_min_problem, dynamic=True),
    Param('view_variation_factor', DEFAULT_FACTOR,
          'View pairs of a Learn request: a view is odd when it lies farther than this many '
          "times the training samples' median distance from the nearest class's usual look",
          low=1.0, high=100.0, dynamic=True),
    Param('view_variation_copies', DEFAULT_COPIES,
          'View pairs: made-up training rows per class and variation (a usual view of the class '
          'plus the difference a pair with one odd view shows)', low=1, high=100, dynamic=True),
    Param('view_variation_limit', DEFAULT_LIMIT,
          'View pairs: at most this many variations per model (a seeded choice beyond; 0: none '
          'used)', low=0, high=100_000, dynamic=True),
    Param('cache_size', 200_000, 'Observations kept in RAM so that memory sends each one once',
          low=1, high=100_000_000),
))


class LearningNode(Node):
    """Trains candidate models on evidence recalled from memory and recognises observations."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('learning_node', **kwargs)
        PARAMETERS.declare(self)
        default_type = self.get_parameter('default_model_type').value
        make_estimator(default_type)  # a bad default is a configuration error: fail at startup
        ClassNovelty(**self._novelty())
        PARAMETERS.on_change(self)
        self.models = ModelStore(max_models=self.get_parameter('max_models').value)
        self._cache = FeatureCache(int(self.get_parameter('cache_size').value))
        self._objects: LearningObjects | None = None

        # Learning awaits memory: its callbacks get their own group so that the Recall client
        # and the waiting timers (default group) keep running while a Learn request is pending.
        self._learn_group = MutuallyExclusiveCallbackGroup()
        # the last answers to Learn, by the request's bytes (`_on_learn`)
        self._answers: OrderedDict[bytes, Learn.Response] = OrderedDict()
        self._recall = self.create_client(Recall, topics.RECALL)
        self._candidates = self.create_publisher(CandidateUpdate, topics.CANDIDATES, EVENT_QOS)
        self.create_subscription(LearningObjects, topics.LEARNING_OBJECTS, self._on_objects,
                                 LATCHED_QOS, callback_group=self._learn_group)
        self.create_service(Learn, topics.LEARN, self._on_learn, callback_group=self._learn_group)
        self.create_service(Recognize, topics.RECOGNIZE, self._on_recognize)
        self.create_service(ProposeRoutine, topics.PROPOSE_ROUTINE, self._on_propose_routine)
        self.get_logger().info(f'learning ready (default model type {default_type!r})')

    # --- parameters ------------------------------------------------------------------------------

    def _hyper(self) -> dict[str, Any]:
        return {'n_estimators': int(self.get_parameter('n_estimators').value)}

    def _novelty(self) -> dict[str, float]:
        return {'quantile': float(self.get_parameter('novelty_quantile').value),
                'margin': float(self.get_parameter('novelty_margin').value),
                'class_scales': bool(self.get_parameter('novelty_class_scales').value),
                'look_min': int(self.get_parameter('novelty_look_min').value)}

    def _recall_timeout(self) -> float:
        return float(self.get_parameter('recall_timeout').value)

    # --- memory ----------------------------------------------------------------------------------

    async def _recall_observations(self, episode_ids: Sequence[str] = (),
                                   labelled_only: bool = False) -> Recall.Response:
        """One Recall of whole observations (the retraining of a model O_t names)."""
        response = await ros_async.call(self, self._recall, Recall.Request(
            kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=list(episode_ids),
            labelled_only=labelled_only), max(self._recall_timeout(), _ANSWER_TIMEOUT),
            retry_after=_RETRY_AFTER)
        if response is None or not response.success:
            message = response.message if response is not None else 'no response'
            raise RuntimeError(f'memory refused the recall: {message}')
        return response

    async def _recall_sets(self, episode_ids: Sequence[str], labelled: Sequence[str] = ()
                           ) -> tuple[list[FeatureSet], dict[str, str]]:
        """The episodes with memory's labels, retrying until memory holds them all (and labels
        for `labelled`) or recall_timeout passes; (sets, unconvertible ones with the reason).

        Features come from the cache where it holds them (memory never changes a stored
        observation), so only new episodes' observations are moved; labels, which may change,
        are asked for every time (ids and labels only). Raises TimeoutError / RuntimeError when
        memory fails."""
        wanted = list(dict.fromkeys(episode_ids))
        timeout = self._recall_timeout()
        deadline = time.monotonic() + timeout
        wanted_labels = set(labelled)
        unconvertible: dict[str, str] = {}
        while True:
            # an answer may take longer than the wait for episodes to arrive (a restarted or
            # busy memory): each call gets at least _ANSWER_TIMEOUT
            answer = await ros_async.call(self, self._recall, Recall.Request(
                kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=wanted,
                without_features=True), max(deadline - time.monotonic(), _ANSWER_TIMEOUT),
                retry_after=_RETRY_AFTER)
            if answer is None or not answer.success:
                message = answer.message if answer is not None else 'no response'
                raise RuntimeError(f'memory refused the recall: {message}')
            labels = dict(zip(answer.episode_ids, answer.labels, strict=True))
            fetch = [e for e in self._cache.missing(labels) if e not in unconvertible]
            if fetch:
                response = await ros_async.call(self, self._recall, Recall.Request(
                    kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=fetch),
                    max(deadline - time.monotonic(), _ANSWER_TIMEOUT), retry_after=_RETRY_AFTER)
                if response is None or not response.success:
                    message = response.message if response is not None else 'no response'
                    raise RuntimeError(f'memory refused the recall: {message}')
                sets, bad = feature_sets_from_recall(response)
                self._cache.add(sets)
                unconvertible.update(bad)
            unlabelled = {e for e in wanted_labels if not labels.get(e)}
            if (not answer.missing_episode_ids and not unlabelled) \
                    or time.monotonic() >= deadline:
                held = [e for e in wanted if e in labels and e not in unconvertible]
                return self._cache.get(held, labels), unconvertible
            await ros_async.sleep(self, _RECALL_RETRY_PERIOD)

    # --- Learn -----------------------------------------------------------------------------------

    async def _on_learn(self, request: Learn.Request, response: Learn.Response) -> Learn.Response:
        # A caller that got no answer sends the same request again (a lost answer, a link that
        # was down): it gets the answer it missed, and the candidate is not published twice.
        key = serialize_message(request)
        cached = self._answers.get(key)
        if cached is not None and not request.predictions_only and \
                cached.candidate.model.model_id not in self.models:
            del self._answers[key]     # its model was evicted since: learned again
        if key in self._answers:
            self._answers.move_to_end(key)
            self.get_logger().info(f'Learn request for candidate {request.candidate_id!r} '
                                   'repeated (its answer was lost?): the same answer again')
            return self._answers[key]
        response = await self._answer_learn(request, response)
        if response.success:
            self._answers[key] = response
            while len(self._answers) > ANSWERS_KEPT:
                self._answers.popitem(last=False)
        return response

    async def _answer_learn(self, request: Learn.Request,
                            response: Learn.Response) -> Learn.Response:
        response.cv_accuracy = math.nan
        started = time.monotonic()
        try:
            await self._learn(request, response)
        except (ValueError, KeyError, RuntimeError, TimeoutError) as err:
            text = _key_error_text(err) if isinstance(err, KeyError) else str(err)
            response.success = False
            response.message = f'learn failed: {text}'
        except Exception as err:  # noqa: BLE001 - a bad request must not stop the node
            self.get_logger().error(f'learn failed unexpectedly: {err!r}')
            response.success = False
            response.message = f'learn failed unexpectedly: {err!r}'
        elapsed = time.monotonic() - started
        if response.success:
            self.get_logger().info(f'{response.message} ({elapsed:.3f} s)')
        else:
            self.get_logger().warning(f'{response.message} (candidate {request.candidate_id!r})')
        return response

    def _variation(self) -> VariationSettings:
        gp = self.get_parameter
        return VariationSettings(float(gp('view_variation_factor').value),
                                 int(gp('view_variation_copies').value),
                                 int(gp('view_variation_limit').value))

    async def _learn(self, request: Learn.Request, response: Learn.Response) -> None:
        model_type = request.model_type or self.get_parameter('default_model_type').value
        make_estimator(model_type, request.seed, **self._hyper())  # reject a bad type early
        distinct_feature_names(request.features)
        if request.predictions_only and request.publish_candidate:
            raise ValueError('a predictions-only model is not kept: it cannot be a published '
                             'candidate (predictions_only and publish_candidate exclude each '
                             'other)')
        train_ids = list(dict.fromkeys(request.train_episode_ids))
        if not train_ids:
            raise ValueError('no training episodes given')
        check_ids = list(dict.fromkeys(request.check_episode_ids))
        assigned = _assigned_labels(request)
        pairs = _view_pairs(request)
        viewed = [e for pair in pairs for e in pair]
        sets, unconvertible = await self._recall_sets(
            list(dict.fromkeys(train_ids + check_ids + viewed)),
            labelled=[e for e in train_ids if e not in assigned])
        # Labels thinking assigns for this candidate (a category it is forming) override memory's.
        by_id = {fs.episode_id: (dataclasses.replace(fs, label=assigned[fs.episode_id])
                                 if fs.episode_id in assigned else fs) for fs in sets}

        # ConstructData: every requested episode is either a row or has a reason in `rejected`.
        train = construct_data([by_id[e] for e in train_ids if e in by_id], request.features)
        rejected = {**train.rejected, **{e: unconvertible.get(e, 'not held by memory')
                                         for e in train_ids if e not in by_id}}
        response.rejected_samples = len(rejected)
        if len(train) < 2:
            raise ValueError(f'only {len(train)} usable labelled training sample(s) of '
                             f'{len(train_ids)} requested; need >= 2 (dropped: '
                             f'{_summarise(rejected)})')

        # Model selection by validation when asked (the learning object changed enough).
        if request.select_model_type:
            if request.cv_folds < 2:
                raise ValueError('select_model_type needs cv_folds >= 2')
            model_type, scores = select_model_type(train, int(request.cv_folds),
                                                   int(request.seed), **self._hyper())
            response.model_types_tried = list(scores)
            response.model_type_scores = [float(v) for v in scores.values()]

        views = construct_pairs([(by_id[a], by_id[b]) for a, b in pairs
                                 if a in by_id and b in by_id], train)
        views.rejected.update({f'{a}/{b}': 'not held by memory' for a, b in pairs
                               if a not in by_id or b not in by_id})

        # Learn, then predict the check episodes (their labels are not used).
        model = train_model(train, model_type, int(request.seed), prefix=request.candidate_id,
                            cv_folds=int(request.cv_folds), novelty=self._novelty(),
                            open_set=not request.predictions_only, views=views,
                            variation=self._variation(), **self._hyper())
        response.view_variations = len(model.variations_.shifts)
        check = construct_data([by_id[e] for e in check_ids if e in by_id], model.features,
                               require_label=False, sizes=model.feature_sizes_)
        check_dropped = {**check.rejected, **{e: unconvertible.get(e, 'not held by memory')
                                              for e in check_ids if e not in by_id}}
        response.check_episode_ids = list(check.episode_ids)
        response.check_predictions = model.predict_matrix(check.X)[0]
        response.novelty_threshold = math.nan
        if not request.predictions_only:
            judged = model.judge_matrix(check.X)
            response.check_explained = [bool(v) for v in judged.explained]
            response.check_novelty_scores = [float(v) for v in judged.scores]
            response.novelty_threshold = float(judged.threshold)
        if model.cv_ is not None:
            response.cv_accuracy = float(model.cv_.accuracy)
            response.classes = list(model.cv_.classes)
            response.confusion = [int(v) for v in model.cv_.confusion.ravel()]

        response.candidate = self._candidate(request, model)
        evicted = self.models.add(model) if not request.predictions_only else []
        if request.publish_candidate:
            self._candidates.publish(response.candidate)
        response.success = True
        response.message = _learn_summary(model, rejected, len(check_ids), check_dropped, evicted,
                                          views.rejected)

    def _candidate(self, request: Learn.Request, model: TrainedModel) -> CandidateUpdate:
        candidate = CandidateUpdate(candidate_id=request.candidate_id, plan_id=request.plan_id,
                                    operation=request.operation,
                                    features=list(request.changed_features),
                                    model=model_info(model),
                                    evidence_ids=list(request.evidence_ids))
        candidate.header.stamp = self.get_clock().now().to_msg()
        if request.operation == CandidateUpdate.OP_ADD_OUTPUTS:
            known = set(self._objects.outputs) if self._objects is not None else set()
            candidate.outputs = [c for c in model.classes_ if c not in known]
            candidate.episode_ids = [e for e, label in zip(request.assigned_episode_ids,
                                                           request.assigned_labels)
                                     if label in candidate.outputs]
        return candidate

    # --- ProposeRoutine --------------------------------------------------------------------------

    def _on_propose_routine(self, request: ProposeRoutine.Request,
                            response: ProposeRoutine.Response) -> ProposeRoutine.Response:
        try:
            current = routine_from_msg(request.current)
            executions = [execution_from_msg(e) for e in request.executions]
            proposal = reconstruct(current, executions, min_support=max(1, request.min_support))
        except (RoutineError, ValueError) as exc:
            response.success = False
            response.message = f'ProposeRoutine refused: {exc}'
            self.get_logger().warning(response.message)
            return response
        response.support = int(proposal.support)
        response.contradicting = int(proposal.contradicting)
        response.findings = list(proposal.findings)
        response.success = proposal.candidate is not None
        response.message = proposal.reason
        if proposal.candidate is not None:
            response.candidate = routine_to_msg(proposal.candidate)
        self.get_logger().info(f'ProposeRoutine from {len(executions)} execution(s) of '
                               f'{current.name!r}: {proposal.reason}')
        return response

    # --- Recognize -------------------------------------------------------------------------------

    def _on_recognize(self, request: Recognize.Request,
                      response: Recognize.Response) -> Recognize.Response:
        try:
            model = self.models.get(request.model_id)
            sets = [observation_from_msg(msg) for msg in request.observations]
            labels, confidences, judged = model.predict_open(sets)
        except KeyError as err:
            return self._refuse(response, _key_error_text(err))
        except ValueError as err:
            return self._refuse(response, str(err))
        response.success = True
        response.model_id = model.model_id
        response.labels = labels
        response.confidences = [float(c) for c in confidences]
        if request.open_set:
            response.explained = [bool(v) for v in judged.explained]
            response.novelty_scores = [float(v) for v in judged.scores]
            response.novelty_threshold = float(judged.threshold)
        else:  # closed set: every observation is forced into a known class
            response.explained = [True] * len(labels)
            response.novelty_scores = [math.nan] * len(labels)
            response.novelty_threshold = math.nan
        response.message = f'{len(labels)} observation(s) recognised by {model.model_id}'
        return response

    def _refuse(self, response: Recognize.Response, message: str) -> Recognize.Response:
        self.get_logger().warning(f'recognize refused: {message}')
        response.success = False
        response.message = message
        return response

    # --- O_t -------------------------------------------------------------------------------------

    async def _on_objects(self, msg: LearningObjects) -> None:
        self._objects = msg
        model_id = msg.model.model_id
        if not model_id or model_id == self.models.active_id:
            return
        if model_id in self.models:
            self.models.set_active(model_id)
            self.get_logger().info(f'O_t revision {msg.revision}: active model {model_id}')
            return
        try:
            model = await self._retrain(msg.model)
        except (ValueError, KeyError, RuntimeError, TimeoutError) as err:
            text = _key_error_text(err) if isinstance(err, KeyError) else str(err)
            self.get_logger().error(f'O_t revision {msg.revision} names model {model_id} which is '
                                    f'not stored, and retraining it failed: {text}')
            return
        self.models.add(model)
        self.models.set_active(model_id)
        self.get_logger().warning(
            f'O_t revision {msg.revision} names model {model_id} which was not stored: retrained '
            f'it ({model.model_type}, features {list(model.features)}) from '
            f'{model.training_samples_} labelled observation(s) in memory')

    async def _retrain(self, info: ModelInfo) -> TrainedModel:
        """Rebuild a model O_t names from every labelled observation memory holds."""
        model_type = info.model_type or self.get_parameter('default_model_type').value
        recalled = await self._recall_observations([], labelled_only=True)
        sets, _ = feature_sets_from_recall(recalled)
        data = construct_data(sets, info.input_features)
        if len(data) < 1:
            raise ValueError(f'memory holds no usable labelled observation with '
                             f'{list(info.input_features)}')
        return train_model(data, model_type, int(self.get_parameter('seed').value),
                           model_id=info.model_id, novelty=self._novelty(), **self._hyper())


def _assigned_labels(request: Learn.Request) -> dict[str, str]:
    """episode id -> label thinking assigns; ValueError for misaligned or empty entries."""
    ids, labels = list(request.assigned_episode_ids), list(request.assigned_labels)
    if len(ids) != len(labels):
        raise ValueError(f'{len(ids)} assigned episode ids but {len(labels)} assigned labels')
    if any(not e or not label for e, label in zip(ids, labels)):
        raise ValueError('assigned episode ids and labels must not be empty')
    return dict(zip(ids, labels))


def _view_pairs(request: Learn.Request) -> list[tuple[str, str]]:
    """The request's view pairs; ValueError for misaligned or empty entries."""
    first, second = list(request.view_first_ids), list(request.view_second_ids)
    if len(first) != len(second):
        raise ValueError(f'{len(first)} first view ids but {len(second)} second view ids')
    if not all(first) or not all(second):
        raise ValueError('view pair episode ids must not be empty')
    return list(dict.fromkeys(zip(first, second)))


def _learn_summary(model: TrainedModel, rejected: dict[str, str], n_check: int,
                   check_dropped: dict[str, str], evicted: list[str],
                   pairs_dropped: dict[str, str] | None = None) -> str:
    # a model learnt for a split of a verification is not cross-validated itself
    cv = (f', cv accuracy {model.cv_accuracy_:.3f}' if math.isfinite(model.cv_accuracy_)
          else '')
    parts = [f'learned {model.model_id} ({model.model_type}, {len(model.features)} feature(s), '
             f'{model.training_samples_} sample(s), classes {model.classes_}{cv})',
             f'{len(rejected)} training sample(s) dropped'
             + (f' ({_summarise(rejected)})' if rejected else ''),
             f'{n_check - len(check_dropped)} of {n_check} check episode(s) predicted'
             + (f' (dropped: {_summarise(check_dropped)})' if check_dropped else '')]
    variations = model.variations_
    if variations.pairs or pairs_dropped:
        used = len(variations.shifts)
        parts.append(f'{used} view variation(s) from {variations.odd} of {variations.pairs} view '
                     'pair(s) with one odd view'
                     + (f' (limit {used})' if used < variations.odd else '')
                     + (f'; {len(pairs_dropped)} pair(s) dropped ({_summarise(pairs_dropped)})'
                        if pairs_dropped else ''))
    if evicted:
        parts.append(f'evicted {evicted}')
    return '; '.join(parts)


def _summarise(rejected: dict[str, str], limit: int = 3) -> str:
    items = [f'{e}: {r}' for e, r in list(rejected.items())[:limit]]
    more = len(rejected) - limit
    return '; '.join(items) + (f'; and {more} more' if more > 0 else '')


def main(args: list[str] | None = None) -> None:
    run_node(LearningNode, args=args)


if __name__ == '__main__':
    main()
