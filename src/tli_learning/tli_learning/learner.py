"""ConstructData and Learn (ROS-free): data sets, scikit-learn models and a model store.

Feature names and labels are opaque strings here: the caller decides which features a model uses
and the labels come from the data.
"""

from __future__ import annotations

from collections import Counter, OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import hashlib
import json
import math
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.calibration import CalibratedClassifierCV
from sklearn.dummy import DummyClassifier
from sklearn.ensemble import ExtraTreesClassifier, RandomForestClassifier
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import confusion_matrix
from sklearn.model_selection import cross_val_predict, StratifiedKFold
from sklearn.neighbors import KNeighborsClassifier
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from tli_common.features import FeatureSet
from tli_learning.novelty import ClassNovelty, NoveltyResult, standardize
from tli_learning.variations import VariationSettings, view_variations, with_variations

DEFAULT_MODEL_TYPE = 'random_forest'


def _random_forest(seed: int) -> RandomForestClassifier:
    return RandomForestClassifier(n_estimators=100, random_state=seed)


def _extra_trees(seed: int) -> ExtraTreesClassifier:
    return ExtraTreesClassifier(n_estimators=100, random_state=seed)


def _logistic(seed: int) -> LogisticRegression:
    return LogisticRegression(max_iter=1000, random_state=seed)


def _knn(seed: int) -> KNeighborsClassifier:
    del seed  # deterministic by construction
    return KNeighborsClassifier(n_neighbors=5)


class CalibratedSVC(ClassifierMixin, BaseEstimator):
    """An SVC with probabilities from sigmoid calibration on internal stratified folds.

    SVC(probability=True) is deprecated; this wraps CalibratedClassifierCV(SVC(), ensemble=False)
    and picks the number of calibration folds from the data it is fitted on, so that small
    training sets (and small cross-validation folds) still work. A class with a single sample
    leaves no held-out data: the calibration then uses the training data itself.
    """

    def __init__(self, C: float = 1.0, kernel: str = 'rbf', gamma: str | float = 'scale',
                 calibration_folds: int = 5) -> None:
        self.C = C
        self.kernel = kernel
        self.gamma = gamma
        self.calibration_folds = calibration_folds

    def fit(self, X: np.ndarray, y: np.ndarray) -> CalibratedSVC:
        y = np.asarray(y)
        smallest = min(Counter(y.tolist()).values())
        if smallest >= 2:
            cv: Any = min(self.calibration_folds, smallest)
        else:
            cv = [(np.arange(len(y)), np.arange(len(y)))]
        svc = SVC(C=self.C, kernel=self.kernel, gamma=self.gamma)
        self.calibrated_ = CalibratedClassifierCV(svc, cv=cv, ensemble=False).fit(X, y)
        self.classes_ = self.calibrated_.classes_
        return self

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self.calibrated_.predict_proba(X)

    def predict(self, X: np.ndarray) -> np.ndarray:
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]


def _svm(seed: int) -> CalibratedSVC:
    del seed  # deterministic: SVC and the unshuffled calibration folds use no randomness
    return CalibratedSVC()


# Model type name -> factory of the unfitted estimator for a seed.
MODEL_FACTORIES = {
    'random_forest': _random_forest,
    'extra_trees': _extra_trees,
    'logistic': _logistic,
    'knn': _knn,
    'svm': _svm,
}
MODEL_TYPES = tuple(MODEL_FACTORIES)


@dataclass(frozen=True)
class Dataset:
    """Learning material D_t: one row per valid sample, and why every other sample was dropped."""

    X: np.ndarray
    y: np.ndarray
    episode_ids: list[str]
    features: tuple[str, ...] = ()
    sizes: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.episode_ids)

    def class_counts(self) -> dict[str, int]:
        return dict(sorted(Counter(self.y.tolist()).items()))


@dataclass(frozen=True)
class CVResult:
    """Stratified cross-validated accuracy and the pooled confusion matrix (true x predicted)."""

    accuracy: float
    folds: int
    classes: list[str]
    confusion: np.ndarray
    message: str = ''


def distinct_feature_names(feature_names: Sequence[str]) -> tuple[str, ...]:
    """The names as a tuple; ValueError for none, an empty one or a repeated one."""
    names = tuple(feature_names)
    if not names:
        raise ValueError('no input features given; name at least one feature')
    if any(not n for n in names):
        raise ValueError(f'feature names must not be empty: {list(names)}')
    duplicates = sorted(n for n, c in Counter(names).items() if c > 1)
    if duplicates:
        raise ValueError(f'feature(s) {duplicates} named more than once')
    return names


def _expected_sizes(feature_sets: Sequence[FeatureSet],
                    names: Sequence[str]) -> dict[str, int]:
    """The most common component count of each name (ties: the first seen)."""
    sizes: dict[str, int] = {}
    for name in names:
        counts = Counter(int(np.asarray(fs.features[name]).size)
                         for fs in feature_sets if name in fs.features)
        if counts:
            sizes[name] = counts.most_common(1)[0][0]
    return sizes


def _sample_problem(fs: FeatureSet, names: Sequence[str], sizes: Mapping[str, int],
                    require_label: bool) -> str:
    """Why a sample cannot be used ('' when it can)."""
    missing = [n for n in names if n not in fs.features]
    if missing:
        return f'missing feature(s) {missing}'
    for name in names:
        values = np.asarray(fs.features[name], dtype=float).ravel()
        if name in sizes and values.size != sizes[name]:
            return f'feature {name!r} has {values.size} component(s), expected {sizes[name]}'
        if not np.all(np.isfinite(values)):
            return f'feature {name!r} has non-finite values {values.tolist()}'
    if require_label and not fs.label:
        return 'no label'
    return ''


def construct_data(feature_sets: Sequence[FeatureSet], feature_names: Sequence[str],
                   require_label: bool = True,
                   sizes: Mapping[str, int] | None = None) -> Dataset:
    """Build (X, y) from feature sets, concatenating the named features in the given order.

    A sample is dropped, with its reason in ``rejected``, when a named feature is missing, has
    non-finite values or an unexpected component count (``sizes``, or else the most common count
    among the samples), when it has no label (if ``require_label``), or when its episode already
    appeared earlier in ``feature_sets``. Raises ValueError for an empty or repeated feature name.
    """
    names = distinct_feature_names(feature_names)
    expected = dict(sizes) if sizes is not None else _expected_sizes(feature_sets, names)
    rows: list[np.ndarray] = []
    labels: list[str] = []
    episode_ids: list[str] = []
    rejected: dict[str, str] = {}
    seen: set[str] = set()
    for fs in feature_sets:
        if fs.episode_id in seen:
            rejected.setdefault(fs.episode_id, 'episode appears more than once; first one used')
            continue
        seen.add(fs.episode_id)
        problem = _sample_problem(fs, names, expected, require_label)
        if problem:
            rejected[fs.episode_id] = problem
            continue
        rows.append(fs.vector(names))
        labels.append(fs.label)
        episode_ids.append(fs.episode_id)
    width = sum(expected.get(n, 0) for n in names)
    X = np.vstack(rows) if rows else np.zeros((0, width))
    return Dataset(X=X, y=np.asarray(labels, dtype=str), episode_ids=episode_ids, features=names,
                   sizes={n: expected[n] for n in names if n in expected}, rejected=rejected)


@dataclass(frozen=True)
class ViewPairs:
    """Two views of one object per row: `first[i]` and `second[i]`, laid out as a data set's
    rows; `ids` the pairs' episode ids ('a/b'), and why every other pair was dropped."""

    first: np.ndarray
    second: np.ndarray
    ids: list[str]
    rejected: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.ids)


def construct_pairs(pairs: Sequence[tuple[FeatureSet, FeatureSet]],
                    dataset: Dataset) -> ViewPairs:
    """View pairs laid out as the data set's rows; a pair is dropped, with its reason in
    ``rejected``, when either view lacks one of the features, is not finite or has another
    component count than the data set's, or when both views are one episode."""
    names, sizes = dataset.features, dataset.sizes
    first, second, ids = [], [], []
    rejected: dict[str, str] = {}
    for a, b in pairs:
        key = f'{a.episode_id}/{b.episode_id}'
        problem = ('both views are one episode' if a.episode_id == b.episode_id else
                   next((f'{fs.episode_id}: {p}' for fs in (a, b)
                         if (p := _sample_problem(fs, names, sizes, False))), ''))
        if problem:
            rejected[key] = problem
            continue
        first.append(a.vector(names))
        second.append(b.vector(names))
        ids.append(key)
    width = dataset.X.shape[1]
    return ViewPairs(np.vstack(first) if first else np.zeros((0, width)),
                     np.vstack(second) if second else np.zeros((0, width)), ids, rejected)


def make_estimator(model_type: str = DEFAULT_MODEL_TYPE, seed: int = 0, **hyper: Any) -> Pipeline:
    """An unfitted Pipeline(StandardScaler, estimator) of the named type.

    ``hyper`` are estimator parameters. A parameter the chosen estimator does not have but another
    model type does (e.g. ``n_estimators`` for 'knn') is ignored, so callers may pass one shared
    set; a parameter no model type has raises ValueError, as does an unknown model type.
    """
    if model_type not in MODEL_FACTORIES:
        raise ValueError(f'unknown model type {model_type!r}; known types: {list(MODEL_TYPES)}')
    estimator = MODEL_FACTORIES[model_type](int(seed))
    own = estimator.get_params()
    known_anywhere = set().union(*(f(0).get_params() for f in MODEL_FACTORIES.values()))
    unknown = sorted(set(hyper) - known_anywhere)
    if unknown:
        raise ValueError(f'unknown hyperparameter(s) {unknown} for the model types '
                         f'{list(MODEL_TYPES)}')
    estimator.set_params(**{k: v for k, v in hyper.items() if k in own})
    return Pipeline([('scale', StandardScaler()), ('model', estimator)])


def _fit_to_size(estimator: Pipeline, n_samples: int) -> Pipeline:
    """Shrink a neighbourhood size that exceeds the available training samples."""
    params = estimator.get_params()
    if 'model__n_neighbors' in params and params['model__n_neighbors'] > n_samples:
        estimator.set_params(model__n_neighbors=max(1, n_samples))
    return estimator


def predict_proba(estimator: Pipeline, X: np.ndarray) -> np.ndarray:
    """The fitted pipeline's predict_proba, bit for bit, without its per-call overhead where
    that dominates.

    A scaled forest predicting a few rows spends nearly all of scikit-learn's predict_proba in
    input validation and joblib dispatch per tree, not in the trees (docs/measurements.md).
    For Pipeline(StandardScaler, single-output forest) this runs the same arithmetic in the
    same order: the scaler's ``(X - mean_) / scale_`` in float64, the rows as
    float32, every tree's leaf fractions summed in tree order, divided by the number of trees
    (scikit-learn's ForestClassifier.predict_proba with n_jobs=None). Anything else, and input
    that is not finite, goes through scikit-learn.
    """
    steps = [step for _, step in estimator.steps]
    X = np.asarray(X, dtype=float)
    if (len(steps) != 2 or type(steps[0]) is not StandardScaler
            or not isinstance(steps[1], (RandomForestClassifier, ExtraTreesClassifier))
            or steps[1].n_outputs_ != 1 or steps[1].n_jobs not in (None, 1) or X.ndim != 2
            or X.shape[1] != steps[0].n_features_in_ or not np.all(np.isfinite(X))):
        return estimator.predict_proba(X)
    scaler, forest = steps
    Z32 = np.ascontiguousarray(standardize(scaler, X), dtype=np.float32)
    proba = np.zeros((Z32.shape[0], int(forest.n_classes_)), dtype=np.float64)
    for tree in forest.estimators_:
        proba += tree.tree_.predict(Z32)[:, :tree.n_classes_]
    proba /= len(forest.estimators_)
    return proba


def _one_class_estimator() -> Pipeline:
    return Pipeline([('scale', StandardScaler()), ('model', DummyClassifier(strategy='prior'))])


def cross_validate(dataset: Dataset, folds: int, seed: int = 0,
                   model_type: str = DEFAULT_MODEL_TYPE, **hyper: Any) -> CVResult:
    """Stratified k-fold accuracy and confusion matrix (rows: true, columns: predicted).

    ``folds`` is reduced to the smallest class count. With fewer than two classes or fewer than
    two samples in some class the accuracy is NaN (the result says why).
    """
    counts = dataset.class_counts()
    classes = list(counts)
    empty = np.zeros((len(classes), len(classes)), dtype=int)
    if len(classes) < 2:
        return CVResult(math.nan, 0, classes, empty, 'cross-validation needs two classes')
    smallest = min(counts.values())
    if smallest < 2 or folds < 2:
        return CVResult(math.nan, 0, classes, empty,
                        f'cross-validation needs >= 2 folds and >= 2 samples per class; '
                        f'class counts {counts}')
    k = min(int(folds), smallest)
    splitter = StratifiedKFold(n_splits=k, shuffle=True, random_state=int(seed))
    smallest_train = min(len(train) for train, _ in splitter.split(dataset.X, dataset.y))
    estimator = _fit_to_size(make_estimator(model_type, seed, **hyper), smallest_train)
    proba = cross_val_predict(estimator, dataset.X, dataset.y, cv=splitter,
                              method='predict_proba')
    predicted = np.asarray(classes)[np.argmax(proba, axis=1)]
    accuracy = float(np.mean(predicted == dataset.y))
    matrix = confusion_matrix(dataset.y, predicted, labels=classes)
    return CVResult(accuracy, k, classes, matrix, f'{k}-fold stratified cross-validation')


def model_id_for(prefix: str, model_type: str, features: Sequence[str],
                 episode_ids: Sequence[str], seed: int, hyper: Mapping[str, Any],
                 views: Sequence[Any] = ()) -> str:
    """A deterministic id: the prefix and a short hash of everything that determines the model
    (`views`: what identifies the view pairs it learnt variations from, if any)."""
    content = {'type': model_type, 'features': list(features), 'episodes': list(episode_ids),
               'seed': int(seed), 'hyper': {k: hyper[k] for k in sorted(hyper)}}
    if views:
        content['views'] = list(views)
    key = json.dumps(content, sort_keys=True, default=str)
    return f'{prefix or "model"}-{hashlib.sha1(key.encode()).hexdigest()[:10]}'


class TrainedModel:
    """A recognition model M_t: named input features -> labels, with its training figures."""

    def __init__(self, model_id: str, model_type: str = DEFAULT_MODEL_TYPE,
                 features: Sequence[str] = (), seed: int = 0,
                 novelty: Mapping[str, float] | None = None, **hyper: Any) -> None:
        self.model_id = model_id
        self.model_type = model_type
        self.features = tuple(features)
        self.seed = seed
        self.novelty = dict(novelty or {})   # ClassNovelty parameters (quantile, margin)
        self.hyper = dict(hyper)

    def fit(self, dataset: Dataset, cv_folds: int = 0, open_set: bool = True,
            views: ViewPairs | None = None,
            variation: VariationSettings | None = None) -> TrainedModel:
        """Fit on the data set (whose features must be this model's); cross-validate if asked.

        ``open_set`` False fits no open-set detector: the model predicts but cannot judge
        whether the known classes explain an input (a model for one verification split).
        ``views`` (two views of one object each, laid out as the data set's rows) give the
        classifier the variations they show (`tli_learning.variations`); the
        open-set detector and the cross-validation use the data set alone."""
        if tuple(dataset.features) != self.features:
            raise ValueError(f'data set features {list(dataset.features)} differ from the '
                             f'model features {list(self.features)}')
        if len(dataset) == 0:
            raise ValueError('cannot fit on an empty data set')
        classes = sorted(set(dataset.y.tolist()))
        if len(classes) == 1:
            # One class: the chosen estimator may refuse to fit; the answer is that class anyway.
            estimator = _one_class_estimator()
        else:
            estimator = _fit_to_size(make_estimator(self.model_type, self.seed, **self.hyper),
                                     len(dataset))
        settings = variation or VariationSettings()
        none = np.zeros((0, dataset.X.shape[1]))
        first, second = (views.first, views.second) if views is not None else (none, none)
        self.variations_ = view_variations(dataset.X, dataset.y, first, second, settings,
                                           self.seed)
        X, y = with_variations(dataset.X, dataset.y, self.variations_, settings, self.seed)
        estimator.fit(X, y)
        self.estimator_ = estimator
        self.classes_ = [str(c) for c in estimator.classes_]
        self.feature_sizes_ = dict(dataset.sizes)
        self.training_samples_ = len(dataset)
        self.training_episode_ids_ = list(dataset.episode_ids)
        self.cv_ = (cross_validate(dataset, cv_folds, self.seed, self.model_type, **self.hyper)
                    if cv_folds >= 2 else None)
        self.cv_accuracy_ = self.cv_.accuracy if self.cv_ is not None else math.nan
        # The open-set criterion: how far an input may lie from the known classes' statistics.
        self.novelty_ = (ClassNovelty(seed=self.seed, **self.novelty).fit(dataset.X, dataset.y)
                         if open_set else None)
        return self

    @property
    def novelty_threshold_(self) -> float:
        return float(self.novelty_.threshold_) if self.novelty_ is not None else math.nan

    def predict_matrix(self, X: np.ndarray) -> tuple[list[str], np.ndarray]:
        """Labels and predicted-class probabilities for rows laid out as the training data."""
        X = np.asarray(X, dtype=float)
        if X.shape[0] == 0:
            return [], np.zeros(0)
        proba = predict_proba(self.estimator_, X)
        best = np.argmax(proba, axis=1)
        return [self.classes_[i] for i in best], proba[np.arange(len(best)), best].astype(float)

    def judge_matrix(self, X: np.ndarray) -> NoveltyResult:
        """Open-set judgement of rows laid out as the training data."""
        if self.novelty_ is None:
            raise ValueError(f'model {self.model_id!r} was trained for predictions only: it has '
                             f'no open-set check')
        return self.novelty_.judge(np.asarray(X, dtype=float))

    def _matrix(self, feature_sets: Sequence[FeatureSet]) -> np.ndarray:
        data = construct_data(feature_sets, self.features, require_label=False,
                              sizes=self.feature_sizes_)
        if data.rejected:
            episode, reason = next(iter(data.rejected.items()))
            raise ValueError(f'model {self.model_id!r} cannot recognise episode {episode!r}: '
                             f'{reason} (it needs {list(self.features)})')
        return data.X

    def predict(self, feature_sets: Sequence[FeatureSet]) -> tuple[list[str], np.ndarray]:
        """Labels and confidences; ValueError naming the episode and feature of a bad sample."""
        return self.predict_matrix(self._matrix(feature_sets))

    def predict_open(self, feature_sets: Sequence[FeatureSet]
                     ) -> tuple[list[str], np.ndarray, NoveltyResult]:
        """Closed-set labels and confidences, and whether the known classes explain each input."""
        X = self._matrix(feature_sets)
        labels, confidences = self.predict_matrix(X)
        return labels, confidences, self.judge_matrix(X)


def train_model(dataset: Dataset, model_type: str = DEFAULT_MODEL_TYPE, seed: int = 0,
                prefix: str = '', cv_folds: int = 0, model_id: str = '',
                novelty: Mapping[str, float] | None = None, open_set: bool = True,
                views: ViewPairs | None = None, variation: VariationSettings | None = None,
                **hyper: Any) -> TrainedModel:
    """Fit a TrainedModel, named ``model_id`` or else deterministically from its inputs
    (``views``: see `TrainedModel.fit`)."""
    make_estimator(model_type, seed, **hyper)  # fail early on a bad type or hyperparameter
    model_id = model_id or model_id_for(prefix, model_type, dataset.features,
                                        list(zip(dataset.episode_ids, dataset.y.tolist())),
                                        seed, hyper, views.ids if views is not None else ())
    return TrainedModel(model_id, model_type, dataset.features, seed, novelty=novelty,
                        **hyper).fit(dataset, cv_folds=cv_folds, open_set=open_set,
                                     views=views, variation=variation)


def select_model_type(dataset: Dataset, folds: int, seed: int = 0,
                      model_types: Sequence[str] = MODEL_TYPES,
                      **hyper: Any) -> tuple[str, dict[str, float]]:
    """Model selection by validation: the type with the best stratified cross-validated accuracy.

    Ties go to the type listed first (the default type is first). Returns the chosen type and
    every type's accuracy (NaN where it could not be validated). When the data cannot be
    cross-validated at all (a class with a single sample), nothing can be selected and the first
    type is returned; ValueError only for an empty list of types.
    """
    if not model_types:
        raise ValueError('no model types to select from')
    scores = {t: cross_validate(dataset, folds, seed, t, **hyper).accuracy for t in model_types}
    valid = {t: a for t, a in scores.items() if math.isfinite(a)}
    if not valid:
        return model_types[0], scores
    best = max(valid.values())
    return next(t for t in model_types if valid.get(t) == best), scores


class ModelStore:
    """Trained models by id, bounded, least recently used evicted first.

    Models that have been active (named by O_t) are the history of M_t and are kept longer: they
    are evicted only when no other model is left to evict, and the active model never is.
    """

    def __init__(self, max_models: int = 20) -> None:
        if max_models < 1:
            raise ValueError(f'max_models must be >= 1, got {max_models}')
        self.max_models = max_models
        self._models: OrderedDict[str, TrainedModel] = OrderedDict()
        self._pinned: set[str] = set()
        self.active_id = ''

    def __contains__(self, model_id: str) -> bool:
        return model_id in self._models

    def __len__(self) -> int:
        return len(self._models)

    def ids(self) -> list[str]:
        """Stored ids, least recently used first."""
        return list(self._models)

    def add(self, model: TrainedModel) -> list[str]:
        """Store (or replace) a model; returns the ids evicted to stay within max_models."""
        self._models[model.model_id] = model
        self._models.move_to_end(model.model_id)
        evicted = []
        while len(self._models) > self.max_models:
            keep = {self.active_id, model.model_id}
            victims = ([i for i in self._models if i not in keep and i not in self._pinned]
                       or [i for i in self._models if i not in keep])
            if not victims:
                break
            del self._models[victims[0]]
            self._pinned.discard(victims[0])
            evicted.append(victims[0])
        return evicted

    def get(self, model_id: str = '') -> TrainedModel:
        """The named model, or the active one for ''; KeyError with a message if there is none."""
        model_id = model_id or self.active_id
        if not model_id:
            raise KeyError('there is no active model yet; learn one or name a model_id')
        if model_id not in self._models:
            raise KeyError(f'unknown model id {model_id!r}; stored: {self.ids()}')
        self._models.move_to_end(model_id)
        return self._models[model_id]

    def set_active(self, model_id: str) -> None:
        if model_id not in self._models:
            raise KeyError(f'unknown model id {model_id!r}; stored: {self.ids()}')
        self.active_id = model_id
        self._pinned.add(model_id)
