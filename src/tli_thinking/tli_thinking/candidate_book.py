"""Candidate bookkeeping of the thinking strategy (Phi_t itself: evidence_preferences)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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
