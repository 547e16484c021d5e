"""Learning-enhanced thinking (ROS-free): select evidence for a learning need, learn, verify,
and improve the selection strategy Phi_t from the verification outcome.

A `LearningProblem` is one learning need with its world and memory behind it: it names the
evidence sources and the relations memory can search by that exist at run time, collects
evidence from a source (optionally widened to related history), and has learning and
verification judge what was made of it. Thinking never looks inside a source name: which source
helps which kind of need, and when widening the scope helps, is what `ThinkingMemory` learns.

Methods (the paper's experiment 4):
A selection is one retrieval: a source and a scope (direct, or widened to related history by
one relation); `budget` selections per problem. A widened scope for which memory finds no
related record collected nothing: it is not a selection (and costs nothing), the method
chooses again.

* ``no_improvement``: Phi_0 forever: every selection is a uniform draw of a source and a scope
  (it may draw the same useless one again); nothing is learned.
* ``memory_only``: the same uniform choices, but it recalls what it has already tried for the
  current problem (K_t) and does not draw it again; nothing is learned across problems.
* ``proposed``: satisficing Thompson sampling over the eligible sources per kind of need
  (`EvidencePolicy`); the scope is direct unless such an amount of direct evidence was seen to
  be too little for this kind of need (`ScopeKnowledge`); when verification finds a source's
  evidence inconclusive (too little of it), the same source is widened next, by a relation
  not yet tried with it, chosen by satisficing Thompson sampling per kind of need. All of it is
  updated from the verification outcomes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from tli_thinking.evidence_policy import ThinkingMemory

METHODS = ('no_improvement', 'memory_only', 'proposed')
DIRECT = ''   # the scope of direct evidence (no related history)


@dataclass(frozen=True)
class Retrieval:
    """Evidence collected from one source (and scope) for one problem."""

    source: str
    scope: str              # DIRECT or the relation memory searched by
    records: int            # records the evidence holds (observations, executions, ...)
    cost: float             # evidence batches it took
    payload: Any = None     # what learning gets
    related: int = 0        # of the records, how many the widened scope added


@dataclass(frozen=True)
class Outcome:
    """What learning and verification made of one retrieval."""

    verified: bool
    reason: str
    update: Any = None      # the verified update (for the problem to apply / remember)
    inconclusive: bool = False   # not verified for want of evidence (too few samples, members
                                 # or executions; a gain not yet significant): more may help


class LearningProblem(Protocol):
    context: str            # the kind of need (evidence_policy.context_key)

    def sources(self) -> Sequence[str]: ...
    def relations(self) -> Sequence[str]: ...
    def direct_records(self) -> int: ...
    def collect(self, source: str, scope: str = DIRECT) -> Retrieval: ...
    def learn_and_verify(self, evidence: Retrieval) -> Outcome: ...


@dataclass(frozen=True)
class Selection:
    """One evidence selection and its verification outcome (a row of the experiment's log)."""

    context: str
    source: str
    scope: str
    expansion: bool         # a widened retry of a failed direct selection
    records: int
    related: int            # records the widened scope added (0 for direct evidence)
    cost: float
    useful: bool            # learning from it led to a verified update
    widening_helped: bool   # widened, found related records, and led to a verified update
    repeated_error: bool    # not useful, and this (source, scope) had already failed for this
                            # kind of need before
    reason: str


@dataclass
class ProblemResult:
    context: str
    solved: bool
    selections: list[Selection] = field(default_factory=list)
    update: Any = None
    empty_recalls: int = 0      # widened scopes that found no related record (not selections)

    @property
    def cost(self) -> float:
        return float(sum(s.cost for s in self.selections))


@dataclass
class EvidenceThinking:
    """Runs learning problems with one method and keeps Phi_t (`memory`) across them."""

    method: str
    seed: int = 0
    budget: int = 3             # selections (retrievals) per problem
    memory: ThinkingMemory = field(default_factory=ThinkingMemory)
    failed_: dict[str, set[tuple[str, str]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f'unknown method {self.method!r}; known: {list(METHODS)}')
        if self.budget < 1:
            raise ValueError(f'budget must be >= 1, got {self.budget}')
        self._rng = np.random.default_rng([int(self.seed), 0xE4])

    @property
    def learns(self) -> bool:
        return self.method == 'proposed'

    def solve(self, problem: LearningProblem) -> ProblemResult:
        """PlanEvidence -> Collect -> Learn -> Verify, up to `budget` retrievals; then
        ImproveThinking (proposed only)."""
        context = problem.context
        sources = list(dict.fromkeys(problem.sources()))
        relations = list(dict.fromkeys(problem.relations()))
        if not sources:
            raise ValueError(f'problem {context!r} offers no evidence source')
        result = ProblemResult(context=context, solved=False)
        tried: set[tuple[str, str]] = set()
        widen: str | None = None     # a source whose evidence was too little
        useful: dict[str, bool] = {}
        if self.learns:
            self.memory.scope_knowledge.observe(context, problem.direct_records())
        attempts = 0   # retrievals including empty recalls, bounded
        while len(result.selections) < self.budget and attempts < self.budget * (
                2 + len(relations)):
            attempts += 1
            if widen is not None:
                pick = (widen, self._choose_relation(context, relations, widen, tried))
                widen = None
            else:
                pick = self._choose(context, sources, relations, tried, problem)
            if pick is None:
                break
            source, scope = pick
            tried.add(pick)
            outcome = self._try(problem, result, source, scope,
                                expansion=scope != DIRECT and (source, DIRECT) in tried)
            if outcome is None:   # nothing related: another relation for the same source
                if self.learns and any((source, r) not in tried for r in relations):
                    widen = source
                continue
            useful[source] = useful.get(source, False) or outcome.verified
            if outcome.verified:
                result.solved, result.update = True, outcome.update
                break
            if self.learns and outcome.inconclusive \
                    and any((source, r) not in tried for r in relations):
                widen = source   # too little evidence: widen the same source's scope
        if self.learns:
            last = result.selections[-1] if result.selections else None
            if last is not None and last.widening_helped and (last.source, DIRECT) in tried:
                # the same source failed on the direct evidence alone: it was too little
                self.memory.scope_knowledge.too_little_at(context, problem.direct_records())
            # one outcome per source and problem: a useful source is not blamed for a direct
            # attempt that needed the wider scope
            for source, verified in useful.items():
                self.memory.sources.update(context, source, verified)
        return result

    # --- the method's choices --------------------------------------------------------------

    def _choose(self, context: str, sources: list[str], relations: list[str],
                tried: set[tuple[str, str]], problem: LearningProblem) -> tuple[str, str] | None:
        scopes = [DIRECT, *relations]
        if self.method == 'no_improvement':
            return (sources[int(self._rng.integers(len(sources)))],
                    scopes[int(self._rng.integers(len(scopes)))])
        if self.method == 'memory_only':
            left = [(s, c) for s in sources for c in scopes if (s, c) not in tried]
            return left[int(self._rng.integers(len(left)))] if left else None
        done = {s for s, _ in tried}
        policy = self.memory.sources
        untried = [s for s in sources if s not in done]
        if not untried:
            return None
        left = [s for s in untried if policy.eligible(context, s)]
        if left:
            source = policy.choose(context, left, self._rng)
        else:   # every source is out of favour: the least bad one rather than nothing
            source = max(untried, key=lambda s: (policy.mean(context, s), s))
        scope = DIRECT
        if relations and self.memory.scope_knowledge.too_little(context,
                                                                problem.direct_records()):
            scope = self._choose_relation(context, relations, source, tried)
        return source, scope

    def _choose_relation(self, context: str, relations: list[str], source: str,
                         tried: set[tuple[str, str]]) -> str:
        left = [r for r in relations if (source, r) not in tried] or relations
        if self.learns:
            return self.memory.scopes.choose(context, left, self._rng)
        return left[int(self._rng.integers(len(left)))]

    # --- one retrieval -----------------------------------------------------------------------

    def _try(self, problem: LearningProblem, result: ProblemResult, source: str, scope: str,
             expansion: bool) -> Outcome | None:
        """Collect, learn, verify; None when a widened scope found no related record (memory
        answered, nothing was collected: not a selection, it costs nothing)."""
        context = problem.context
        evidence = problem.collect(source, scope)
        if scope != DIRECT and evidence.related == 0:
            result.empty_recalls += 1
            if self.learns:   # that relation finds nothing for this kind of need
                self.memory.scopes.update(context, scope, False)
            return None
        outcome = problem.learn_and_verify(evidence)
        failed = self.failed_.setdefault(context, set())
        result.selections.append(Selection(
            context=context, source=source, scope=scope, expansion=expansion,
            records=int(evidence.records), related=int(evidence.related),
            cost=float(evidence.cost), useful=bool(outcome.verified),
            widening_helped=scope != DIRECT and outcome.verified,
            repeated_error=not outcome.verified and (source, scope) in failed,
            reason=outcome.reason))
        if not outcome.verified:
            failed.add((source, scope))
        if not self.learns:
            return outcome
        if scope == DIRECT:
            if outcome.verified:
                self.memory.scope_knowledge.enough(context, problem.direct_records())
        elif outcome.verified or self.memory.sources.outcomes(context, source)[0] > 0:
            # a widened failure of a source that has helped this kind of need is the
            # relation's; with an unproven source it may be the source's: no verdict then
            self.memory.scopes.update(context, scope, outcome.verified)
        return outcome
