"""The port between the thinking core and the graph (no ROS): what thinking asks of memory,
learning and the world, and what it tells them, as plain values.

The thinking node implements `Port` with rclpy clients and publishers
(`tli_thinking.ros_port.RosPort`); unit tests implement it with in-process fakes. Every method
that reaches another node is a coroutine; the core awaits them, so one implementation of the
loop serves both.

Constants mirror the interface package (`tli_msgs`) so that the core needs none of it; a test
checks that they agree.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from tli_common.features import FeatureSet
from tli_common.routines import Execution, Routine

from tli_thinking.objects import ModelRecord

# CandidateUpdate.OP_*
OP_ADD_INPUT_FEATURES = 0
OP_ADD_OUTPUTS = 2
OP_REPLACE_MODEL = 3
OP_REPLACE_ROUTINE = 4

# EvidenceRequest.SOURCE_* / PURPOSE_*: where evidence comes from and what it is for
WORLD = 'world'
MEMORY = 'memory'
EXECUTION = 'execution'
TRAIN = 0
HOLDOUT = 1

# The kinds of history memory holds that thinking can select as evidence sources (besides the
# features perception offers), and the control. EvidenceRequest.SOURCE_*.
UNKNOWN_CLUSTERS = 'unknown_clusters'
PARTIAL_MATCHES = 'partial_input_matches'
PAST_TASKS = 'past_similar_tasks'
SUCCESSFUL = 'successful_executions'
FAILED = 'failed_executions'
RANDOM_NOISE = 'random_noise'
HISTORY_SOURCES = (UNKNOWN_CLUSTERS, PARTIAL_MATCHES, PAST_TASKS, SUCCESSFUL, FAILED)
CONTROL_SOURCES = (RANDOM_NOISE,)

# LearningPlan.SCOPE_*: direct evidence, or widened to related history by one relation
DIRECT = ''
SHARED_INPUTS = 'shared_inputs'
SHARED_OUTPUTS = 'shared_outputs'
SHARED_GOAL = 'shared_goal'
SHARED_ACTIONS = 'shared_actions'
RELATIONS = (SHARED_INPUTS, SHARED_OUTPUTS, SHARED_GOAL, SHARED_ACTIONS)


class PortError(RuntimeError):
    """A service of the graph failed, refused or did not answer."""


# --- what thinking asks for ---------------------------------------------------------------------


@dataclass(frozen=True)
class LearnSpec:
    """One Learn request: ConstructData + Learn on episodes memory holds."""

    features: tuple[str, ...]
    train_ids: tuple[str, ...]
    check_ids: tuple[str, ...] = ()
    cv_folds: int = 0
    seed: int = 0
    model_type: str = ''
    select_model_type: bool = False
    assigned: Mapping[str, str] = field(default_factory=dict)   # labels thinking gives
    candidate_id: str = ''
    plan_id: str = ''
    operation: int = OP_REPLACE_MODEL
    changed: tuple[str, ...] = ()
    evidence_ids: tuple[str, ...] = ()
    publish: bool = False
    predictions_only: bool = False    # a verification split: no open-set check, not kept
    view_pairs: tuple[tuple[str, str], ...] = ()   # two views of one object each (variations)


@dataclass(frozen=True)
class LearnAnswer:
    model: ModelRecord
    check_ids: tuple[str, ...] = ()
    predictions: tuple[str, ...] = ()
    cv_accuracy: float = float('nan')
    classes: tuple[str, ...] = ()
    confusion: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    model_types: Mapping[str, float] = field(default_factory=dict)   # tried -> cv accuracy
    explained: tuple[bool, ...] = ()   # per check episode: explained by the model's classes
                                       # (empty for a predictions-only model)


@dataclass(frozen=True)
class OpenSetAnswer:
    model_id: str
    episode_ids: tuple[str, ...]
    explained: tuple[bool, ...]
    scores: tuple[float, ...]
    threshold: float
    labels: tuple[str, ...] = ()        # the model's label for each


@dataclass(frozen=True)
class Proposal:
    """What learning made of an execution history (ProposeRoutine)."""

    candidate: Routine | None
    support: int
    contradicting: int
    findings: tuple[str, ...]
    reason: str


@dataclass(frozen=True)
class PastUpdate:
    """A verified update of an earlier problem, as K_t keeps it (candidate + verification)."""

    candidate_id: str
    context: str
    features: tuple[str, ...] = ()        # inputs it added
    episode_ids: tuple[str, ...] = ()     # members of the category it added
    routine: Routine | None = None        # the routine it adopted
    goal: str = ''


@dataclass(frozen=True)
class PastPlan:
    """An earlier plan of K_t: which evidence it selected for which kind of need."""

    plan_id: str
    problem_id: str
    context: str
    source: str
    scope: str


@dataclass(frozen=True)
class Collected:
    """Episodes the world presented for a request and memory confirmed it holds."""

    episode_ids: tuple[str, ...]
    revisit_of: Mapping[str, str] = field(default_factory=dict)   # other view -> first view
    requested: int = 0


# --- what thinking tells the graph ---------------------------------------------------------------


@dataclass(frozen=True)
class Request:
    """One item of a plan's evidence (EvidenceRequest)."""

    source: str                 # WORLD, MEMORY, EXECUTION or a history kind
    count: int
    purpose: int = TRAIN
    description: str = ''
    labelled: bool = False
    episode_ids: tuple[str, ...] = ()


@dataclass(frozen=True)
class PlanRecord:
    """P_t (LearningPlan)."""

    plan_id: str
    problem_id: str
    strategy: str
    need: Any                    # reasoning.Need
    target: int
    evidence_source: str = ''
    scope: str = DIRECT
    selection: str = ''
    candidate_features: tuple[str, ...] = ()
    candidate_scores: tuple[float, ...] = ()
    requests: tuple[Request, ...] = ()
    protocol: Any = None         # reasoning.VerificationProtocol


@dataclass(frozen=True)
class EvidenceRecord:
    """E_t (Evidence): one collected batch."""

    evidence_id: str
    plan_id: str
    source: str
    purpose: int
    episode_ids: tuple[str, ...]
    cost: float
    evidence_source: str = ''
    scope: str = DIRECT
    records: int = 0
    related_ids: tuple[str, ...] = ()
    revisit_of: tuple[str, ...] = ()


@dataclass(frozen=True)
class CandidateRecord:
    """Delta O_t (CandidateUpdate) that thinking itself publishes (categories, routines)."""

    candidate_id: str
    plan_id: str
    operation: int
    outputs: tuple[str, ...] = ()
    episode_ids: tuple[str, ...] = ()
    evidence_ids: tuple[str, ...] = ()
    routine: Routine | None = None
    findings: tuple[str, ...] = ()
    features: tuple[str, ...] = ()


@dataclass(frozen=True)
class Criterion:
    """One test of a verification: its measured value against its threshold."""

    name: str
    value: float
    threshold: float
    passed: bool


@dataclass(frozen=True)
class Verdict:
    """v_t: the verdict on a candidate (VerificationResult)."""

    accepted: bool
    reason: str
    inconclusive: bool = False
    pending: bool = False        # more verification runs are needed before a verdict
    criteria: tuple[Criterion, ...] = ()
    baseline_scores: tuple[float, ...] = ()
    candidate_scores: tuple[float, ...] = ()
    mean_improvement: float = float('nan')
    lower_bound: float = float('nan')
    win_fraction: float = float('nan')
    holdout_baseline: float = float('nan')
    holdout_candidate: float = float('nan')


@dataclass(frozen=True)
class VerdictRecord:
    candidate_id: str
    plan_id: str
    verdict: Verdict
    evidence_ids: tuple[str, ...] = ()


@dataclass(frozen=True)
class LabelRecord:
    """Labels thinking gives the members of a verified new category (LabelFeedback)."""

    episode_ids: tuple[str, ...]
    label: str


@dataclass(frozen=True)
class OpenSetRecord:
    model_id: str
    outputs: tuple[str, ...]
    answer: OpenSetAnswer


class Port(Protocol):
    """Everything the thinking core needs from the graph."""

    # memory (K_t)
    async def observations(self, episode_ids: Sequence[str] = (), labelled_only: bool = False,
                           max_results: int = 0) -> list[FeatureSet]: ...
    async def labels(self, episode_ids: Sequence[str] = (), labelled_only: bool = False,
                     max_results: int = 0) -> dict[str, str]: ...
    async def related_observations(self, features: Sequence[str] = (),
                                   rows: np.ndarray | None = None, labels: Sequence[str] = (),
                                   max_results: int = 0) -> list[FeatureSet]: ...
    async def related_executions(self, goal: str = '', actions: Sequence[str] = (),
                                 max_results: int = 0) -> list[Execution]: ...
    async def executions(self, routine: str = '', goal: str = '') -> list[Execution]: ...
    async def past_updates(self) -> list[PastUpdate]: ...
    async def past_plans(self) -> list[PastPlan]: ...
    async def count_observations(self) -> int: ...
    async def count_labelled(self) -> int: ...
    async def wait_labelled(self, episode_ids: Sequence[str]) -> None: ...
    # world
    async def collect_episodes(self, count: int, labelled: bool,
                               revisit_ids: Sequence[str] = ()) -> Collected: ...
    # learning
    async def learn(self, spec: LearnSpec) -> LearnAnswer: ...
    async def recognize_open(self, samples: Sequence[FeatureSet],
                             model_id: str) -> OpenSetAnswer: ...
    async def propose_routine(self, current: Routine, executions: Sequence[Execution],
                              min_support: int) -> Proposal: ...
    # out
    def publish(self, record: Any) -> None: ...
    def log(self, level: str, text: str) -> None: ...
