"""Memory node: ingests observations, label feedback, thinking/learning events, routine
executions and executed action steps into K_t and answers Recall requests.

With the ``store`` parameter K_t is durable: every message received is first appended to a
journal (tli_memory.journal) and then ingested; on start the journal is replayed through the
same ingestion, which rebuilds the identical K_t (counters of rejected and duplicate records
included). Every ``snapshot_every`` messages (and when the node stops) K_t is written to a
snapshot beside the journal (``<store>.snapshot``, tli_memory.snapshot) and the journal rows it
holds are compacted away: a restart loads the snapshot and replays only the rows after it.
"""

from __future__ import annotations

from collections.abc import Iterable
import hashlib
import os
import sqlite3
import time
from typing import Any

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from tli_msgs.msg import (ActionStep, CandidateUpdate, Evidence, LabelFeedback, LearningObjects,
                          LearningPlan, Observation, RoutineExecution, RoutineStep,
                          VerificationResult)
from tli_msgs.srv import Recall

from tli_common import topics
from tli_common.conversions import (execution_from_msg, message_class, observation_from_msg,
                                    stamp_to_ns)
from tli_common.counted_log import CountedLog
from tli_common.drain import drain
from tli_common.node_main import run_node
from tli_common.parameters import Param, ParameterTable
from tli_common.readiness import Readiness
from tli_common.qos import EVENT_QOS, LATCHED_QOS
from tli_common.sequence import PublisherCounts, SequenceGaps
from tli_memory.journal import Journal, JournalRow
from tli_memory.snapshot import LazyMessage, payload, read_snapshot, write_snapshot
from tli_memory.store import EventKind, KnowledgeStore

# Topics memory subscribes to (and journals), with their message types, in one place.
INPUT_TOPICS = tuple(topics.MEMORY_INPUTS.items())
LATCHED_INPUTS = {topics.LEARNING_OBJECTS}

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


def message_digest(topic: str, data: bytes) -> bytes:
    """What identifies one message memory ingests: its topic and its CDR bytes (a message
    delivered again is the same bytes; two messages that differ in any field are not)."""
    digest = hashlib.blake2b(digest_size=16)
    digest.update(topic.encode())
    digest.update(b'\0')
    digest.update(data)
    return digest.digest()


def ingest(store: KnowledgeStore, msg: Any, data: bytes | None = None,
           msgtype: str = '') -> tuple[str, str]:
    """Feed one received message into the store: the one dispatch of live and replayed messages.
    With its CDR bytes (`data`, type `msgtype`) the record's payload keeps them beside the
    message (a snapshot then writes them as they are).

    Returns ('', '') or (kind, warning) to log: a rejected or duplicate record, a label
    conflict; the store's counters already account for it. TypeError for a message type memory
    does not keep.
    """
    kept = LazyMessage(data, msgtype, msg) if data is not None else msg
    if isinstance(msg, Observation):
        try:
            stored = store.add_observation(observation_from_msg(msg), payload=kept)
        except ValueError as err:
            store.note_rejected(msg.episode_id, str(err))
            return 'rejected observation(s)', f'rejected observation: {err}'
        if not stored:
            return ('duplicate observation(s)', f'duplicate observation for episode '
                    f'{msg.episode_id!r} ignored (the first one kept)')
        return '', ''
    if isinstance(msg, LabelFeedback):
        try:
            conflict = store.add_label(msg.episode_id, msg.label, stamp_to_ns(msg.header.stamp))
        except ValueError as err:
            return 'rejected label feedback(s)', f'rejected label feedback: {err}'
        if conflict:
            return ('label conflict(s)', f'conflicting label {msg.label!r} for episode '
                    f'{msg.episode_id!r}: kept as the latest')
        return '', ''
    if isinstance(msg, RoutineExecution):
        try:
            execution_from_msg(msg)
        except ValueError as err:
            return 'rejected routine execution(s)', f'rejected routine execution: {err}'
    kind, record_id, plan_id, stamp = event_from_msg(msg)
    store.add_event(kind, record_id, plan_id, stamp, payload=kept)
    return '', ''


def replay(store: KnowledgeStore, rows: Iterable[JournalRow]) -> tuple[int, list[str]]:
    """Ingest journaled rows in order; (rows ingested, problems of the rows skipped).

    A row whose type is unknown or whose bytes do not deserialize is skipped, never fatal.
    """
    classes: dict[str, Any] = {}
    restored, skipped = 0, []
    for row in rows:
        try:
            if row.msgtype not in classes:
                classes[row.msgtype] = message_class(row.msgtype)
            msg = deserialize_message(row.data, classes[row.msgtype])
            ingest(store, msg, row.data, row.msgtype)
            store.delivered(message_digest(row.topic, row.data))
        except Exception as err:  # noqa: BLE001 - one bad row must not lose the rest
            skipped.append(f'row {row.seq} ({row.topic}, {row.msgtype}): {err!r}')
            continue
        restored += 1
    return restored, skipped


def _message(value: Any) -> Any:
    return value.get() if isinstance(value, LazyMessage) else value


def execution_goal(msg: RoutineExecution) -> str:
    return _message(msg).goal


def execution_actions(msg: RoutineExecution) -> tuple[str, ...]:
    """The acting steps' actions of an execution (as Execution.acting_actions)."""
    return tuple(s.action for s in _message(msg).steps if s.kind == RoutineStep.KIND_ACT)


def fill_recall_response(store: KnowledgeStore, request: Recall.Request,
                         response: Recall.Response) -> Recall.Response:
    """Answer a Recall request from the store (the payloads are the original messages)."""
    totals = store.totals()
    response.total_observations = totals.observations
    response.total_labelled = totals.labelled
    if request.kind == Recall.Request.KIND_OBSERVATIONS:
        query = store.observations(list(request.episode_ids), request.labelled_only,
                                   int(request.max_results))
        if request.without_features:
            response.episode_ids = [r.episode_id for r in query.records]
        else:
            response.observations = [payload(r) for r in query.records]
        response.labels = query.labels
        response.missing_episode_ids = query.missing_episode_ids
        response.success = True
        response.message = (f'{len(query.records)} observation(s), '
                            f'{len(query.missing_episode_ids)} missing')
        return response
    if request.kind == Recall.Request.KIND_EXECUTIONS:
        # routine filter through the record's plan id (the routine name), goal on the payload
        records = [r for r in store.events(EventKind.EXECUTION, request.routine, 0)
                   if not request.goal or payload(r).goal == request.goal]
        if request.max_results:
            records = records[-int(request.max_results):]
        response.executions = [payload(r) for r in records]
        response.success = True
        response.message = f'{len(records)} execution record(s)'
        return response
    if request.kind == Recall.Request.KIND_RELATED:
        try:
            related = store.related(
                list(request.query_features), list(request.query_values),
                list(request.query_labels), request.goal, list(request.query_actions),
                int(request.max_results), goal_of=execution_goal, actions_of=execution_actions)
        except ValueError as err:
            response.success = False
            response.message = f'bad related query: {err}'
            return response
        response.observations = [payload(r) for r in related.observations]
        response.labels = related.labels
        response.distances = related.distances
        response.executions = [payload(r) for r in related.executions]
        response.success = True
        response.message = (f'{len(related.observations)} related observation(s), '
                            f'{len(related.executions)} related execution(s)')
        return response
    if request.kind not in _RECALL_EVENTS:
        known = ', '.join(f'{k}' for k in [Recall.Request.KIND_OBSERVATIONS,
                                           Recall.Request.KIND_EXECUTIONS,
                                           Recall.Request.KIND_RELATED, *_RECALL_EVENTS])
        response.success = False
        response.message = f'unknown recall kind {request.kind}; known kinds: {known}'
        return response
    kind, field_name = _RECALL_EVENTS[request.kind]
    records = store.events(kind, request.plan_id, int(request.max_results))
    setattr(response, field_name, [payload(r) for r in records])
    response.success = True
    response.message = f'{len(records)} {kind.value} record(s)'
    return response


PARAMETERS = ParameterTable((
    Param('max_rejections_kept', 100,
          'How many recent rejected observations (with their reason) are kept', low=1,
          high=100_000),
    Param('store', '',
          'Journal file that makes K_t durable (replayed on start, every received message '
          'appended); empty: K_t in RAM only'),
    Param('snapshot_every', 20000,
          'With a store: write K_t to <store>.snapshot every this many journaled messages (and '
          'on stop) and compact the journal; 0: never', low=0, high=10_000_000, dynamic=True),
))


class MemoryNode(Node):
    """Holds K_t: observations, labels, plans, evidence, candidates, verifications, O_t,
    routine executions and action steps; optionally durable in a journal."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('memory_node', **kwargs)
        settings = PARAMETERS.declare(self)
        self.store = KnowledgeStore(max_rejections_kept=settings['max_rejections_kept'])
        self.journal: Journal | None = None
        self.skipped_rows: list[str] = []
        self._warn = CountedLog(self.get_logger().warning)
        self._live: set[bytes] = set()   # digests of the messages this node ingested itself
        # its own call site: rclpy refuses a second severity from one logging line
        self._note = CountedLog(lambda text: self.get_logger().info(text))
        # messages lost before memory: gaps in a topic's one publisher's sequence numbers
        # (publisher counts asked at most once a second per topic)
        self.gaps = SequenceGaps()
        self._publisher_count = PublisherCounts(self.count_publishers)
        self.snapshot_every = int(settings['snapshot_every'])
        PARAMETERS.on_change(self, attributes={'snapshot_every': 'snapshot_every'})
        self.snapshot_path = None
        self._since_snapshot = 0
        self._snapshot_child: tuple[int, int, float] | None = None
        path = settings['store']
        if path:
            self.journal = Journal(path)   # ValueError for a file that is no journal: no start
            self.snapshot_path = self.journal.path.with_name(self.journal.path.name + '.snapshot')
            self._restore()

        # the journal keeps the names as resolved here (namespace, remaps), as bags do
        # raw: the journal keeps the bytes that travelled; each callback takes what else its
        # subscription holds and journals it in one transaction (tli_common.drain)
        self._subscriptions_by_topic = {
            topic: self.create_subscription(
                message_class(msgtype), topic, self._handler(topic, msgtype),
                LATCHED_QOS if topic in LATCHED_INPUTS else EVENT_QOS, raw=True)
            for topic, msgtype in INPUT_TOPICS}
        self.create_service(Recall, topics.RECALL, self._on_recall)
        if self.journal is not None and self.snapshot_every:
            self.create_timer(0.5, self._snapshot_done)
        # ready once observations and labels reach it, and every other input whose publisher
        # the graph shows (executions, action steps, plans, ...)
        required = (topics.OBSERVATIONS, topics.LABELS)
        self.readiness = Readiness(
            self, [self._subscriptions_by_topic[t] for t in required],
            optional=[s for t, s in self._subscriptions_by_topic.items() if t not in required])
        self.get_logger().info('memory ready')
    def _restore(self) -> None:
        """K_t from the snapshot (if any) and the journal rows after it. A journal compacted
        past its start whose snapshot cannot be read would give a K_t missing those rows: the
        node refuses to start (ValueError) instead."""
        started = time.perf_counter()
        after, source = 0, 'journal'
        if self.snapshot_path.exists():
            try:
                snapshot = read_snapshot(self.snapshot_path)
                snapshot.store.max_rejections_kept = self.store.max_rejections_kept
                self.store, after = snapshot.store, snapshot.seq
                source = f'snapshot (through row {after}) and journal'
            except ValueError as err:
                self.get_logger().error(f'{err}; replaying the journal instead')
        first = self.journal.first_seq()
        if first > after + 1:
            raise ValueError(
                f'journal {self.journal.path} starts at row {first} (compacted) but the '
                f'snapshot {self.snapshot_path} holding the rows before it '
                + ('is missing' if not after else f'ends at row {after}')
                + ': restore that snapshot, or rebuild K_t from the bags '
                  '(python -m tli_memory.rebuild) into a new store')
        restored, self.skipped_rows = replay(self.store, self.journal.replay(after))
        elapsed = time.perf_counter() - started
        for problem in self.skipped_rows[:20]:
            self.get_logger().error(f'journal {self.journal.path}: skipped unreadable {problem}')
        totals = self.store.totals()
        self.get_logger().info(
            f'restored K_t from the {source} {self.journal.path} in {elapsed:.2f} s '
            f'({restored} journal row(s) replayed, {len(self.skipped_rows)} unreadable '
            f'skipped): '
            f'{totals.observations} observation(s), {totals.labelled} labelled, '
            f'{sum(totals.events.values())} event(s)')

    def _handler(self, topic: str, msgtype: str):
        resolved = self.resolve_topic_name(topic)
        cls = message_class(msgtype)

        def on_data(data: bytes, info: dict | None) -> None:
            received = [(data, info), *drain(self._subscriptions_by_topic[topic])]
            for _, message_info in received:
                self._count_lost(resolved, message_info)
            self.on_batch(resolved, msgtype, cls, [d for d, _ in received])
        return on_data

    def _count_lost(self, topic: str, info: dict | None) -> None:
        lost = self.gaps.see(topic, info, self._publisher_count(topic))
        if lost:
            self._warn('lost', f'{lost} message(s) on {topic} lost before memory '
                               f'({self.gaps.lost[topic]} on that topic)')

    def on_batch(self, topic: str, msgtype: str, cls: Any, batch: list[bytes]) -> None:
        """Serialized messages of one topic: journaled first, in one transaction (a message is
        acknowledged once committed, even if ingestion then rejects it), then ingested. A
        message K_t held before this node started (a durable publisher's history, delivered
        again to a restarted memory) is counted, not journaled or ingested again; what this
        node received itself is ingested however often it comes (a repeated bad message is
        rejected each time)."""
        digests = [message_digest(topic, data) for data in batch]
        fresh = [i for i, d in enumerate(digests)
                 if d in self._live or not self.store.was_delivered(d)]
        if len(fresh) < len(batch):
            repeated = len(batch) - len(fresh)
            self._note('repeated deliveries', f'{repeated} message(s) on {topic} delivered '
                       "again (a durable publisher's history): already in K_t, not ingested "
                       'twice')
            batch = [batch[i] for i in fresh]
            digests = [digests[i] for i in fresh]
            if not batch:
                return
        if self.journal is not None:
            now = time.time_ns()
            try:
                self.journal.append_many([(topic, msgtype, data, now) for data in batch])
            except sqlite3.Error as err:
                # not journaled -> not ingested, so that K_t stays what a replay gives
                self._warn('message(s) not journaled',
                           f'journal {self.journal.path}: cannot append {len(batch)} '
                           f'message(s) of {topic} ({err}); dropped')
                return
        for data, digest in zip(batch, digests):
            try:
                msg = deserialize_message(data, cls)
            except Exception as err:  # noqa: BLE001 - bytes that are no message of the type
                self._warn('undecodable message(s)', f'{topic}: undecodable {msgtype} '
                                                     f'({err!r}); journaled, not ingested')
                continue
            kind, warning = ingest(self.store, msg, data if self.journal else None, msgtype)
            self.store.delivered(digest)
            self._live.add(digest)
            if warning:
                self._warn(kind, warning)
        if self.journal is not None and self.snapshot_every:
            self._since_snapshot += len(batch)
            if self._since_snapshot >= self.snapshot_every:
                self.snapshot()

    def snapshot(self, wait: bool = False) -> None:
        """K_t to the snapshot file, then the journal rows it holds compacted away.

        Where the platform forks (Linux), a child process writes it from a copy-on-write image
        of the store while this node goes on ingesting (a snapshot of a large K_t takes seconds,
        and a node blocked that long falls behind a stream); the rows are compacted once the
        child has finished (`_snapshot_done`, polled by a timer). `wait` (on stop, elsewhere):
        written here and now."""
        if self.journal is None or self._snapshot_child is not None:
            return
        seq = self.journal.last_seq()
        self._since_snapshot = 0
        if not wait and hasattr(os, 'fork'):
            pid = os.fork()
            if pid == 0:                       # the child: write, and nothing else
                try:
                    write_snapshot(self.snapshot_path, self.store, seq)
                    os._exit(0)
                except BaseException:          # noqa: BLE001 - reported by the exit status
                    os._exit(1)
            self._snapshot_child = (pid, seq, time.perf_counter())
            return
        started = time.perf_counter()
        try:
            write_snapshot(self.snapshot_path, self.store, seq)
        except OSError as err:   # the journal still holds everything: nothing is lost
            self.get_logger().error(f'snapshot {self.snapshot_path} not written: {err}')
            return
        self._compacted(seq, started)

    def _snapshot_done(self, block: bool = False) -> None:
        if self._snapshot_child is None:
            return
        pid, seq, started = self._snapshot_child
        done, status = os.waitpid(pid, 0 if block else os.WNOHANG)
        if done == 0:
            return
        self._snapshot_child = None
        if os.waitstatus_to_exitcode(status) != 0:
            self.get_logger().error(f'snapshot {self.snapshot_path} through row {seq} not '
                                    'written (its process failed); the journal keeps the rows')
            return
        self._compacted(seq, started)

    def _snapshot_seq(self) -> int:
        """The journal row the snapshot file holds K_t through (0: none)."""
        if self.snapshot_path is None or not self.snapshot_path.exists():
            return 0
        return self.journal.first_seq()     # compaction keeps that row as the anchor

    def _compacted(self, seq: int, started: float) -> None:
        deleted = self.journal.compact(seq)
        size = self.snapshot_path.stat().st_size
        self.get_logger().info(
            f'snapshot {self.snapshot_path} through journal row {seq} ({size / 1e6:.1f} MB) '
            f'in {time.perf_counter() - started:.2f} s; {deleted} journal row(s) compacted')

    def _on_recall(self, request: Recall.Request, response: Recall.Response) -> Recall.Response:
        try:
            fill_recall_response(self.store, request, response)
        except Exception as err:  # noqa: BLE001 - a bad request must not stop the node
            response.success = False
            response.message = f'recall failed: {err!r}'
        if not response.success:
            self.get_logger().warning(f'recall refused: {response.message}')
        return response

    def destroy_node(self) -> None:
        if self.journal is not None:
            self._snapshot_done(block=True)
            if self.snapshot_every and self.journal.last_seq() > self._snapshot_seq():
                self.snapshot(wait=True)        # a restart then replays nothing
            self.journal.close()
            self.journal = None
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(MemoryNode, args=args)


if __name__ == '__main__':
    main()
