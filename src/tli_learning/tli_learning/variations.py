"""View variations (ROS-free): how a view of an object can differ from its usual look, learnt
from two views of one object, and given to every class the classifier learns.

Thinking looks at some objects twice (another view of an earlier episode). When one of the two
views lies far from every class's usual look and the other does not, their difference is one way
in which a view can go odd in this world: a smear, a cover, a cut at the image border, a colour
cast; nobody names it, and the pair needs no label. Every class is then trained with those
differences added to some of its usual views. A known class has a few odd frames among the
teacher's labelled ones, a category formed from unlabelled evidence has none, and a classifier
learns the odd look as the class that happens to have it; with the same variations for every
class, a known and a new class learn the odd looks alike.

Only the classifier sees the made-up rows: the open-set detector and every validation score are
fitted on real observations, so the classes' extents for what is unexplained do not grow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_FACTOR = 3.0
DEFAULT_COPIES = 3
DEFAULT_LIMIT = 100


@dataclass(frozen=True)
class VariationSettings:
    """factor: a view is odd when its distance to the nearest class's usual look is more than
    `factor` times the training rows' median distance to their own class; copies: made-up rows
    per class and variation; limit: at most this many variations are used (a spread choice)."""

    factor: float = DEFAULT_FACTOR
    copies: int = DEFAULT_COPIES
    limit: int = DEFAULT_LIMIT

    def __post_init__(self) -> None:
        if not np.isfinite(self.factor) or self.factor <= 0.0:
            raise ValueError(f'the variation factor must be positive, got {self.factor}')
        if self.copies < 1:
            raise ValueError(f'variation copies must be >= 1, got {self.copies}')
        if self.limit < 0:
            raise ValueError(f'the variation limit must be >= 0, got {self.limit}')


@dataclass(frozen=True)
class Variations:
    """What a model learnt from view pairs: the variations used and how many pairs showed one."""

    shifts: np.ndarray    # (k, d): the odd view minus the usual one
    pairs: int            # pairs given
    odd: int              # pairs with exactly one odd view (before the limit)
    usual: np.ndarray | None = None   # training rows no farther than the factor allows


class _Looks:
    """Every class's usual look: its median, and one robust spread per feature component pooled
    over the classes (the median absolute deviation from the class medians)."""

    def __init__(self, X: np.ndarray, y: np.ndarray) -> None:
        self.classes = np.unique(y)
        self.centres = np.vstack([np.median(X[y == c], axis=0) for c in self.classes])
        residual = X - self.centres[np.searchsorted(self.classes, y)]
        spread = 1.4826 * np.median(np.abs(residual), axis=0)
        # a component that no class varies in: its standard deviation, else its unit
        std = residual.std(axis=0)
        self.spread = np.where(spread > 0.0, spread, np.where(std > 0.0, std, 1.0))
        self.own = self._distance(X, self.centres[np.searchsorted(self.classes, y)])

    def _distance(self, X: np.ndarray, centres: np.ndarray) -> np.ndarray:
        return np.sqrt(np.mean(((X - centres) / self.spread) ** 2, axis=-1))

    def nearest(self, X: np.ndarray) -> np.ndarray:
        """Every row's distance to the nearest class's usual look."""
        return self._distance(X[:, None, :], self.centres[None, :, :]).min(axis=1)


def view_variations(X: np.ndarray, y: np.ndarray, first: np.ndarray, second: np.ndarray,
                    settings: VariationSettings = VariationSettings(),
                    seed: int = 0) -> Variations:
    """The variations two views of one object show (`first[i]` and `second[i]`, rows laid out
    as X): the odd view minus the usual one, for every pair with exactly one odd view (judged
    against the classes of the training rows X, y). More than `settings.limit`: a seeded choice."""
    X, first, second = (np.asarray(a, dtype=float) for a in (X, first, second))
    if first.shape != second.shape:
        raise ValueError(f'view pairs need as many first as second views, got {first.shape} '
                         f'and {second.shape}')
    width = X.shape[1]
    if len(first) == 0 or len(X) == 0:
        return Variations(np.zeros((0, width)), len(first), 0)
    if first.shape[1] != width:
        raise ValueError(f'view pairs have {first.shape[1]} components, the training rows '
                         f'{width}')
    looks = _Looks(X, np.asarray(y))
    limit = settings.factor * float(np.median(looks.own))
    usual = looks.own <= limit
    da, db = looks.nearest(first), looks.nearest(second)
    odd_first = (da > limit) & (db <= limit)
    odd_second = (db > limit) & (da <= limit)
    shifts = np.vstack([first[odd_first] - second[odd_first],
                        second[odd_second] - first[odd_second]])
    odd = len(shifts)
    if odd > settings.limit:
        keep = np.sort(np.random.default_rng(seed).choice(odd, settings.limit, replace=False))
        shifts = shifts[keep]
    return Variations(shifts, len(first), odd, usual)


def with_variations(X: np.ndarray, y: np.ndarray, variations: Variations,
                    settings: VariationSettings = VariationSettings(),
                    seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """X, y (the rows `variations` was found with) and, for every class, `settings.copies`
    made-up rows per variation: a usual row of the class (seeded choice among those no farther
    than the factor allows) plus the variation. Unchanged without variations."""
    shifts = variations.shifts
    if len(shifts) == 0:
        return X, y
    y = np.asarray(y)
    usual = variations.usual
    rng = np.random.default_rng(seed)
    rows, labels = [X], [y]
    count = len(shifts) * settings.copies
    for c in np.unique(y):
        members = np.flatnonzero((y == c) & usual)
        if len(members) == 0:
            members = np.flatnonzero(y == c)
        base = X[members[rng.integers(len(members), size=count)]]
        rows.append(base + np.repeat(shifts, settings.copies, axis=0))
        labels.append(np.full(count, c, dtype=y.dtype))
    return np.vstack(rows), np.concatenate(labels)
