"""The thinking loop's vocabulary (no ROS): what the loop and its branches talk about.

The phases of the loop, the outcomes of a cycle, the situation s_t, the plan P_t, the evidence
E_t, the candidate L_t, what memory holds before collecting (a retrieval), the records the
loop publishes, and `Branch`: what each learning object (inputs, outputs and model, action
routines) does in the steps of Algorithm 1. The loop (`tli_thinking.loop`) and the branches
(`tli_thinking.inputs`, `.outputs`, `.actions`) import it; it imports neither.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, Protocol

from tli_thinking.port import (CandidateRecord, DIRECT, EvidenceRecord, PlanRecord, Request,
                               Verdict)
from tli_thinking.reasoning import Need
from tli_thinking.evidence_selection import Problem



class Phase(IntEnum):
    """Where the loop is (ThinkingState.PHASE_*): the steps of Algorithm 1 as the state shows
    them; PLAN_EVIDENCE covers PlanEvidence, LEARN ConstructData and Learn, UPDATE the three
    updates."""

    IDLE = 0
    EVALUATE = 1
    IDENTIFY_NEED = 2
    PLAN_EVIDENCE = 3
    COLLECT = 4
    LEARN = 5
    VERIFY = 6
    UPDATE = 7


IDLE, EVALUATE, IDENTIFY_NEED, PLAN_EVIDENCE, COLLECT, LEARN, VERIFY, UPDATE = tuple(Phase)

COMPONENT_NAMES = {1: 'inputs', 2: 'outputs', 3: 'model', 4: 'actions'}

# Cycle outcomes
SUFFICIENT = 'sufficient'       # no need: O_t serves the situation
ACCEPTED = 'accepted'           # a verified update changed O_t: evaluate again
REJECTED = 'rejected'           # the selection's candidate was rejected (problem still open)
COLLECTED = 'collected'         # evidence was collected for a need without candidates
OPEN = 'open'                   # a need remains, nothing more to do for it now
PENDING = 'pending'             # a candidate awaits more verification runs
ADAPTED = 'adapted'             # O_t changed without verification (the random baselines)

STRATEGIES = ('proposed', 'no_improvement', 'memory_only', 'fixed', 'random')
ROUTINE_STRATEGIES = STRATEGIES + ('rl',)


class CycleError(RuntimeError):
    """A step of the loop could not be carried out (a service failed, bad objects)."""


@dataclass
class Situation:
    """s_t: what a goal concerns. Observations by id (None: the most recent ones), or a task."""

    episode_ids: list[str] | None = None
    goal: str = ''                      # actions: the task's goal key
    routine: Any = None                 # actions: the routine that served the task

    def add(self, ids: Sequence[str]) -> None:
        """Episodes the goal's plans collected join an explicit situation."""
        if self.episode_ids is not None:
            held = set(self.episode_ids)
            self.episode_ids.extend(i for i in dict.fromkeys(ids) if i not in held)


@dataclass
class Retrieval:
    """What memory holds for a (source, scope) before anything is collected (PlanEvidence)."""

    records: int                        # records the evidence will hold (0: nothing)
    related: tuple[str, ...] = ()       # ids the widened scope adds
    payload: Any = None                 # branch-specific
    candidates: tuple[str, ...] = ()    # candidate inputs the evidence bears (inputs)


@dataclass
class Plan:
    """P_t inside the core (published as a PlanRecord)."""

    plan_id: str
    problem: Problem | None
    need: Need
    source: str = ''
    scope: str = DIRECT
    selection: str = ''
    retrieval: Retrieval | None = None
    requests: tuple[Request, ...] = ()
    candidate_features: tuple[str, ...] = ()
    candidate_scores: tuple[float, ...] = ()
    collect_only: bool = False          # a need without candidates (no evidence yet)

    def record(self, strategy: str, target: int, protocol: Any) -> PlanRecord:
        return PlanRecord(plan_id=self.plan_id,
                          problem_id=self.problem.problem_id if self.problem else '',
                          strategy=strategy, need=self.need, target=target,
                          evidence_source=self.source, scope=self.scope,
                          selection=self.selection,
                          candidate_features=self.candidate_features,
                          candidate_scores=self.candidate_scores, requests=self.requests,
                          protocol=protocol)


@dataclass
class Evidence:
    """E_t inside the core: what was collected, per purpose."""

    evidence_ids: list[str] = field(default_factory=list)
    records: int = 0
    related: tuple[str, ...] = ()
    payload: Any = None                 # branch-specific


@dataclass
class Candidate:
    """L_t: a candidate update (None payload: learning made nothing of the evidence)."""

    candidate_id: str
    payload: Any = None
    reason: str = ''
    inconclusive: bool = False   # nothing made for want of evidence (more may help)


@dataclass
class TaskOutcome:
    """What thinking made of a device task: whether O_t changed, and the goal's problem."""

    adapted: bool
    problem_id: str = ''
    problem_open: bool = False


@dataclass
class Look:
    """A candidate Verify rejected before it went on to another with more evidence (outputs:
    one group after another), with the evidence its verdict rests on."""

    candidate_id: str
    verdict: Verdict
    evidence_ids: tuple[str, ...]


@dataclass
class Verification:
    """What a branch's Verify found: the verdict on the candidate it ends with, and the
    candidates it rejected on the way (the loop puts those on record first)."""

    verdict: Verdict
    earlier: list[Look] = field(default_factory=list)


class Branch(Protocol):
    """What differs between the learning objects; see the module docstring.

    A branch reads the core (O_t, the configuration, the port) and returns what it found; it
    changes O_t only through `ThinkingCore.replace_objects`, in UpdateObject and in the
    baselines' unverified expansion. The loop alone counts updates, records verdicts, opens,
    closes and concludes problems."""

    component: str
    target: int
    waits: bool     # an unresolved problem waits for more direct evidence (else it closes)
    pends: bool     # Verify runs over later tasks: its candidate stays pending meanwhile

    async def evaluate(self, situation: Situation) -> Any: ...
    def identify_need(self, evaluation: Any) -> Need | None: ...
    def direct_records(self, evaluation: Any) -> int: ...
    def sources(self, need: Need, evaluation: Any) -> list[str]: ...
    async def screen(self, need: Need, evaluation: Any,
                     sources: Sequence[str]) -> dict[str, float]: ...
    async def retrieve(self, need: Need, evaluation: Any, source: str,
                       scope: str) -> Retrieval: ...
    def requests(self, plan: Plan, evaluation: Any) -> tuple[Request, ...]: ...
    async def collect(self, plan: Plan, evaluation: Any) -> Evidence: ...
    async def construct_data(self, plan: Plan, evidence: Evidence,
                             evaluation: Any) -> Any: ...
    async def learn(self, plan: Plan, material: Any) -> Candidate: ...
    async def verify(self, plan: Plan, candidate: Candidate,
                     material: Any) -> Verification: ...
    async def update_object(self, plan: Plan, candidate: Candidate, material: Any,
                            verdict: Verdict) -> None: ...
    def rejected(self, plan: Plan, candidate: Candidate, material: Any,
                 verdict: Verdict) -> None: ...
    def closed(self, problem: Problem) -> None: ...
    def plan_unverified(self, plan: Plan, evaluation: Any) -> None: ...
    async def expand_unverified(self, plan: Plan, evaluation: Any) -> int: ...


class Spending(Protocol):
    """The core's side of an evidence batch: it publishes the record and counts its cost."""

    def spend(self, record: EvidenceRecord) -> None: ...


def candidate_record(plan: Plan, candidate: Candidate, operation: int,
                     **content: Any) -> CandidateRecord:
    return CandidateRecord(candidate_id=candidate.candidate_id, plan_id=plan.plan_id,
                           operation=operation, **content)


def evidence_record(core: Spending, plan: Plan, kind: str, source: str, purpose: int,
                    ids: Sequence[str], cost: float, records: int = 0,
                    related: Sequence[str] = (), revisit_of: Sequence[str] = ()
                    ) -> EvidenceRecord:
    """One evidence batch of a plan, published and its cost accounted for by the core."""
    record = EvidenceRecord(evidence_id=f'{plan.plan_id}-{kind}', plan_id=plan.plan_id,
                            source=source, purpose=purpose, episode_ids=tuple(ids),
                            cost=float(cost), evidence_source=plan.source, scope=plan.scope,
                            records=int(records), related_ids=tuple(related),
                            revisit_of=tuple(revisit_of))
    core.spend(record)
    return record
