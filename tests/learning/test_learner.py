"""Core tests of ConstructData, the estimators, cross-validation and the model store (no rclpy)."""

import copy
import math
import pickle

import numpy as np
import pytest

from tli_common.features import FeatureSet
from tli_learning.learner import (construct_data, cross_validate, make_estimator, MODEL_TYPES,
                                  ModelStore, predict_proba, train_model)

NAMES = ['f0', 'f1']


def _sets(n: int, separable: bool = True, seed: int = 0, classes: str = 'ab',
          prefix: str = 'e') -> list[FeatureSet]:
    """Feature sets whose f0 separates the classes (or not), with a 2-component noise f1."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        k = i % len(classes)
        centre = 4.0 * k if separable else 0.0
        out.append(FeatureSet(f'{prefix}{i}', i, {
            'f0': np.array([rng.normal(centre, 1.0)]),
            'f1': rng.normal(0.0, 1.0, 2)}, classes[k]))
    return out


def _with(fs: FeatureSet, **changes) -> FeatureSet:
    features = dict(fs.features)
    label = changes.pop('label', fs.label)
    for name, value in changes.items():
        if value is None:
            features.pop(name)
        else:
            features[name] = np.asarray(value, float)
    return FeatureSet(fs.episode_id, fs.stamp_ns, features, label)


# --- construct_data ------------------------------------------------------------------------------

def test_construct_data_orders_columns_by_feature_names():
    sets = _sets(4)
    data = construct_data(sets, ['f1', 'f0'])
    assert data.X.shape == (4, 3)
    np.testing.assert_array_equal(data.X[0], np.concatenate([sets[0].features['f1'],
                                                             sets[0].features['f0']]))
    assert data.y.tolist() == ['a', 'b', 'a', 'b']
    assert data.episode_ids == ['e0', 'e1', 'e2', 'e3']
    assert data.rejected == {}
    assert data.sizes == {'f1': 2, 'f0': 1}


def test_construct_data_drops_each_kind_of_bad_sample_with_a_reason():
    good = _sets(6)
    bad = [
        _with(_sets(1, prefix='missing')[0], f0=None),
        _with(_sets(1, prefix='nan')[0], f0=[math.nan]),
        _with(_sets(1, prefix='inf')[0], f1=[0.0, math.inf]),
        _with(_sets(1, prefix='count')[0], f1=[0.0, 1.0, 2.0]),
        _with(_sets(1, prefix='nolabel')[0], label=''),
        good[0],                                   # the same episode again
    ]
    data = construct_data(good + bad, NAMES)
    assert data.episode_ids == [fs.episode_id for fs in good]
    assert set(data.rejected) == {'missing0', 'nan0', 'inf0', 'count0', 'nolabel0', 'e0'}
    assert 'missing' in data.rejected['missing0'] and 'f0' in data.rejected['missing0']
    assert 'non-finite' in data.rejected['nan0']
    assert 'non-finite' in data.rejected['inf0']
    assert 'component' in data.rejected['count0']
    assert data.rejected['nolabel0'] == 'no label'
    assert 'more than once' in data.rejected['e0']


def test_construct_data_without_labels_and_with_given_sizes():
    sets = [_with(fs, label='') for fs in _sets(3)]
    data = construct_data(sets, NAMES, require_label=False, sizes={'f0': 1, 'f1': 3})
    assert len(data) == 0 and set(data.rejected) == {'e0', 'e1', 'e2'}
    assert construct_data(sets, NAMES, require_label=False).X.shape == (3, 3)


@pytest.mark.parametrize('names', [[], ['f0', 'f0'], ['']])
def test_construct_data_refuses_bad_feature_names(names):
    with pytest.raises(ValueError):
        construct_data(_sets(2), names)


# --- estimators ----------------------------------------------------------------------------------

def test_unknown_model_type_lists_the_known_ones():
    with pytest.raises(ValueError, match='random_forest'):
        make_estimator('no_such_model')


def test_unknown_hyperparameter_is_refused_and_foreign_ones_ignored():
    with pytest.raises(ValueError, match='no_such'):
        make_estimator('random_forest', no_such=1)
    assert make_estimator('knn', n_estimators=10).named_steps['model'].n_neighbors == 5
    assert make_estimator('random_forest', n_estimators=7).named_steps['model'].n_estimators == 7


@pytest.mark.parametrize('model_type', MODEL_TYPES)
def test_model_conformance(model_type):
    """Inputs not mutated, pickle/copy round trip, same seed -> same model and predictions."""
    train, probe = _sets(40, seed=1), _sets(10, seed=2, prefix='p')
    data = construct_data(train, NAMES)
    X_before, y_before = data.X.copy(), data.y.copy()
    probe_before = [{k: v.copy() for k, v in fs.features.items()} for fs in probe]

    model = train_model(data, model_type, seed=3, prefix='cand', cv_folds=3, n_estimators=20)
    labels, confidences = model.predict(probe)

    np.testing.assert_array_equal(data.X, X_before)
    np.testing.assert_array_equal(data.y, y_before)
    for fs, before in zip(probe, probe_before, strict=True):
        for name, values in before.items():
            np.testing.assert_array_equal(fs.features[name], values)
    assert model.classes_ == ['a', 'b']
    assert model.training_samples_ == 40
    assert model.model_id.startswith('cand-')
    assert len(labels) == 10 and set(labels) <= {'a', 'b'}
    assert np.all((confidences >= 0.5) & (confidences <= 1.0))
    assert np.mean(np.array(labels) == np.array([fs.label for fs in probe])) >= 0.8

    for clone in (pickle.loads(pickle.dumps(model)), copy.deepcopy(model)):
        again_labels, again_conf = clone.predict(probe)
        assert again_labels == labels
        np.testing.assert_allclose(again_conf, confidences)

    twin = train_model(construct_data(train, NAMES), model_type, seed=3, prefix='cand',
                       cv_folds=3, n_estimators=20)
    assert twin.model_id == model.model_id
    assert twin.predict(probe)[0] == labels
    np.testing.assert_allclose(twin.predict(probe)[1], confidences)
    assert twin.cv_accuracy_ == model.cv_accuracy_


@pytest.mark.parametrize('model_type', MODEL_TYPES)
def test_one_class_training_set_predicts_that_class(model_type):
    data = construct_data(_sets(5, classes='a'), NAMES)
    model = train_model(data, model_type, seed=0, cv_folds=3)
    labels, confidences = model.predict(_sets(3, seed=5))
    assert labels == ['a', 'a', 'a']
    np.testing.assert_allclose(confidences, 1.0)
    assert model.classes_ == ['a'] and math.isnan(model.cv_accuracy_)


@pytest.mark.parametrize('model_type', MODEL_TYPES)
def test_tiny_training_sets_work(model_type):
    """Two samples, or a class with a single sample, must not crash any model type."""
    for sets in (_sets(2), _sets(3)):
        model = train_model(construct_data(sets, NAMES), model_type, seed=0, cv_folds=5)
        labels, _ = model.predict(sets)
        assert len(labels) == len(sets)


def test_predict_rejects_missing_and_invalid_features():
    model = train_model(construct_data(_sets(10), NAMES), 'logistic')
    probe = _sets(1, prefix='p')[0]
    with pytest.raises(ValueError, match='f0'):
        model.predict([_with(probe, f0=None)])
    with pytest.raises(ValueError, match='non-finite'):
        model.predict([_with(probe, f1=[math.nan, 0.0])])
    with pytest.raises(ValueError, match='component'):
        model.predict([_with(probe, f1=[0.0])])
    assert model.predict([]) == ([], pytest.approx(np.zeros(0)))


def test_model_id_depends_on_data_features_and_seed():
    data = construct_data(_sets(10), NAMES)
    ids = {train_model(data, 'knn', seed=0).model_id,
           train_model(data, 'knn', seed=1).model_id,
           train_model(construct_data(_sets(10), ['f0']), 'knn', seed=0).model_id,
           train_model(construct_data(_sets(12), NAMES), 'knn', seed=0).model_id}
    assert len(ids) == 4
    assert train_model(data, 'knn', model_id='given').model_id == 'given'


# --- cross-validation ----------------------------------------------------------------------------

def test_cross_validation_separable_vs_random():
    separable = cross_validate(construct_data(_sets(60), NAMES), folds=5, seed=0,
                               n_estimators=30)
    assert separable.accuracy > 0.9
    assert separable.folds == 5 and separable.classes == ['a', 'b']
    assert separable.confusion.shape == (2, 2) and separable.confusion.sum() == 60

    chance = [cross_validate(construct_data(_sets(60, separable=False, seed=s), NAMES), folds=5,
                             seed=s, n_estimators=30).accuracy for s in range(4)]
    assert 0.25 < float(np.mean(chance)) < 0.75


def test_cross_validation_reduces_folds_and_reports_nan_when_impossible():
    sets = _sets(12)[:7]                           # 4 x 'a', 3 x 'b'
    assert cross_validate(construct_data(sets, NAMES), folds=10, seed=0).folds == 3
    one_each = construct_data(_sets(3), NAMES)     # 'b' has a single sample
    result = cross_validate(one_each, folds=5, seed=0)
    assert math.isnan(result.accuracy) and result.folds == 0
    assert math.isnan(cross_validate(construct_data(_sets(4, classes='a'), NAMES), 3).accuracy)


# --- model store ---------------------------------------------------------------------------------

def test_model_store_is_a_bounded_lru_that_keeps_the_active_model():
    data = construct_data(_sets(6), NAMES)
    models = [train_model(data, 'knn', seed=s) for s in range(5)]
    ids = [m.model_id for m in models]
    store = ModelStore(max_models=2)
    store.add(models[0])
    store.set_active(ids[0])
    store.add(models[1])
    assert store.add(models[2]) == [ids[1]]          # the active one survives
    store.get(ids[2])
    assert store.add(models[3]) == [ids[2]]
    assert store.get().model_id == ids[0]
    with pytest.raises(KeyError, match='unknown model id'):
        store.get('nope')
    with pytest.raises(KeyError, match='no active model'):
        ModelStore().get()
    with pytest.raises(ValueError):
        ModelStore(max_models=0)


def test_model_store_keeps_formerly_active_models_longer():
    data = construct_data(_sets(6), NAMES)
    models = [train_model(data, 'knn', seed=s) for s in range(6)]
    ids = [m.model_id for m in models]
    store = ModelStore(max_models=3)
    for model in models[:2]:
        store.add(model)
        store.set_active(model.model_id)              # ids[0] was active, ids[1] is
    store.add(models[2])
    assert store.add(models[3]) == [ids[2]]           # unpinned ones go first
    assert store.add(models[4]) == [ids[3]]
    store.set_active(ids[4])                          # now three pinned models
    assert store.add(models[5]) == [ids[0]]           # then the least recently used pinned one
    assert store.ids() == [ids[1], ids[4], ids[5]]


@pytest.mark.parametrize('model_type', ['random_forest', 'extra_trees'])
@pytest.mark.parametrize('classes', [2, 5])
def test_the_forest_fast_path_is_scikit_learns_predict_proba_bit_for_bit(model_type, classes):
    """predict_proba's shortcut for scaled forests gives exactly scikit-learn's answer, for one
    row and many, and leaves what it does not cover (NaN rows, other models) to scikit-learn."""
    rng = np.random.default_rng(classes)
    X = rng.normal(size=(150, 7)) * rng.uniform(0.1, 50, 7) + rng.normal(size=7)
    X[:, 3] = 2.5                                    # a constant column: scale_ 1
    y = np.array([f'c{k}' for k in rng.integers(0, classes, 150)])
    estimator = make_estimator(model_type, seed=3, n_estimators=30).fit(X, y)
    for rows in (X[:1], rng.normal(size=(1, 7)) * 40, rng.normal(size=(64, 7)) * 10, X):
        assert np.array_equal(predict_proba(estimator, rows), estimator.predict_proba(rows))
    with_nan = X[:4].copy()
    with_nan[1, 2] = np.nan
    assert np.array_equal(predict_proba(estimator, with_nan), estimator.predict_proba(with_nan))
    knn = make_estimator('knn').fit(X, y)
    assert np.array_equal(predict_proba(knn, X[:5]), knn.predict_proba(X[:5]))
