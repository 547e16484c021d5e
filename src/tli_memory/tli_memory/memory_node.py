"""Memory node: ingests observations, label feedback, thinking/learning events, routine
executions and executed action steps into K_t and answers Recall requests."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.node import Node
from tli_msgs.msg import (ActionStep, CandidateUpdate, Evidence, LabelFeedback, LearningObjects,
                          LearningPlan, Observation, RoutineExecution, VerificationResult)
from tli_msgs.srv import Recall

from tli_common import topics
from tli_common.conversions import execution_from_msg, observation_from_msg, stamp_to_ns
from tli_common.node_main import run_node
from tli_common.qos import EVENT_QOS, LATCHED_QOS
from tli_memory.store import EventKind, KnowledgeStore

# Recall.kind -> the event kind it reads and the response field it fills.
_RECALL_EVENTS = {
    Recall.Request.KIND_EVIDENCE: (EventKind.EVIDENCE, 'evidence'),
    Recall.Request.KIND_VERIFICATIONS: (EventKind.VERIFICATION, 'verifications'),
    Recall.Request.KIND_PLANS: (EventKind.PLAN, 'plans'),
    Recall.Request.KIND_CANDIDATES: (EventKind.CANDIDATE, 'candidates'),
}


def event_from_msg(msg: Any) -> tuple[EventKind, str, str, int]:
    """(kind, record id, plan id, stamp [ns]) of an event message; TypeError for other types."""
    stamp = stamp_to_ns(msg.header.stamp)
    if isinstance(msg, LearningPlan):
        return EventKind.PLAN, msg.plan_id, msg.plan_id, stamp
    if isinstance(msg, Evidence):
        return EventKind.EVIDENCE, msg.evidence_id, msg.plan_id, stamp
    if isinstance(msg, CandidateUpdate):
        return EventKind.CANDIDATE, msg.candidate_id, msg.plan_id, stamp
    if isinstance(msg, VerificationResult):
        return EventKind.VERIFICATION, msg.candidate_id, msg.plan_id, stamp
    if isinstance(msg, LearningObjects):
        return EventKind.LEARNING_OBJECTS, str(msg.revision), '', stamp
    if isinstance(msg, RoutineExecution):
        return EventKind.EXECUTION, msg.execution_id, msg.routine, stamp
    if isinstance(msg, ActionStep):
        return EventKind.ACTION_STEP, f'{msg.execution_id}/{msg.index}', msg.routine, stamp
    raise TypeError(f'no event kind for message type {type(msg).__name__}')


def fill_recall_response(store: KnowledgeStore, request: Recall.Request,
                         response: Recall.Response) -> Recall.Response:
    """Answer a Recall request from the store (the payloads are the original messages)."""
    totals = store.totals()
    response.total_observations = totals.observations
    response.total_labelled = totals.labelled
    if request.kind == Recall.Request.KIND_OBSERVATIONS:
        query = store.observations(list(request.episode_ids), request.labelled_only,
                                   int(request.max_results))
        response.observations = [r.payload for r in query.records]
        response.labels = query.labels
        response.missing_episode_ids = query.missing_episode_ids
        response.success = True
        response.message = (f'{len(query.records)} observation(s), '
                            f'{len(query.missing_episode_ids)} missing')
        return response
    if request.kind == Recall.Request.KIND_EXECUTIONS:
        # routine filter through the record's plan id (the routine name), goal on the payload
        records = [r for r in store.events(EventKind.EXECUTION, request.routine, 0)
                   if not request.goal or r.payload.goal == request.goal]
        if request.max_results:
            records = records[-int(request.max_results):]
        response.executions = [r.payload for r in records]
        response.success = True
        response.message = f'{len(records)} execution record(s)'
        return response
    if request.kind not in _RECALL_EVENTS:
        known = ', '.join(f'{k}' for k in [Recall.Request.KIND_OBSERVATIONS,
                                           Recall.Request.KIND_EXECUTIONS, *_RECALL_EVENTS])
        response.success = False
        response.message = f'unknown recall kind {request.kind}; known kinds: {known}'
        return response
    kind, field_name = _RECALL_EVENTS[request.kind]
    records = store.events(kind, request.plan_id, int(request.max_results))
    setattr(response, field_name, [r.payload for r in records])
    response.success = True
    response.message = f'{len(records)} {kind.value} record(s)'
    return response


class MemoryNode(Node):
    """Holds K_t: observations, labels, plans, evidence, candidates, verifications, O_t,
    routine executions and action steps."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('memory_node', **kwargs)
        self.declare_parameter('max_rejections_kept', 100, ParameterDescriptor(
            description='How many recent rejected observations (with their reason) are kept',
            integer_range=[IntegerRange(from_value=1, to_value=100_000, step=1)],
            read_only=True))
        self.store = KnowledgeStore(
            max_rejections_kept=self.get_parameter('max_rejections_kept').value)

        self.create_subscription(Observation, topics.OBSERVATIONS, self._on_observation, EVENT_QOS)
        self.create_subscription(LabelFeedback, topics.LABELS, self._on_label, EVENT_QOS)
        for msg_type, topic in [(LearningPlan, topics.PLANS), (Evidence, topics.EVIDENCE),
                                (CandidateUpdate, topics.CANDIDATES),
                                (VerificationResult, topics.VERIFICATIONS)]:
            self.create_subscription(msg_type, topic, self._on_event, EVENT_QOS)
        self.create_subscription(LearningObjects, topics.LEARNING_OBJECTS, self._on_event,
                                 LATCHED_QOS)
        self.create_subscription(RoutineExecution, topics.EXECUTIONS, self._on_execution,
                                 EVENT_QOS)
        self.create_subscription(ActionStep, topics.ACTION_STEPS, self._on_event, EVENT_QOS)
        self.create_service(Recall, topics.RECALL, self._on_recall)
        self.get_logger().info('memory ready')

    def _on_observation(self, msg: Observation) -> None:
        try:
            stored = self.store.add_observation(observation_from_msg(msg), payload=msg)
        except ValueError as err:
            self.store.note_rejected(msg.episode_id, str(err))
            self.get_logger().warning(f'rejected observation: {err}')
            return
        if not stored:
            self.get_logger().warning(
                f'duplicate observation for episode {msg.episode_id!r} ignored (first one kept; '
                f'{self.store.totals().duplicate_observations} duplicate(s) so far)')

    def _on_label(self, msg: LabelFeedback) -> None:
        try:
            conflict = self.store.add_label(msg.episode_id, msg.label,
                                            stamp_to_ns(msg.header.stamp))
        except ValueError as err:
            self.get_logger().warning(f'rejected label feedback: {err}')
            return
        if conflict:
            self.get_logger().warning(
                f'conflicting label {msg.label!r} for episode {msg.episode_id!r}: kept as the '
                f'latest ({self.store.totals().label_conflicts} conflict(s) so far)')

    def _on_event(self, msg: Any) -> None:
        kind, record_id, plan_id, stamp = event_from_msg(msg)
        self.store.add_event(kind, record_id, plan_id, stamp, payload=msg)

    def _on_execution(self, msg: RoutineExecution) -> None:
        try:
            execution_from_msg(msg)
        except ValueError as err:
            self.get_logger().warning(f'rejected routine execution: {err}')
            return
        self._on_event(msg)

    def _on_recall(self, request: Recall.Request, response: Recall.Response) -> Recall.Response:
        try:
            fill_recall_response(self.store, request, response)
        except Exception as err:  # noqa: BLE001 - a bad request must not stop the node
            response.success = False
            response.message = f'recall failed: {err!r}'
        if not response.success:
            self.get_logger().warning(f'recall refused: {response.message}')
        return response


def main(args: list[str] | None = None) -> None:
    run_node(MemoryNode, args=args)


if __name__ == '__main__':
    main()
