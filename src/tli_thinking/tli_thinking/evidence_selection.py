"""How thinking selects evidence for a learning problem, and how it learns to select (no ROS).

A *problem* is one instance of a learning need (a context: the need's component and kind, e.g.
``inputs/insufficient_accuracy``) from IdentifyNeed until an update is verified or its budget
of evidence selections is spent. A *selection* is one evidence source with a scope: direct
evidence, or the source widened to related history in memory by one relation. Which source
helps which kind of need, and when widening helps, is learned from the verification outcomes
(Phi_t, `evidence_preferences.ThinkingMemory`); nothing here knows what a source name means.

The strategies of the paper's experiment 4, chosen once per node:

* `ProposedSelection` (proposed): what verification taught first (satisficing Thompson sampling
  over the eligible sources of the context, `EvidencePolicy`); where it has not learned enough
  yet, the evidence at hand (a branch's screening of the sources it can judge cheaply, e.g. the
  mutual information of a candidate feature with the labels), then Thompson sampling. The scope
  is direct unless such an amount of direct evidence was seen to be too little for this kind of
  need (`ScopeKnowledge`), or widened evidence of this source has led to verified updates of
  this kind more often than its direct evidence (the scope policy, whose arms are the relations
  and staying direct: per kind of need and source, the kind's outcomes as the prior); evidence
  found inconclusive (too little of it) is widened next by a relation not yet tried with that
  source. Everything is updated from the outcomes; a source whose every selection in a problem
  fell short of evidence counts as half a failure of it.
* `UniformSelection` (no improvement): every selection a uniform draw of source and scope;
  nothing is learned, so it may draw the same useless one again.
* `MemoryOnlySelection` (memory only): it retrieves history but does not learn from outcomes:
  it never draws again what it tried in the current problem, and prefers the sources K_t's
  records of past problems of the same kind used (a draw weighted by 1 + past uses).

A widened scope (or a history source) for which memory finds no record collected nothing: it is
not a selection and costs nothing; the strategy chooses again.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from tli_thinking.evidence_preferences import source_scope_context, ThinkingMemory
from tli_thinking.port import DIRECT, PastPlan

DIRECT_ARM = 'direct'   # the scope policy's arm for staying with the direct evidence
SHORT_SHARE = 0.5       # a source's failure in a problem where it only fell short of evidence


@dataclass
class Choice:
    """One selection's record within its problem."""

    source: str
    scope: str
    records: int = 0            # records the evidence held
    related: int = 0            # of them, added by the widened scope
    useful: bool = False        # learning from it led to a verified update
    inconclusive: bool = False  # rejected for want of evidence
    reason: str = ''
    plan_id: str = ''


@dataclass
class Problem:
    """One instance of a learning need and the selections made for it."""

    problem_id: str
    context: str
    direct_records: int
    budget: int
    relations: tuple[str, ...] = ()     # the relations memory can widen by
    choices: list[Choice] = field(default_factory=list)
    tried: dict[tuple[str, str], int] = field(default_factory=dict)   # -> direct records then
    empty_at: dict[tuple[str, str], int] = field(default_factory=dict)   # recalls that found
                                                                         # nothing (-> records)
    widen: str | None = None    # a source whose evidence was too little: widen it next
    solved: bool = False
    closed: bool = False

    @property
    def spent(self) -> bool:
        return len(self.choices) >= self.budget

    def untried(self, source: str, scope: str = DIRECT) -> bool:
        """Not tried yet, or tried on less direct evidence than there is now."""
        at = self.tried.get((source, scope))
        return at is None or self.direct_records > at

    def empty(self, source: str, scope: str = DIRECT) -> bool:
        """Memory found nothing for it, on the direct evidence there is now."""
        at = self.empty_at.get((source, scope))
        return at is not None and at >= self.direct_records

    def source_untried(self, source: str) -> bool:
        """Neither tried nor found empty with any scope (on the direct evidence there is)."""
        return not self.empty(source) and all(
            self.untried(source, s) for s in (DIRECT, *self.relations))

    def relations_left(self, source: str) -> list[str]:
        return [r for r in self.relations
                if self.untried(source, r) and not self.empty(source, r)]

    def grow(self, direct_records: int) -> None:
        """More direct evidence arrived (e.g. another execution): earlier tries may be redone."""
        self.direct_records = max(self.direct_records, int(direct_records))


class SelectionStrategy:
    """Base: the interface the loop uses."""

    name = 'selection'
    learns = False

    def __init__(self, memory: ThinkingMemory, seed: int) -> None:
        self.memory = memory
        self.rng = np.random.default_rng([int(seed), 0xE4])

    def choose(self, problem: Problem, sources: Sequence[str], screening: Mapping[str, float],
               past: Sequence[PastPlan]) -> tuple[str, str, str] | None:
        """(source, scope, how it was chosen), or None when nothing is left to select."""
        raise NotImplementedError

    def opened(self, problem: Problem) -> None:
        """A new problem of a context starts."""

    def selected(self, problem: Problem, choice: Choice) -> None:
        """A selection's verification outcome is known."""

    def found_nothing(self, problem: Problem, source: str, scope: str) -> None:
        """A recall found nothing for (source, scope): not a selection."""

    def closed(self, problem: Problem) -> None:
        """The problem is solved or its budget is spent: ImproveThinking."""


class UniformSelection(SelectionStrategy):
    """No improvement: Phi_0 forever (uniform source and scope; may repeat)."""

    name = 'no_improvement'

    def choose(self, problem, sources, screening, past):
        scopes = [DIRECT, *problem.relations]
        left = [(s, c) for s in sources for c in scopes if not problem.empty(s, c)]
        if not left:
            return None
        source, scope = left[int(self.rng.integers(len(left)))]
        return source, scope, 'uniform draw (no improvement)'


class MemoryOnlySelection(SelectionStrategy):
    """Memory only: retrieves what past problems of the kind used; learns nothing from
    outcomes; never repeats a (source, scope) within a problem."""

    name = 'memory_only'

    def choose(self, problem, sources, screening, past):
        scopes = [DIRECT, *problem.relations]
        left = [(s, c) for s in sources for c in scopes
                if problem.untried(s, c) and not problem.empty(s, c)]
        if not left:
            return None
        uses: dict[tuple[str, str], int] = {}
        for plan in past:
            if plan.context == problem.context and plan.problem_id != problem.problem_id:
                key = (plan.source, plan.scope)
                uses[key] = uses.get(key, 0) + 1
        weights = np.array([1.0 + uses.get(k, 0) for k in left])
        pick = left[int(self.rng.choice(len(left), p=weights / weights.sum()))]
        used = uses.get(pick, 0)
        return pick[0], pick[1], (f'recalled: used {used} time(s) by past problems of this kind'
                                  if used else 'recalled: not used before (draw)')


class ProposedSelection(SelectionStrategy):
    """Learning-enhanced thinking: Phi_t chooses and is updated from every verification."""

    name = 'proposed'
    learns = True

    min_scope_outcomes = 3   # outcomes a scope needs on record before it is compared

    def __init__(self, memory: ThinkingMemory, seed: int, min_screen: float = 0.2,
                 screening: bool = True) -> None:
        super().__init__(memory, seed)
        self.min_screen = float(min_screen)
        self.use_screening = bool(screening)
        # per problem: source -> did any of its selections lead to a verified update
        self._useful: dict[str, dict[str, bool]] = {}

    def opened(self, problem: Problem) -> None:
        self.memory.scope_knowledge.observe(problem.context, problem.direct_records)
        self._useful[problem.problem_id] = {}

    def choose(self, problem, sources, screening, past):
        if problem.widen is not None:
            source, problem.widen = problem.widen, None
            scope = self._relation(problem, source)
            if scope is not None:
                return source, scope, f'{source} was too little: widened by {scope}'
        context = problem.context
        policy = self.memory.sources
        untried = [s for s in sources if problem.source_untried(s)]
        if not untried:
            return None
        eligible = [s for s in untried if policy.eligible(context, s)]
        reason = ''
        if not eligible:   # every source is out of favour: the least bad one rather than none
            source = max(untried, key=lambda s: (policy.mean(context, s), s))
            reason = f'every source set aside; least bad {source}'
        else:
            learned = [s for s in eligible if sum(policy.outcomes(context, s)) > 0
                       and policy.mean(context, s) >= policy.aspiration]
            screened = {s: screening[s] for s in eligible
                        if self.use_screening and screening.get(s, 0.0) >= self.min_screen}
            if learned:
                source = policy.choose(context, eligible, self.rng)
                reason = f'Phi_t: {source} mean {policy.mean(context, source):.2f}'
            elif screened:
                top = max(screened.values())
                best = sorted(s for s, v in screened.items() if v >= top - 1e-12)
                source = policy.choose(context, best, self.rng)
                reason = f'screening: {source} {screened[source]:.2f}'
            else:
                source = policy.choose(context, eligible, self.rng)
                reason = f'Thompson draw: {source}'
        scope = DIRECT
        if problem.relations:
            if self.memory.scope_knowledge.too_little(context, problem.direct_records):
                why = f'; {problem.direct_records} direct records look too little'
            else:
                why = self._wider_pays(problem, source)
            widened = self._relation(problem, source) if why else None
            if widened is not None:
                scope = widened
                reason += why
        if not problem.untried(source, scope):
            return None
        return source, scope, reason

    def scope_mean(self, context: str, source: str, arm: str) -> float:
        """How often `arm` (a relation or staying direct) led to verified updates with this
        source for this kind of need: the source's own outcomes, with the kind's posterior mean
        as the prior (`prior_strength` pseudo-outcomes), so that a source without a history of
        its own follows its kind."""
        scopes = self.memory.scopes
        s, f = self.memory.source_scopes.outcomes(source_scope_context(context, source), arm)
        k = scopes.prior_strength
        return (k * scopes.mean(context, arm) + s) / (k + s + f)

    def _wider_pays(self, problem: Problem, source: str) -> str:
        """Why to widen at once although the amount of direct evidence looks enough: for this
        kind of need, some relation left for the source has led to verified updates with it more
        often than its direct evidence has (`scope_mean`; each scope with `min_scope_outcomes`
        of the kind on record); '' otherwise."""
        scopes, context = self.memory.scopes, problem.context
        if sum(scopes.outcomes(context, DIRECT_ARM)) < self.min_scope_outcomes:
            return ''
        known = [r for r in problem.relations_left(source)
                 if sum(scopes.outcomes(context, r)) >= self.min_scope_outcomes]
        if not known:
            return ''
        means = {r: self.scope_mean(context, source, r) for r in known}
        best = max(known, key=lambda r: (means[r], r))
        direct = self.scope_mean(context, source, DIRECT_ARM)
        if means[best] <= direct:
            return ''
        return (f'; widened scopes verified more often here ({source} by {best} '
                f'{means[best]:.2f} vs direct {direct:.2f})')

    def _scope_outcome(self, context: str, source: str, arm: str, useful: bool) -> None:
        self.memory.scopes.update(context, arm, useful)
        self.memory.source_scopes.update(source_scope_context(context, source), arm, useful)

    def _relation(self, problem: Problem, source: str) -> str | None:
        left = problem.relations_left(source)
        if not left:
            return None
        return self.memory.scopes.choose(problem.context, left, self.rng)

    def found_nothing(self, problem: Problem, source: str, scope: str) -> None:
        if scope != DIRECT:   # that relation finds nothing for this kind of need
            self._scope_outcome(problem.context, source, scope, False)
            if problem.relations_left(source):
                problem.widen = source

    def selected(self, problem: Problem, choice: Choice) -> None:
        context = problem.context
        useful = self._useful.setdefault(problem.problem_id, {})
        useful[choice.source] = useful.get(choice.source, False) or choice.useful
        proven = self.memory.sources.outcomes(context, choice.source)[0] > 0
        if choice.scope == DIRECT and choice.useful:
            self.memory.scope_knowledge.enough(context, problem.direct_records)
        if choice.useful or proven:
            # a failure of a source that has helped this kind of need is the scope's; with an
            # unproven source it may be the source's: no verdict on the scope then
            self._scope_outcome(context, choice.source, choice.scope or DIRECT_ARM,
                                choice.useful)
        if not choice.useful and choice.inconclusive and problem.relations_left(choice.source):
            problem.widen = choice.source     # too little evidence: widen the same source

    def closed(self, problem: Problem) -> None:
        context = problem.context
        last = problem.choices[-1] if problem.choices else None
        if (last is not None and last.useful and last.scope != DIRECT
                and (last.source, DIRECT) in problem.tried):
            # the same source failed on the direct evidence alone: it was too little
            self.memory.scope_knowledge.too_little_at(context, problem.direct_records)
        # one outcome per source and problem: a useful source is not blamed for a direct
        # attempt that needed the wider scope; one that only fell short of evidence (every
        # selection of it inconclusive) is blamed half: the evidence, not the source, may
        # have been what was missing
        for source, useful in self._useful.pop(problem.problem_id, {}).items():
            short = not useful and all(c.inconclusive for c in problem.choices
                                       if c.source == source)
            self.memory.sources.update(context, source, useful,
                                       share=SHORT_SHARE if short else 1.0)


SELECTIONS = {'proposed': ProposedSelection, 'no_improvement': UniformSelection,
              'memory_only': MemoryOnlySelection}


def make_selection(name: str, memory: ThinkingMemory, seed: int, screening: bool = True,
                   min_screen: float = 0.2) -> SelectionStrategy:
    if name not in SELECTIONS:
        raise ValueError(f'unknown evidence selection {name!r}; known: {list(SELECTIONS)}')
    if name == 'proposed':
        return ProposedSelection(memory, seed, min_screen=min_screen, screening=screening)
    return SELECTIONS[name](memory, seed)
