"""Open-set criterion (ROS-free): is an observation explained by the known output categories?

A classifier alone cannot say so: a random forest answers with its training classes however far
an input lies from them, often with high confidence, because trees extrapolate a constant. The
criterion here is the distance to the class statistics instead, as in the class-conditional
Gaussian detectors of open-set recognition (Mahalanobis distance with a shared covariance):

* the features are standardised by their pooled within-class spread;
* every class has its mean; the classes share one within-class covariance estimated with
  Ledoit-Wolf shrinkage (scikit-learn), which stays well conditioned with a few dozen samples
  in ten or more dimensions, where per-class covariances would not (tried: per-class and
  blended covariances gave no better separation and more false alarms);
* training samples far from their class (a correctly labelled episode with a sensor glitch)
  would inflate that covariance: the statistics are refitted without the samples beyond the
  chi 0.99 point (relative to the median distance of the kept ones) until the kept set is
  stable, at most 5 times (a reweighted estimator; scikit-learn's MinCovDet was tried and is
  unstable with 15 samples a class in 11 dimensions);
* every class has its own scale: the shared covariance fits the classes' pooled spread, but a
  class whose look varies more (a long object seen lying in any direction) lies wider than the
  others, and a tight class would pull the pooled figure down for all; out of fold, the median
  distance of a class's members to their own mean, relative to that of all members, is the
  class's scale (1 with too little data for folds);
* the novelty score of x is its smallest distance to a class mean in units of that class's
  scale;
* the threshold is calibrated on data, not assumed: the training data is split into stratified
  folds, each fold is scored by statistics fitted without it, and the out-of-fold scores are
  what unseen members of known classes look like. Their median, robust to the glitched
  samples, sets the scale; the chi distribution with as many degrees of freedom as features
  sets the shape: threshold = margin * median * sqrt(chi2(quantile) / chi2(0.5)).

Per-class scales call fewer known views unknown than one pooled scale, and keep every new kind
unknown (docs/measurements.md; `scripts/open_set_check.py SCENARIO --with-new 15 [--pooled]`
compares the two offline).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
import math

import numpy as np
from scipy import stats
from scipy.cluster.hierarchy import fcluster, linkage
from sklearn.covariance import LedoitWolf
from sklearn.model_selection import StratifiedKFold
from sklearn.preprocessing import StandardScaler

DEFAULT_QUANTILE = 0.9999
# The out-of-fold calibration puts the known categories' own unusual views (a pose whose
# silhouette is rare) just beyond margin 1; the margin lets them in while every new object kind
# stays beyond it, short of where a new kind shaped like a known one would pass as known
# (docs/measurements.md, `scripts/open_set_check.py`).
DEFAULT_MARGIN = 1.4
DEFAULT_LOOK_MIN = 0

@dataclass(frozen=True)
class NoveltyResult:
    """Per-observation novelty scores and whether the known classes explain each observation."""

    scores: np.ndarray     # smallest distance to a known class mean [that class's scale]
    explained: np.ndarray  # bool, scores <= threshold
    nearest: list[str]     # the class whose mean is nearest
    threshold: float


def standardize(scaler: StandardScaler, X: np.ndarray) -> np.ndarray:
    """``scaler.transform(X)`` for a dense array, bit for bit, without scikit-learn's per-call
    input validation (most of the time of a transform of a few rows): the same float64 copy,
    minus ``mean_``, divided by ``scale_``."""
    Z = np.array(X, dtype=np.float64)
    if scaler.with_mean:
        Z -= scaler.mean_
    if scaler.with_std:
        Z /= scaler.scale_
    return Z


class ClassNovelty:
    """Distance-to-class-statistics novelty detector with an out-of-fold calibrated threshold."""

    def __init__(self, quantile: float = DEFAULT_QUANTILE, margin: float = DEFAULT_MARGIN,
                 folds: int = 5, seed: int = 0, class_scales: bool = True,
                 look_min: int = DEFAULT_LOOK_MIN) -> None:
        if not 0.5 <= quantile < 1.0:
            raise ValueError(f'quantile must be in [0.5, 1), got {quantile}')
        if margin < 1.0:
            raise ValueError(f'margin must be >= 1, got {margin}')
        self.quantile = quantile
        self.margin = margin
        self.folds = folds
        self.seed = seed
        self.class_scales = bool(class_scales)   # False: one pooled scale, every class 1
        if look_min < 0 or look_min == 1:
            raise ValueError(f'look_min must be 0 (one look a class) or >= 2, got {look_min}')
        self.look_min = int(look_min)

    # -- fitting ------------------------------------------------------------------------------

    @staticmethod
    def _chi_ratio(quantile: float, dims: int) -> float:
        """How far the `quantile` of a chi distribution lies beyond its median."""
        return float(np.sqrt(stats.chi2.ppf(quantile, dims) / stats.chi2.ppf(0.5, dims)))

    @classmethod
    def _fit_once(cls, X: np.ndarray, y: np.ndarray, keep: np.ndarray):
        classes = sorted(set(y.tolist()))
        index = np.array([classes.index(c) for c in y])
        raw_means = np.vstack([X[(index == c) & keep].mean(axis=0)
                               for c in range(len(classes))])
        # Standardise by the pooled within-class spread, not the global one: features that tell
        # the classes apart have a large global spread, and shrinking towards the identity would
        # then inflate exactly their within-class variance.
        scaler = StandardScaler().fit((X - raw_means[index])[keep])
        Z = standardize(scaler, X)
        means = standardize(scaler, raw_means)
        centred = (Z - means[index])[keep]
        if len(centred) > len(classes):
            precision = LedoitWolf(assume_centered=True).fit(centred).precision_
        else:  # one sample per class: no within-class spread to estimate
            precision = np.eye(Z.shape[1])
        return scaler, classes, means, precision

    @classmethod
    def _statistics(cls, X: np.ndarray, y: np.ndarray, iterations: int = 5):
        """Class means and shared precision, refitted without far samples until stable;
        and which samples were kept."""
        classes = sorted(set(y.tolist()))
        index = np.array([classes.index(c) for c in y])
        keep = np.ones(len(X), dtype=bool)
        fitted = cls._fit_once(X, y, keep)
        for _ in range(iterations):
            scaler, _, means, precision = fitted
            d = cls._distances(standardize(scaler, X), means, precision)
            own = d[np.arange(len(X)), index]
            new = own <= np.median(own[keep]) * cls._chi_ratio(0.99, X.shape[1])
            for c in range(len(classes)):  # never drop a whole class
                if not np.any(new & (index == c)):
                    new |= index == c
            if np.array_equal(new, keep):
                break
            keep = new
            fitted = cls._fit_once(X, y, keep)
        return fitted, keep

    def _looks(self, X: np.ndarray, y: np.ndarray):
        """The statistics with a class's second look as a component of its own: (scaler,
        component means, shared precision, every component's class as an index into the
        sorted classes).

        The reweighting drops a class's members far from its mean as glitches; but members
        that lie far from the mean *together* (single linkage at the distance the class's 0.99
        extent puts between two of its members, at least `look_min` of them, their mean beyond
        twice that extent) are another look of the class (a capsule standing among lying ones),
        not glitches or its tail: with them dropped, every view of that look would be called
        unexplained. Such a group becomes a component, and the distance to a class is the
        distance to its nearest component."""
        classes = sorted(set(y.tolist()))
        index = np.array([classes.index(c) for c in y])
        (scaler, _, means, precision), keep = self._statistics(X, y)
        parts = index.copy()
        if self.look_min >= 2:
            Z = standardize(scaler, X)
            W = Z @ np.linalg.cholesky(precision)   # Euclidean here = Mahalanobis there
            own = self._distances(Z, means, precision)[np.arange(len(X)), index]
            extent = float(np.median(own[keep])) * self._chi_ratio(0.99, X.shape[1])
            for c in range(len(classes)):
                far = np.flatnonzero((index == c) & ~keep)
                if len(far) < self.look_min:
                    continue
                # two members of one look lie sqrt(2) times as far apart as from their mean
                groups = fcluster(linkage(W[far], method='single'), t=math.sqrt(2.0) * extent,
                                  criterion='distance')
                for g in np.unique(groups):
                    members = far[groups == g]
                    centre = Z[members].mean(axis=0, keepdims=True)
                    # beyond twice the extent: a mode of its own, not the class's tail
                    if (len(members) >= self.look_min and self._distances(
                            centre, means[c:c + 1], precision)[0, 0] > 2.0 * extent):
                        parts[members] = parts.max() + 1
        if np.array_equal(parts, index):
            return scaler, means, precision, np.arange(len(classes))
        owner = np.array([index[np.flatnonzero(parts == p)[0]] for p in range(parts.max() + 1)])
        (scaler, _, means, precision), _ = self._statistics(X, parts)
        return scaler, means, precision, owner

    @classmethod
    def _nearest_look(cls, Z: np.ndarray, means: np.ndarray, precision: np.ndarray,
                      owner: np.ndarray, classes: int) -> np.ndarray:
        """Distance of every row to every class: to the nearest of its components."""
        d = cls._distances(Z, means, precision)
        return np.column_stack([d[:, owner == c].min(axis=1) for c in range(classes)])

    @staticmethod
    def _distances(Z: np.ndarray, means: np.ndarray, precision: np.ndarray) -> np.ndarray:
        diff = Z[:, None, :] - means[None, :, :]
        d2 = np.einsum('nkd,de,nke->nk', diff, precision, diff)
        return np.sqrt(np.maximum(d2, 0.0))

    def fit(self, X: np.ndarray, y: np.ndarray) -> ClassNovelty:
        X = np.asarray(X, dtype=float)
        y = np.asarray(y)
        if X.ndim != 2 or len(X) != len(y) or len(X) == 0:
            raise ValueError(f'need a non-empty 2-D X with one label per row, got {X.shape} '
                             f'and {len(y)} labels')
        self.classes_ = sorted(set(y.tolist()))
        self.scaler_, self.means_, self.precision_, self.owner_ = self._looks(X, y)
        self.class_scales_ = np.ones(len(self.classes_))
        oof = self._out_of_fold(X, y)
        if oof.size:
            index = np.array([self.classes_.index(c) for c in y])
            own = oof[np.arange(len(X)), index]
            pooled = float(np.median(own))
            if pooled > 0 and self.class_scales:
                self.class_scales_ = np.maximum([float(np.median(own[index == c])) / pooled
                                                 for c in range(len(self.classes_))], 1e-6)
            self.oof_scores_ = (oof / self.class_scales_).min(axis=1)
        else:
            self.oof_scores_ = np.zeros(0)
        # Too little data for folds: the in-sample distances, which are optimistic.
        scores = self.oof_scores_ if self.oof_scores_.size else self.score(X)
        self.threshold_ = (self.margin * float(np.median(scores))
                           * self._chi_ratio(self.quantile, X.shape[1]))
        return self

    def _out_of_fold(self, X: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Out-of-fold distances (n x classes) of every sample to every class mean, each fold
        scored by statistics fitted without it; empty with too little data for folds."""
        counts = Counter(y.tolist())
        k = min(self.folds, min(counts.values()))
        if k < 2 or len(counts) < 1:
            return np.zeros(0)
        splitter = StratifiedKFold(n_splits=k, shuffle=True, random_state=self.seed)
        distances = np.zeros((len(X), len(self.classes_)))
        # A single class cannot be stratified; plain folds split it just as well.
        split_y = y if len(counts) > 1 else np.zeros(len(y))
        for train, test in splitter.split(X, split_y):
            # every class has at least k members, so every training fold holds all classes
            scaler, means, precision, owner = self._looks(X[train], y[train])
            distances[test] = self._nearest_look(standardize(scaler, X[test]), means,
                                                 precision, owner, len(self.classes_))
        return distances

    # -- scoring ------------------------------------------------------------------------------

    def _class_distances(self, X: np.ndarray) -> np.ndarray:
        """Mahalanobis distance of every row to every known class mean, in units of the
        class's scale (n x classes)."""
        X = np.asarray(X, dtype=float)
        if X.shape[0] == 0:
            return np.zeros((0, len(self.classes_)))
        return (self._nearest_look(standardize(self.scaler_, X), self.means_,
                                   self.precision_, self.owner_, len(self.classes_))
                / self.class_scales_)

    def score(self, X: np.ndarray) -> np.ndarray:
        return self._class_distances(X).min(axis=1)

    def judge(self, X: np.ndarray) -> NoveltyResult:
        d = self._class_distances(X)
        scores = d.min(axis=1)
        nearest = [self.classes_[i] for i in d.argmin(axis=1)]
        return NoveltyResult(scores, scores <= self.threshold_, nearest, self.threshold_)
