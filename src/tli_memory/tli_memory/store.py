"""The knowledge K_t as a plain-Python store: observations joined with label feedback, and events.

The store is the core of the memory node and knows nothing about ROS. Every record carries an
opaque ``payload`` that the store keeps but never looks into (the node keeps the original message
there). Records are immutable and get an arrival sequence number, so a durable backend can append
them to a log and rebuild the same state by replaying it in sequence order; everything a query
needs is in the records themselves.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import enum
from typing import Any

import numpy as np

from tli_common.features import FeatureSchema, FeatureSet


class EventKind(str, enum.Enum):
    """Kinds of event records K_t keeps besides observations and labels."""

    EVIDENCE = 'evidence'
    PLAN = 'plan'
    CANDIDATE = 'candidate'
    VERIFICATION = 'verification'
    LEARNING_OBJECTS = 'learning_objects'
    EXECUTION = 'execution'          # a routine execution (RoutineExecution)
    ACTION_STEP = 'action_step'      # one step an action server executed (ActionStep)


@dataclass(frozen=True)
class ObservationRecord:
    """One stored observation: the validated features of an episode and its arrival order."""

    episode_id: str
    stamp_ns: int
    seq: int
    features: FeatureSet
    payload: Any = None


@dataclass(frozen=True)
class LabelRecord:
    """The latest label feedback for one episode (it may precede its observation)."""

    episode_id: str
    label: str
    stamp_ns: int
    seq: int


@dataclass(frozen=True)
class EventRecord:
    """One event (plan, evidence, candidate, verification, O_t revision) with its own id."""

    kind: EventKind
    record_id: str
    plan_id: str
    stamp_ns: int
    seq: int
    payload: Any = None


@dataclass(frozen=True)
class ObservationQuery:
    """The answer to an observation query: records in arrival order with their aligned labels."""

    records: list[ObservationRecord]
    labels: list[str]
    missing_episode_ids: list[str]


@dataclass(frozen=True)
class RelatedQuery:
    """The answer to a related-records query.

    ``observations`` closest first when the query has features (``distances`` aligned), else in
    arrival order with distance 0; ``labels`` aligned with them; ``executions`` in arrival order.
    """

    observations: list[ObservationRecord]
    labels: list[str]
    distances: list[float]
    executions: list[EventRecord]


class _FeatureMatrix:
    """Concatenated values of one feature tuple for every observation that has all of them.

    Rows are in arrival order and the matrix grows (capacity doubling) as observations arrive,
    so a query only stacks the observations added since the previous query.
    """

    def __init__(self, names: tuple[str, ...], width: int) -> None:
        self.names = names
        self.scanned = 0                       # observations of the store looked at so far
        self.rows: list[ObservationRecord] = []
        self.row_of: dict[str, int] = {}       # episode id -> row
        self._values = np.empty((64, width))

    @property
    def values(self) -> np.ndarray:
        return self._values[:len(self.rows)]

    def extend(self, records: Sequence[ObservationRecord]) -> None:
        for record in records:
            features = record.features.features
            if not all(n in features for n in self.names):
                continue
            if len(self.rows) == len(self._values):
                grown = np.empty((2 * len(self._values), self._values.shape[1]))
                grown[:len(self.rows)] = self._values
                self._values = grown
            self._values[len(self.rows)] = record.features.vector(self.names)
            self.row_of[record.episode_id] = len(self.rows)
            self.rows.append(record)
        self.scanned += len(records)


def is_subsequence(pattern: Sequence[str], sequence: tuple[str, ...] | list[str]) -> bool:
    """True when ``pattern`` occurs in ``sequence`` in order, not necessarily adjacent."""
    position = 0
    for item in pattern:
        try:
            position = sequence.index(item, position) + 1
        except ValueError:
            return False
    return True


@dataclass(frozen=True)
class Totals:
    """Sizes and data-quality counters of K_t."""

    observations: int
    labelled: int
    pending_labels: int
    duplicate_observations: int
    label_conflicts: int
    rejected_observations: int
    events: dict[str, int] = field(default_factory=dict)


class KnowledgeStore:
    """In-memory K_t: append-only records plus the indexes the queries need.

    Rules: the first observation of an episode is kept and later ones are counted as duplicates;
    a label is joined to its observation by episode id whichever arrives first; a different second
    label for the same episode replaces the first and is counted as a conflict; component counts
    of every feature name must stay the same for the whole run (FeatureSchema).
    """

    def __init__(self, max_rejections_kept: int = 100) -> None:
        self.max_rejections_kept = max_rejections_kept
        self._seq = 0
        self._observations: dict[str, ObservationRecord] = {}  # insertion order = arrival order
        self._observation_list: list[ObservationRecord] = []   # the same, indexable
        self._labels: dict[str, LabelRecord] = {}
        self._episodes_by_label: dict[str, set[str]] = {}
        self._matrices: dict[tuple[str, ...], _FeatureMatrix] = {}
        # (goal, acting actions) of execution events, memoised for the functions that gave them
        # (aligned with the EXECUTION events) and indexed by goal
        self._execution_actions: list[tuple[str, ...]] = []
        self._executions_by_goal: dict[str, list[int]] = {}
        self._execution_key_functions: tuple[Callable, Callable] | None = None
        self._events: list[EventRecord] = []
        # indexes, so that recall does not scan the whole log as it grows
        self._by_kind: dict[EventKind, list[EventRecord]] = {k: [] for k in EventKind}
        self._by_plan: dict[tuple[EventKind, str], list[EventRecord]] = {}
        # a digest of every message ingested (`delivered`): the same message delivered again
        # (a durable writer's history, to a restarted memory or after an outage) is known
        self._delivered: set[bytes] = set()
        self._labelled = 0   # observations that have a label
        self._schema = FeatureSchema()
        self._duplicates = 0
        self._conflicts = 0
        self._rejected = 0
        self._recent_rejections: deque[tuple[str, str]] = deque(maxlen=max_rejections_kept)

    # --- ingestion -------------------------------------------------------------------------------

    def delivered(self, digest: bytes) -> None:
        """Note the message with this digest as in K_t (`was_delivered` then knows it)."""
        # a store from a snapshot of an earlier format has no digests yet
        self.__dict__.setdefault('_delivered', set()).add(digest)

    def was_delivered(self, digest: bytes) -> bool:
        """Whether the message with this digest was ingested before (nothing noted)."""
        return digest in self.__dict__.get('_delivered', ())

    def add_observation(self, features: FeatureSet, payload: Any = None) -> bool:
        """Store an observation; False when its episode is already held (counted as duplicate).

        Raises ValueError when a feature's component count differs from earlier observations;
        the schema learns nothing from a rejected observation (the caller counts the rejection
        with note_rejected, as it does for observations that fail its own validation).
        """
        trial = FeatureSchema()
        trial.sizes_ = dict(self._schema.sizes_)
        trial.check(features)
        if features.episode_id in self._observations:
            self._duplicates += 1
            return False
        self._schema = trial
        self._labelled += features.episode_id in self._labels
        record = ObservationRecord(
            episode_id=features.episode_id, stamp_ns=features.stamp_ns, seq=self._next_seq(),
            features=features, payload=payload)
        self._observations[features.episode_id] = record
        self._observation_list.append(record)
        return True

    def add_label(self, episode_id: str, label: str, stamp_ns: int = 0) -> bool:
        """Record label feedback; True when it replaced a different earlier label (a conflict)."""
        if not episode_id:
            raise ValueError('label feedback has an empty episode_id')
        if not label:
            raise ValueError(f'label feedback for episode {episode_id!r} has an empty label')
        previous = self._labels.get(episode_id)
        conflict = previous is not None and previous.label != label
        if conflict:
            self._conflicts += 1
        if previous is None:
            self._labelled += episode_id in self._observations
        if previous is None or conflict:
            if previous is not None:
                self._episodes_by_label[previous.label].discard(episode_id)
            self._labels[episode_id] = LabelRecord(episode_id, label, stamp_ns, self._next_seq())
            self._episodes_by_label.setdefault(label, set()).add(episode_id)
        return conflict

    def add_event(self, kind: EventKind | str, record_id: str, plan_id: str = '',
                  stamp_ns: int = 0, payload: Any = None) -> EventRecord:
        """Append an event record; events are a log, so a repeated id is kept as a new entry."""
        record = EventRecord(kind=EventKind(kind), record_id=record_id, plan_id=plan_id,
                             stamp_ns=stamp_ns, seq=self._next_seq(), payload=payload)
        self._events.append(record)
        self._by_kind[record.kind].append(record)
        self._by_plan.setdefault((record.kind, plan_id), []).append(record)
        return record

    def note_rejected(self, episode_id: str, reason: str) -> None:
        """Count an observation that failed validation (kept with its reason, bounded)."""
        self._rejected += 1
        self._recent_rejections.append((episode_id, reason))

    # --- queries ---------------------------------------------------------------------------------

    def label(self, episode_id: str) -> str:
        """The latest label of an episode, or '' when there is none."""
        record = self._labels.get(episode_id)
        return record.label if record is not None else ''

    def observations(self, episode_ids: Sequence[str] | None = None, labelled_only: bool = False,
                     max_results: int = 0) -> ObservationQuery:
        """Observations in arrival order, optionally only the given episodes and/or labelled ones.

        ``missing_episode_ids`` lists requested episodes the store does not hold (in request
        order); a held but unlabelled episode filtered out by ``labelled_only`` is not missing.
        ``max_results`` > 0 keeps the most recent ones.
        """
        if episode_ids:
            wanted = list(dict.fromkeys(episode_ids))
            missing = [e for e in wanted if e not in self._observations]
            records = sorted((self._observations[e] for e in wanted if e in self._observations),
                             key=lambda r: r.seq)
        else:
            missing = []
            records = list(self._observations.values())
        if labelled_only:
            records = [r for r in records if r.episode_id in self._labels]
        if max_results > 0:
            records = records[-max_results:]
        labels = [self.label(r.episode_id) for r in records]
        return ObservationQuery(records=records, labels=labels, missing_episode_ids=missing)

    def recent_observations(self, count: int, labelled_only: bool = False) -> ObservationQuery:
        """The ``count`` most recent observations (all when count <= 0)."""
        return self.observations(labelled_only=labelled_only, max_results=count)

    def events(self, kind: EventKind | str, plan_id: str = '',
               max_results: int = 0) -> list[EventRecord]:
        """Events of one kind in arrival order, optionally of one plan; most recent N if given."""
        kind = EventKind(kind)
        records = self._by_plan.get((kind, plan_id), []) if plan_id else self._by_kind[kind]
        return records[-max_results:] if max_results > 0 else list(records)

    def latest_event(self, kind: EventKind | str) -> EventRecord | None:
        records = self.events(kind, max_results=1)
        return records[0] if records else None

    def related(self, query_features: Sequence[str] = (), query_values: Sequence[float] = (),
                query_labels: Sequence[str] = (), goal: str = '',
                query_actions: Sequence[str] = (), max_results: int = 0,
                goal_of: Callable[[Any], str] | None = None,
                actions_of: Callable[[Any], Sequence[str]] | None = None) -> RelatedQuery:
        """Observations and executions related to a query (any part of it may be empty).

        Shared inputs: with ``query_features``, observations that have all of them, closest first
        by Euclidean distance of their concatenated values to ``query_values`` (one sample, or
        several concatenated: each keeps its ``max_results`` closest, ranked by the smallest
        distance to any sample). Shared outputs:
        with ``query_labels``, observations labelled with one of them (with features too: only
        those, ranked by distance; without: arrival order, distance 0). Executions (events of
        kind EXECUTION): with ``goal`` the ones for that goal, with ``query_actions`` the ones
        whose acting actions contain them in order (both: both hold); ``goal_of`` and
        ``actions_of`` read them from an execution's payload (the store never looks into it).
        ``max_results`` > 0 keeps the closest observations and the most recent executions.

        Raises ValueError for an empty query, an unknown or repeated feature name, values whose
        count differs from the features' component counts, or non-finite values.
        """
        features = tuple(query_features)
        labels = tuple(dict.fromkeys(query_labels))
        actions = tuple(query_actions)
        if len(query_values) and not features:
            raise ValueError(f'query_values given ({len(query_values)}) without query_features')
        if not (features or labels or goal or actions):
            raise ValueError('related query is empty: give query_features with query_values, '
                             'query_labels, goal and/or query_actions')
        observations, distances = self._related_observations(features, query_values, labels,
                                                             max_results)
        executions = self._related_executions(goal, actions, max_results, goal_of, actions_of)
        return RelatedQuery(observations=observations,
                            labels=[self.label(r.episode_id) for r in observations],
                            distances=distances, executions=executions)

    def _query_vector(self, features: tuple[str, ...], values: Sequence[float]) -> np.ndarray:
        """The query's samples as rows (one or several: a multiple of the features' width)."""
        vector = np.asarray(values, dtype=float).ravel()
        if not features:
            if vector.size:
                raise ValueError(f'query_values given ({vector.size}) without query_features')
            return vector.reshape(0, 0)
        if len(set(features)) != len(features):
            raise ValueError(f'query_features {list(features)} name a feature twice')
        sizes = self._schema.sizes_
        unknown = [n for n in features if n not in sizes]
        if unknown:
            raise ValueError(f'unknown query feature(s) {unknown}; memory holds '
                             f'{sorted(sizes)}')
        expected = sum(sizes[n] for n in features)
        if vector.size == 0 or vector.size % expected:
            counts = ', '.join(f'{n}: {sizes[n]}' for n in features)
            raise ValueError(f'query_values has {vector.size} value(s), query_features need '
                             f'{expected} per sample ({counts})')
        if not np.all(np.isfinite(vector)):
            raise ValueError(f'query_values must be finite, got {vector.tolist()[:12]}')
        return vector.reshape(-1, expected)

    def _matrix(self, features: tuple[str, ...]) -> _FeatureMatrix:
        matrix = self._matrices.get(features)
        if matrix is None:
            width = sum(self._schema.sizes_[n] for n in features)
            matrix = self._matrices[features] = _FeatureMatrix(features, width)
        matrix.extend(self._observation_list[matrix.scanned:])
        return matrix

    def _related_observations(self, features: tuple[str, ...], values: Sequence[float],
                              labels: tuple[str, ...], max_results: int
                              ) -> tuple[list[ObservationRecord], list[float]]:
        vector = self._query_vector(features, values)
        wanted = set().union(*(self._episodes_by_label.get(lb, ()) for lb in labels))
        if not features:
            records = sorted((self._observations[e] for e in wanted if e in self._observations),
                             key=lambda r: r.seq)
            if max_results > 0:
                records = records[-max_results:]
            return records, [0.0] * len(records)
        matrix = self._matrix(features)
        if labels:
            rows = np.array(sorted(matrix.row_of[e] for e in wanted if e in matrix.row_of),
                            dtype=np.intp)
        else:
            rows = np.arange(len(matrix.rows))
        if rows.size == 0:
            return [], []
        values = matrix.values[rows]
        if len(vector) == 1:
            distance = np.linalg.norm(values - vector[0], axis=1)
        else:
            # several samples: each keeps its max_results closest, a record its smallest
            # distance to any of them (one sample at a time: memory stays linear in the rows)
            distance = np.full(rows.size, np.inf)
            keep = np.zeros(rows.size, dtype=bool)
            for sample in vector:
                d = np.linalg.norm(values - sample, axis=1)
                if 0 < max_results < rows.size:
                    keep[np.argpartition(d, max_results - 1)[:max_results]] = True
                np.minimum(distance, d, out=distance)
            if 0 < max_results < rows.size:
                rows, distance = rows[keep], distance[keep]
            order = np.argsort(distance, kind='stable')
            return ([matrix.rows[i] for i in rows[order]],
                    [float(d) for d in distance[order]])
        if 0 < max_results < rows.size:
            keep = np.argpartition(distance, max_results - 1)[:max_results]
            keep.sort()   # back to arrival order, so that ties stay in arrival order below
            rows, distance = rows[keep], distance[keep]
        order = np.argsort(distance, kind='stable')
        return ([matrix.rows[i] for i in rows[order]],
                [float(d) for d in distance[order]])

    def _related_executions(self, goal: str, actions: tuple[str, ...], max_results: int,
                            goal_of: Callable[[Any], str] | None,
                            actions_of: Callable[[Any], Sequence[str]] | None
                            ) -> list[EventRecord]:
        if not (goal or actions):
            return []
        if goal_of is None or actions_of is None:
            raise ValueError('related executions need goal_of and actions_of to read them')
        if self._execution_key_functions != (goal_of, actions_of):
            self._execution_actions, self._executions_by_goal = [], {}
            self._execution_key_functions = (goal_of, actions_of)
        executions = self._by_kind[EventKind.EXECUTION]
        for index in range(len(self._execution_actions), len(executions)):
            payload = executions[index].payload
            self._execution_actions.append(tuple(actions_of(payload)))
            self._executions_by_goal.setdefault(goal_of(payload), []).append(index)
        indices = self._executions_by_goal.get(goal, []) if goal else range(len(executions))
        if actions:
            indices = [i for i in indices if is_subsequence(actions, self._execution_actions[i])]
        records = [executions[i] for i in indices]
        return records[-max_results:] if max_results > 0 else records

    def recent_rejections(self) -> list[tuple[str, str]]:
        """(episode_id, reason) of the most recent rejected observations."""
        return list(self._recent_rejections)

    def feature_sizes(self) -> dict[str, int]:
        """Component count of every feature name seen so far."""
        return dict(self._schema.sizes_)

    def totals(self) -> Totals:
        labelled = self._labelled
        counts = {k.value: len(records) for k, records in self._by_kind.items()}
        return Totals(observations=len(self._observations), labelled=labelled,
                      pending_labels=len(self._labels) - labelled,
                      duplicate_observations=self._duplicates, label_conflicts=self._conflicts,
                      rejected_observations=self._rejected, events=counts)

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq
