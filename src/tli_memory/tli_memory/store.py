"""The knowledge K_t as a plain-Python store: observations joined with label feedback, and events.

The store is the core of the memory node and knows nothing about ROS. Every record carries an
opaque ``payload`` that the store keeps but never looks into (the node keeps the original message
there). Records are immutable and get an arrival sequence number, so a durable backend can append
them to a log and rebuild the same state by replaying it in sequence order; everything a query
needs is in the records themselves.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
import enum
from typing import Any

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
        self._labels: dict[str, LabelRecord] = {}
        self._events: list[EventRecord] = []
        # indexes, so that recall does not scan the whole log as it grows
        self._by_kind: dict[EventKind, list[EventRecord]] = {k: [] for k in EventKind}
        self._by_plan: dict[tuple[EventKind, str], list[EventRecord]] = {}
        self._labelled = 0   # observations that have a label
        self._schema = FeatureSchema()
        self._duplicates = 0
        self._conflicts = 0
        self._rejected = 0
        self._recent_rejections: deque[tuple[str, str]] = deque(maxlen=max_rejections_kept)

    # --- ingestion -------------------------------------------------------------------------------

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
        self._observations[features.episode_id] = ObservationRecord(
            episode_id=features.episode_id, stamp_ns=features.stamp_ns, seq=self._next_seq(),
            features=features, payload=payload)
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
            self._labels[episode_id] = LabelRecord(episode_id, label, stamp_ns, self._next_seq())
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
