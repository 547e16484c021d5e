"""The thinking core's port (`tli_thinking.port.Port`) over ROS: rclpy clients of memory,
learning and the world, and publishers of every record the loop makes."""

from __future__ import annotations

from collections.abc import Callable, Sequence
import time
from typing import Any

import numpy as np
from rclpy.node import Node
from tli_common import ros_async, topics
from tli_common.cache import FeatureCache
from tli_common.conversions import (execution_from_msg, execution_to_msg, observation_from_msg,
                                    observation_to_msg, routine_to_msg)
from tli_common.features import FeatureSet
from tli_common.qos import EVENT_LIVE_QOS, EVENT_QOS
from tli_common.routines import Execution, Routine
from tli_msgs.msg import (CandidateUpdate, Evidence, LabelFeedback, LearningPlan, Observation,
                          OpenSetCheck, VerificationResult)
from tli_msgs.srv import Learn, PlaceObject, ProposeRoutine, Recall, Recognize

from tli_thinking import convert
from tli_thinking.port import (CandidateRecord, Collected, EvidenceRecord, LabelRecord,
                               LearnAnswer, LearnSpec, OpenSetAnswer, OpenSetRecord, PastPlan,
                               PastUpdate, PlanRecord, PortError, Proposal, VerdictRecord)

POLL = 0.02                     # [s] between checks that collected episodes reached memory
_RETRY_AFTER = 5.0              # [s] an idempotent service's request unanswered this long is
                                # sent again (an answer lost right after discovery)


class RosPort:
    """The core's port (`tli_thinking.port.Port`) over the node's clients and publishers."""

    def __init__(self, node: Node, model_type: Callable[[], str]) -> None:
        """`node` owns the clients, publishers and parameters (service_timeout,
        collect_timeout, collect_retries, max_outstanding); `model_type` gives the model type
        of O_t, the default of a Learn request that names none."""
        self.node = node
        self._model_type = model_type
        self._cache = FeatureCache()
        self._observed: set[str] = set()      # episode ids perception has published
        self.collected: list[str] = []        # episodes collected since the last take
        self._recall = node.create_client(Recall, topics.RECALL)
        self._learn = node.create_client(Learn, topics.LEARN)
        self._recognize = node.create_client(Recognize, topics.RECOGNIZE)
        self._place = node.create_client(PlaceObject, topics.PLACE_OBJECT)
        self._propose = node.create_client(ProposeRoutine, topics.PROPOSE_ROUTINE)
        self._publishers = {
            PlanRecord: (node.create_publisher(LearningPlan, topics.PLANS, EVENT_QOS),
                         convert.plan_to_msg),
            EvidenceRecord: (node.create_publisher(Evidence, topics.EVIDENCE, EVENT_QOS),
                             convert.evidence_to_msg),
            CandidateRecord: (node.create_publisher(CandidateUpdate, topics.CANDIDATES,
                                                    EVENT_QOS), convert.candidate_to_msg),
            VerdictRecord: (node.create_publisher(VerificationResult, topics.VERIFICATIONS,
                                                  EVENT_QOS), convert.verification_to_msg),
            OpenSetRecord: (node.create_publisher(OpenSetCheck, topics.OPEN_SET_CHECKS,
                                                  EVENT_QOS), convert.open_set_to_msg),
        }
        self._pub_label = node.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)
        node.create_subscription(Observation, topics.OBSERVATIONS,
                                 lambda m: self._observed.add(m.episode_id), EVENT_LIVE_QOS)

    def _timeout(self) -> float:
        return float(self.node.get_parameter('service_timeout').value)

    async def _call(self, client, request, retry_after: float = _RETRY_AFTER):
        """A call of an idempotent service (memory, learning), sent again when unanswered; a
        wait of more than ros_async.SAY_AFTER s is logged (and every SAY_EVERY s), with the
        likely cause."""
        said = [0.0]

        def unanswered(waited: float) -> None:
            if waited < ros_async.SAY_AFTER or waited - said[0] < ros_async.SAY_EVERY:
                return
            said[0] = waited
            self.node.get_logger().warning(
                f'service {client.srv_name} has not answered for {waited:.0f} s '
                f'({ros_async.service_cause(self.node, client)}); asking again until '
                f'{self._timeout():.0f} s (service_timeout)')
        try:
            response = await ros_async.call(self.node, client, request, self._timeout(),
                                            retry_after=retry_after, unanswered=unanswered)
        except TimeoutError as exc:
            raise PortError(str(exc)) from exc
        if hasattr(response, 'success') and not response.success:
            raise PortError(f'{client.srv_name}: {response.message}')
        return response

    def take_collected(self) -> list[str]:
        out, self.collected = self.collected, []
        return out

    # --- memory ----------------------------------------------------------------------------

    async def labels(self, episode_ids: Sequence[str] = (), labelled_only: bool = False,
                     max_results: int = 0) -> dict[str, str]:
        answer = await self._call(self._recall, Recall.Request(
            kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=list(episode_ids),
            labelled_only=labelled_only, max_results=int(max_results), without_features=True))
        return dict(zip(answer.episode_ids, answer.labels))

    async def observations(self, episode_ids: Sequence[str] = (), labelled_only: bool = False,
                           max_results: int = 0) -> list[FeatureSet]:
        """Observations with memory's labels: ids and labels are asked for every time, the
        features only of episodes the cache does not hold."""
        labels = await self.labels(episode_ids, labelled_only, max_results)
        fetch = self._cache.missing(labels)
        if fetch:
            response = await self._call(self._recall, Recall.Request(
                kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=fetch))
            sets = []
            for msg in response.observations:
                try:
                    sets.append(observation_from_msg(msg))
                except ValueError as exc:
                    self.log('warning', f'ignoring a recalled observation: {exc}')
            self._cache.add(sets)
        return self._cache.get(list(labels), labels)

    async def related_observations(self, features: Sequence[str] = (),
                                   rows: np.ndarray | None = None, labels: Sequence[str] = (),
                                   max_results: int = 0) -> list[FeatureSet]:
        values = [] if rows is None else [float(v) for v in np.asarray(rows).ravel()]
        if not (labels or (features and values)):
            return []   # nothing to relate to
        answer = await self._call(self._recall, Recall.Request(
            kind=Recall.Request.KIND_RELATED, query_features=list(features),
            query_values=values, query_labels=list(labels), max_results=int(max_results)))
        out = []
        for msg, label in zip(answer.observations, answer.labels):
            try:
                out.append(observation_from_msg(msg, label))
            except ValueError as exc:
                self.log('warning', f'ignoring a related observation: {exc}')
        return out

    async def related_executions(self, goal: str = '', actions: Sequence[str] = (),
                                 max_results: int = 0) -> list[Execution]:
        if not (goal or actions):
            return []
        answer = await self._call(self._recall, Recall.Request(
            kind=Recall.Request.KIND_RELATED, goal=goal, query_actions=list(actions),
            max_results=int(max_results)))
        return [execution_from_msg(m) for m in answer.executions]

    async def executions(self, routine: str = '', goal: str = '') -> list[Execution]:
        answer = await self._call(self._recall, Recall.Request(
            kind=Recall.Request.KIND_EXECUTIONS, routine=routine, goal=goal))
        return [execution_from_msg(m) for m in answer.executions]

    async def _events(self, kind: int, field: str) -> list:
        return list(getattr(await self._call(self._recall, Recall.Request(kind=kind)), field))

    async def past_updates(self) -> list[PastUpdate]:
        r = Recall.Request
        return convert.past_updates_from(await self._events(r.KIND_PLANS, 'plans'),
                                         await self._events(r.KIND_CANDIDATES, 'candidates'),
                                         await self._events(r.KIND_VERIFICATIONS,
                                                            'verifications'))

    async def past_plans(self) -> list[PastPlan]:
        return [PastPlan(p.plan_id, p.problem_id, convert.plan_context(p), p.evidence_source,
                         p.scope) for p in await self._events(Recall.Request.KIND_PLANS, 'plans')
                if p.evidence_source]

    async def count_observations(self) -> int:
        answer = await self._call(self._recall, Recall.Request(
            kind=Recall.Request.KIND_OBSERVATIONS, max_results=1, without_features=True))
        return int(answer.total_observations)

    async def count_labelled(self) -> int:
        answer = await self._call(self._recall, Recall.Request(
            kind=Recall.Request.KIND_OBSERVATIONS, max_results=1, without_features=True))
        return int(answer.total_labelled)

    async def _labels_by(self, deadline: float, timeout: float, episode_ids: Sequence[str],
                         labelled_only: bool = False) -> tuple[dict[str, str], float]:
        """labels() inside a wait for memory that ends at `deadline`, and the wait's deadline
        after it: `timeout` from memory's answer when memory was out of reach (its Recall
        unanswered past the retry period), since what was published meanwhile is still on
        its way."""
        called = time.monotonic()
        labels = await self.labels(episode_ids, labelled_only=labelled_only)
        if time.monotonic() - called > _RETRY_AFTER:
            deadline = max(deadline, time.monotonic() + timeout)
        return labels, deadline

    async def wait_labelled(self, episode_ids: Sequence[str]) -> None:
        """Until memory holds a label of every one of `episode_ids`, at most `collect_timeout`
        (counted again from memory's answer after it was out of reach); logged if not."""
        wanted = set(episode_ids)
        timeout = float(self.node.get_parameter('collect_timeout').value)
        deadline = time.monotonic() + timeout
        while True:
            labels, deadline = await self._labels_by(deadline, timeout, sorted(wanted),
                                                     labelled_only=True)
            if set(labels) >= wanted:
                return
            if time.monotonic() >= deadline:
                break
            await ros_async.sleep(self.node, POLL)
        self.log('warning', f'labels of {len(wanted)} episodes not all in memory yet')

    # --- world -----------------------------------------------------------------------------

    async def collect_episodes(self, count: int, labelled: bool,
                               revisit_ids: Sequence[str] = ()) -> Collected:
        """Episodes from the world (new ones, or other views of earlier ones), confirmed to be
        in memory (with their label when the world said one follows): memory's Recall of the
        collected ids is the acknowledgement. What has not reached memory in `collect_timeout`
        (counted again from memory's answer after it was out of reach: a Recall unanswered
        for longer than its retry period) is asked of the world again (a new episode for a new
        one, the same revisit), up to `collect_retries` times, each time logged; what is still
        missing then is logged and left out (the evidence is smaller, the cost counts every
        request). Flow control: at most `max_outstanding` episodes wait for perception at any
        time."""
        node = self.node
        gp = node.get_parameter
        ids: list[str] = []
        with_label: set[str] = set()
        revisit_of: dict[str, str] = {}
        limit = int(gp('max_outstanding').value)
        timeout = float(gp('collect_timeout').value)
        retries = int(gp('collect_retries').value)
        targets = list(revisit_ids) or [''] * int(count)
        requested = 0
        present: set[str] = set()
        for attempt in range(retries + 1):
            asked: list[str] = []
            for target in targets:
                await ros_async.wait_until(
                    node, lambda: sum(i not in self._observed for i in asked) < limit, timeout)
                try:
                    response = await ros_async.call(node, self._place, PlaceObject.Request(
                        provide_label=labelled, revisit_episode_id=target), self._timeout())
                except TimeoutError as exc:
                    raise PortError(f'no evidence from the world: {exc}') from exc
                requested += 1
                if not response.success:
                    self.log('warning', f'world could not present an object: '
                                        f'{response.message}')
                    continue
                asked.append(response.episode_id)
                if response.labelled:
                    with_label.add(response.episode_id)
                if target:
                    revisit_of[response.episode_id] = target
            ids.extend(asked)
            deadline = time.monotonic() + timeout
            while True:
                labels, deadline = await self._labels_by(
                    deadline, timeout, sorted(set(ids) - present))   # late ones too
                present.update(e for e, label in labels.items()
                               if label or e not in with_label)
                if present >= set(asked) or time.monotonic() > deadline:
                    break
                await ros_async.sleep(node, POLL)
            lost = [e for e in asked if e not in present]
            if not lost:
                break
            if attempt < retries:
                self.log('warning', f'{len(lost)} collected episode(s) did not reach memory in '
                                    f'{timeout:.0f} s: asking the world again ({attempt + 1} of '
                                    f'{retries}): {lost[:5]}')
                targets = [revisit_of.get(e, '') for e in lost]
            else:
                self.log('warning', f'{len(lost)} collected episode(s) never reached memory '
                                    f'(rejected by perception?), left out: {lost[:5]}')
        kept = tuple(i for i in ids if i in present)
        self.collected.extend(kept)
        return Collected(kept, {i: revisit_of[i] for i in kept if i in revisit_of},
                         requested=requested)

    # --- learning --------------------------------------------------------------------------

    async def learn(self, spec: LearnSpec) -> LearnAnswer:
        default = self._model_type()
        response = await self._call(self._learn, convert.learn_request(spec, default),
                                    retry_after=4 * _RETRY_AFTER)
        return convert.learn_answer(response)

    async def recognize_open(self, samples: Sequence[FeatureSet],
                             model_id: str) -> OpenSetAnswer:
        response = await self._call(self._recognize, Recognize.Request(
            observations=[observation_to_msg(s) for s in samples], model_id=model_id,
            open_set=True))
        return OpenSetAnswer(response.model_id, tuple(s.episode_id for s in samples),
                             tuple(bool(v) for v in response.explained),
                             tuple(float(v) for v in response.novelty_scores),
                             float(response.novelty_threshold), tuple(response.labels))

    async def propose_routine(self, current: Routine, executions: Sequence[Execution],
                              min_support: int) -> Proposal:
        request = ProposeRoutine.Request(current=routine_to_msg(current),
                                         min_support=int(min_support))
        request.executions = [execution_to_msg(e) for e in executions]
        try:
            response = await ros_async.call(self.node, self._propose, request, self._timeout(),
                                            retry_after=_RETRY_AFTER)
        except TimeoutError as exc:
            raise PortError(str(exc)) from exc
        candidate = convert.routine_from_msg(response.candidate) if response.success else None
        return Proposal(candidate, int(response.support), int(response.contradicting),
                        tuple(response.findings), response.message)

    # --- out -------------------------------------------------------------------------------

    def publish(self, record: Any) -> None:
        if isinstance(record, LabelRecord):
            for e in record.episode_ids:
                label = LabelFeedback(episode_id=e, label=record.label,
                                      source=LabelFeedback.SOURCE_THINKING)
                label.header.stamp = self.node.get_clock().now().to_msg()
                self._pub_label.publish(label)
            return
        publisher, to_msg = self._publishers[type(record)]
        msg = to_msg(record)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        publisher.publish(msg)

    def log(self, level: str, text: str) -> None:
        # one call site per severity: rclpy refuses a call site that logs with two ('Logger
        # severity cannot be changed between calls'), which failed a whole adaptation cycle
        logger = self.node.get_logger()
        if level == 'debug':
            logger.debug(text)
        elif level == 'info':
            logger.info(text)
        elif level in ('warning', 'warn'):
            logger.warning(text)
        else:
            logger.error(text)
