"""Phi_t for evidence selection: which evidence source helps which kind of learning need.

A contextual bandit with a discrete context. The context is the kind of learning need (the
component of O_t and the need's machine-readable kind, e.g. ``inputs/insufficient_accuracy``);
the arms are the evidence sources that exist at run time (opaque names: the features perception
offers, the recall kinds memory answers, generated controls); the reward of a selection is the
verification outcome of what learning made of that evidence (1: a verified update, 0: not).

Why Thompson sampling on Beta-Bernoulli posteriors, per context and source:
- the reward is binary and comes late (after verification), one per selection, with no
  feature vector worth a parametric model: a tabular posterior per (context, source) is exact;
- Thompson sampling explores in proportion to the remaining doubt and stops exploring a source
  once it has failed a few times, with logarithmic regret (Agrawal and Goyal, 2012) and no
  exploration rate to tune; a UCB rule would need a confidence schedule, epsilon-greedy keeps
  wasting a fixed share of selections on sources known to be useless (repeated errors);
- with many sources and few useful ones, plain Thompson sampling keeps exploring untried
  sources long after a useful one is known; the robot needs a useful source, not provably the
  best, so the policy satisfices (`rank`): once a source's posterior mean reaches
  `aspiration` it is exploited, and sampling resumes when no source satisfies any more;
- a flat prior over-explores untried sources too, and ranks a source that failed once above
  an untried one: every source's prior is the context's pooled usefulness (empirical Bayes:
  what a source of this context has been worth so far, with ``prior_strength``
  pseudo-selections; Beta(1, 1) while the context has no history);
- a source that failed twice and more often than it helped is not drawn again until the
  context's experience has grown `regrowth` (4) times since its last failure (`eligible`):
  rejected sources are kept for later evidence, as rejected candidates are, and repeated
  errors grow only logarithmically;
- the whole state is counts, so it persists as a small JSON file and could be rebuilt from
  the verification records in K_t. ``discount`` < 1 forgets old outcomes geometrically, for a
  world whose useful sources change.

The same class learns the scope-expansion policy (context: the need kind; arms: the relations
memory can search by), and `ScopeKnowledge` learns which amounts of direct evidence (relative
to what a kind of need usually has) were enough and which were too little, so that thinking can
tell when a plan's direct evidence is too little and widen the scope at once instead of after a
failed verification.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
import json
import math
import os
import pathlib
from typing import Any

import numpy as np

FORMAT = 'tli-evidence-policy/1'


def source_scope_context(context: str, source: str) -> str:
    """The scope policy's context for one evidence source within a kind of need."""
    if not context or not source:
        raise ValueError(f'a source scope context needs a context and a source, got {context!r}, '
                         f'{source!r}')
    return f'{context}@{source}'


def context_key(component: str, kind: str) -> str:
    """The bandit context of a learning need: its O_t component and its kind."""
    if not component or not kind:
        raise ValueError(f'a need context needs a component and a kind, got {component!r}, '
                         f'{kind!r}')
    return f'{component}/{kind}'


@dataclass
class EvidencePolicy:
    """Beta-Bernoulli Thompson sampling per (context, arm), with an empirical-Bayes prior."""

    prior_strength: float = 2.0     # pseudo-selections behind an untried arm's pooled prior
    discount: float = 1.0           # 1: stationary; < 1: older outcomes weigh less
    regrowth: float = 4.0           # a failure-dominated arm is eligible again once the
                                    # context's outcomes have grown this many times
    aspiration: float = 0.4         # satisficing: an arm whose posterior mean reaches this is
                                    # good enough, and the best such arm is exploited
    second_chance: int = 2          # failures before an arm can become ineligible
    counts_: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    failed_at_: dict[str, dict[str, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (self.prior_strength > 0 and math.isfinite(self.prior_strength)):
            raise ValueError(f'prior_strength must be > 0, got {self.prior_strength}')
        if not 0 < self.discount <= 1:
            raise ValueError(f'discount must be in (0, 1], got {self.discount}')
        if not self.regrowth >= 1:
            raise ValueError(f'regrowth must be >= 1, got {self.regrowth}')
        if not 0 < self.aspiration <= 1:
            raise ValueError(f'aspiration must be in (0, 1], got {self.aspiration}')

    # --- learning ------------------------------------------------------------------------------

    def update(self, context: str, arm: str, useful: bool, share: float = 1.0) -> None:
        """One verification outcome of evidence from `arm` for a need of `context`; share < 1
        for an outcome that says less (e.g. a failure for want of evidence)."""
        if not context or not arm:
            raise ValueError('update needs a context and an arm')
        if not (0 < share <= 1 and math.isfinite(share)):
            raise ValueError(f'share must be in (0, 1], got {share}')
        arms = self.counts_.setdefault(context, {})
        if self.discount < 1:
            for c in arms.values():
                c[0] *= self.discount
                c[1] *= self.discount
        c = arms.setdefault(arm, [0.0, 0.0])
        c[0 if useful else 1] += float(share)
        if not useful:
            self.failed_at_.setdefault(context, {})[arm] = self.total(context)

    # --- beliefs -------------------------------------------------------------------------------

    def prior(self, context: str) -> tuple[float, float]:
        """Beta prior of an arm without outcomes in this context (pooled usefulness)."""
        arms = self.counts_.get(context, {})
        s = sum(c[0] for c in arms.values())
        n = s + sum(c[1] for c in arms.values())
        if n <= 0:
            return 1.0, 1.0
        rate = (s + 1.0) / (n + 2.0)
        return self.prior_strength * rate, self.prior_strength * (1.0 - rate)

    def posterior(self, context: str, arm: str) -> tuple[float, float]:
        a0, b0 = self.prior(context)
        s, f = self.counts_.get(context, {}).get(arm, (0.0, 0.0))
        return a0 + s, b0 + f

    def mean(self, context: str, arm: str) -> float:
        a, b = self.posterior(context, arm)
        return a / (a + b)

    def outcomes(self, context: str, arm: str) -> tuple[float, float]:
        """(useful, not useful) selections on record (discounted)."""
        s, f = self.counts_.get(context, {}).get(arm, (0.0, 0.0))
        return float(s), float(f)

    def failed_before(self, context: str, arm: str) -> bool:
        return self.outcomes(context, arm)[1] > 0

    def total(self, context: str) -> float:
        """Outcomes on record for a context (the evidence its beliefs rest on)."""
        return float(sum(s + f for s, f in self.counts_.get(context, {}).values()))

    def eligible(self, context: str, arm: str) -> bool:
        """False for an arm that failed `second_chance` times and more often than it helped
        (one failure may be bad luck: too little evidence in that problem), until the context's
        outcomes have grown `regrowth` times since its last failure: a rejected source is kept
        and tried again on more evidence, not every time (the repeated errors grow with the
        logarithm of the experience instead of linearly)."""
        s, f = self.outcomes(context, arm)
        if f <= s or f < self.second_chance:
            return True
        return self.total(context) >= self.regrowth * self.failed_at_.get(context, {}).get(arm, 0)

    # --- acting --------------------------------------------------------------------------------

    def rank(self, context: str, arms: Sequence[str], rng: np.random.Generator,
             costs: Mapping[str, float] | None = None) -> list[str]:
        """Arms in the order to try them: one Thompson draw each (divided by the arm's cost);
        once some arm with outcomes is good enough (posterior mean >= aspiration), by posterior
        mean instead (satisficing Thompson sampling, Russo and Van Roy 2022: with many arms and
        few useful ones, stop paying for the search once a satisfying arm is known; it falls
        back to sampling as soon as that arm's mean drops below the aspiration)."""
        arms = _unique(arms)
        if not arms:
            return []
        satisfied = any(sum(self.outcomes(context, a)) > 0
                        and self.mean(context, a) >= self.aspiration for a in arms)
        draws = []
        for arm in sorted(arms):
            a, b = self.posterior(context, arm)
            draw = float(rng.beta(a, b))
            value = a / (a + b) + 1e-9 * draw if satisfied else draw
            cost = 1.0 if costs is None else float(costs.get(arm, 1.0))
            if not (cost > 0 and math.isfinite(cost)):
                raise ValueError(f'cost of {arm!r} must be > 0, got {cost}')
            draws.append((-value / cost, arm))
        draws.sort()
        return [arm for _, arm in draws]

    def choose(self, context: str, arms: Sequence[str], rng: np.random.Generator,
               costs: Mapping[str, float] | None = None) -> str:
        ranked = self.rank(context, arms, rng, costs)
        if not ranked:
            raise ValueError(f'no arm to choose from for {context!r}')
        return ranked[0]

    def preferences(self) -> dict[str, float]:
        """Posterior mean of every (context, arm) with outcomes, keyed 'context:arm'."""
        return {f'{c}:{a}': self.mean(c, a)
                for c in sorted(self.counts_) for a in sorted(self.counts_[c])}

    # --- persistence ---------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        return {'prior_strength': self.prior_strength, 'discount': self.discount,
                'regrowth': self.regrowth, 'aspiration': self.aspiration,
                'second_chance': self.second_chance,
                'counts': {c: {a: list(v) for a, v in arms.items()}
                           for c, arms in self.counts_.items()},
                'failed_at': {c: dict(arms) for c, arms in self.failed_at_.items()}}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EvidencePolicy:
        data = _mapping(data, 'policy')
        policy = cls(prior_strength=float(data.get('prior_strength', 2.0)),
                     discount=float(data.get('discount', 1.0)),
                     regrowth=float(data.get('regrowth', 4.0)),
                     aspiration=float(data.get('aspiration', 0.4)),
                     second_chance=int(data.get('second_chance', 2)))
        for c, arms in dict(data.get('failed_at', {})).items():
            policy.failed_at_[str(c)] = {str(a): float(v) for a, v in dict(arms).items()}
        for c, arms in dict(data.get('counts', {})).items():
            for a, v in dict(arms).items():
                s, f = (float(x) for x in v)
                if not (s >= 0 and f >= 0 and math.isfinite(s + f)):
                    raise ValueError(f'bad counts for {c}:{a}: {v}')
                policy.counts_.setdefault(str(c), {})[str(a)] = [s, f]
        return policy


@dataclass
class ScopeKnowledge:
    """When is direct evidence too little? Learned from outcomes, shared across need kinds.

    The amount of direct evidence (records) of a problem is judged relative to what problems of
    its kind usually have (the median amount seen, `observe`): every direct selection that led
    to a verified update says its relative amount was enough; every problem where a source
    failed on the direct evidence and then succeeded once widened to related history says it
    was too little. A new relative amount is judged by its nearest recorded ones (log scale):
    too little when at least half of them were. Once a kind of need has outcomes of both sorts
    of its own, its own are the ones asked (kinds differ in how much less is too little: a
    short routine history is half the usual, a short category pool two thirds of it); until
    then the outcomes pooled over every kind, so that what one kind taught carries over to
    another. The last `keep` outcomes are kept (pooled, and per kind).
    """

    keep: int = 100
    sizes_: dict[str, list[int]] = field(default_factory=dict)
    outcomes_: list[tuple[float, bool]] = field(default_factory=list)
    by_context_: dict[str, list[tuple[float, bool]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.keep < 1:
            raise ValueError(f'keep must be >= 1, got {self.keep}')

    def observe(self, context: str, direct_records: int) -> None:
        """A problem of this kind came with this much direct evidence."""
        sizes = self.sizes_.setdefault(context, [])
        sizes.append(_count(direct_records))
        del sizes[:-self.keep]

    def relative(self, context: str, direct_records: int) -> float:
        sizes = self.sizes_.get(context)
        typical = float(np.median(sizes)) if sizes else 0.0
        if typical <= 0:
            return 1.0
        return _count(direct_records) / typical

    def enough(self, context: str, direct_records: int) -> None:
        self._add(self.relative(context, direct_records), False, context)

    def too_little_at(self, context: str, direct_records: int) -> None:
        self._add(self.relative(context, direct_records), True, context)

    def _add(self, ratio: float, too_little: bool, context: str = '') -> None:
        if not (ratio >= 0 and math.isfinite(ratio)):
            raise ValueError(f'relative amount must be finite and >= 0, got {ratio}')
        self.outcomes_.append((float(ratio), bool(too_little)))
        del self.outcomes_[:-self.keep]
        if context:
            own = self.by_context_.setdefault(context, [])
            own.append((float(ratio), bool(too_little)))
            del own[:-self.keep]

    def too_little(self, context: str, direct_records: int) -> bool:
        own = self.by_context_.get(context, [])
        outcomes = own if len({t for _, t in own}) == 2 else self.outcomes_
        if not any(t for _, t in outcomes):
            return False
        x = math.log(self.relative(context, direct_records) + 1e-3)
        gaps = [abs(math.log(r + 1e-3) - x) for r, _ in outcomes]
        nearest = min(gaps)
        votes = [t for (_, t), g in zip(outcomes, gaps) if g <= nearest + 1e-9]
        return 2 * sum(votes) >= len(votes)

    def to_dict(self) -> dict[str, Any]:
        return {'keep': self.keep, 'sizes': {c: list(v) for c, v in self.sizes_.items()},
                'outcomes': [list(o) for o in self.outcomes_],
                'by_context': {c: [list(o) for o in v] for c, v in self.by_context_.items()}}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ScopeKnowledge:
        data = _mapping(data, 'scope knowledge')
        knowledge = cls(keep=int(data.get('keep', 100)))
        for c, sizes in _mapping(data.get('sizes', {}), 'scope sizes').items():
            for n in sizes:
                knowledge.observe(str(c), int(n))
        for ratio, too_little in data.get('outcomes', []):
            knowledge._add(float(ratio), bool(too_little))
        for c, outcomes in _mapping(data.get('by_context', {}), 'scope outcomes').items():
            for ratio, too_little in outcomes:
                if not (float(ratio) >= 0 and math.isfinite(float(ratio))):
                    raise ValueError(f'relative amount must be finite and >= 0, got {ratio}')
                own = knowledge.by_context_.setdefault(str(c), [])
                own.append((float(ratio), bool(too_little)))
                del own[:-knowledge.keep]
        return knowledge


def _count(n: int) -> int:
    if int(n) < 0:
        raise ValueError(f'direct_records must be >= 0, got {n}')
    return int(n)


@dataclass
class ThinkingMemory:
    """Everything of Phi_t that outlives a restart: source and scope policies, scope knowledge.

    `scopes` learns per kind of need; `source_scopes` the same outcomes per kind of need and
    source (context `source_scope_context`): widening may pay for one source and not another.
    """

    sources: EvidencePolicy = field(default_factory=EvidencePolicy)
    scopes: EvidencePolicy = field(default_factory=EvidencePolicy)
    source_scopes: EvidencePolicy = field(default_factory=EvidencePolicy)
    scope_knowledge: ScopeKnowledge = field(default_factory=ScopeKnowledge)
    extra: dict[str, Any] = field(default_factory=dict)   # other learned state of the node

    def to_dict(self) -> dict[str, Any]:
        return {'format': FORMAT, 'sources': self.sources.to_dict(),
                'scopes': self.scopes.to_dict(), 'source_scopes': self.source_scopes.to_dict(),
                'scope_knowledge': self.scope_knowledge.to_dict(),
                'extra': self.extra}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ThinkingMemory:
        data = _mapping(data, 'thinking strategy')
        if data.get('format') != FORMAT:
            raise ValueError(f'not a {FORMAT} file (format {data.get("format")!r})')
        return cls(sources=EvidencePolicy.from_dict(data.get('sources', {})),
                   scopes=EvidencePolicy.from_dict(data.get('scopes', {})),
                   source_scopes=EvidencePolicy.from_dict(data.get('source_scopes', {})),
                   scope_knowledge=ScopeKnowledge.from_dict(data.get('scope_knowledge', {})),
                   extra=dict(data.get('extra', {})))

    def save(self, path: str | os.PathLike) -> None:
        """Atomic write (temporary file, fsync, rename): a kill leaves the old or the new one."""
        path = pathlib.Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + '.tmp')
        with open(tmp, 'w') as f:
            json.dump(self.to_dict(), f, indent=1, sort_keys=True)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> ThinkingMemory:
        """The saved Phi_t; a fresh one when the file does not exist; ValueError when bad."""
        path = pathlib.Path(path)
        if not path.exists():
            return cls()
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f'{path}: cannot read the thinking strategy: {err}') from err
        if not isinstance(data, dict):
            raise ValueError(f'{path}: not a thinking strategy file')
        try:
            return cls.from_dict(data)
        except (TypeError, ValueError) as err:
            raise ValueError(f'{path}: {err}') from err


def _mapping(value: Any, what: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ValueError(f'the {what} must be a mapping, got {type(value).__name__}')
    return value


def _unique(items: Iterable[str]) -> list[str]:
    return list(dict.fromkeys(i for i in items if i))
