"""Phi_t: the thinking strategy's learned experience, and the candidate bookkeeping."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ThinkingPolicy:
    """Learns which candidates turn out useful from verification outcomes (Beta posteriors).

    Keys are opaque runtime names (a candidate feature as perception named it). The posterior
    mean is used as a prior when candidates are ranked; it never replaces verification.
    """

    prior_alpha: float = 1.0
    prior_beta: float = 1.0
    successes_: dict[str, float] = field(default_factory=dict)
    failures_: dict[str, float] = field(default_factory=dict)

    def update(self, key: str, useful: bool) -> None:
        target = self.successes_ if useful else self.failures_
        target[key] = target.get(key, 0.0) + 1.0

    def preference(self, key: str) -> float:
        a = self.prior_alpha + self.successes_.get(key, 0.0)
        b = self.prior_beta + self.failures_.get(key, 0.0)
        return a / (a + b)

    def preferences(self) -> dict[str, float]:
        keys = sorted(set(self.successes_) | set(self.failures_))
        return {k: self.preference(k) for k in keys}


@dataclass
class CandidateBook:
    """Rejected candidates are kept, with the evidence size they were rejected at.

    A rejected candidate becomes eligible again once the labelled evidence has grown by
    `regrowth` times since its rejection: more evidence may reveal a weak but real effect.
    """

    regrowth: float = 2.0
    rejected_: dict[str, int] = field(default_factory=dict)

    def reject(self, name: str, evidence_size: int) -> None:
        self.rejected_[name] = int(evidence_size)

    def accept(self, name: str) -> None:
        self.rejected_.pop(name, None)

    def eligible(self, names: list[str], evidence_size: int) -> list[str]:
        return [n for n in names
                if n not in self.rejected_ or evidence_size >= self.regrowth * self.rejected_[n]]


def random_expansion(candidates: list[str], rng: np.random.Generator) -> list[str]:
    """The random-expansion baseline: a random number (1..n) of random candidates, unverified."""
    if not candidates:
        return []
    k = int(rng.integers(1, len(candidates) + 1))
    return sorted(rng.choice(sorted(candidates), size=k, replace=False).tolist())
