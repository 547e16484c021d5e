"""View variations (no ROS): what two views of one object teach every class."""

import numpy as np
import pytest

from tli_common.features import FeatureSet
from tli_learning.learner import construct_data, construct_pairs, train_model
from tli_learning.variations import (VariationSettings, Variations, view_variations,
                                     with_variations)

# Two classes of one shape (three components) told apart by their colour (the last), and a
# third whose shape is near the look an odd view (a smear, say) gives: it moves the shape far
# and the colour a little.
CENTRES = {'a': np.array([0.0, 0.0, 0.0, 0.0]), 'b': np.array([0.0, 0.0, 0.0, 3.0]),
           'c': np.array([7.0, 7.0, 7.0, 1.5])}
ODD = np.array([10.0, 10.0, 10.0, -0.5])


def _views(rng, label, n, odd=False):
    return [CENTRES[label] + (ODD if odd else 0.0) + rng.normal(0.0, 0.3, 4) for _ in range(n)]


def _data(rng, odd_a=4):
    """'a' with `odd_a` odd labelled frames among 30 (a known class), 'c' (known) and 'b' with
    none (a category formed from normal views)."""
    rows = (_views(rng, 'a', 30 - odd_a) + _views(rng, 'a', odd_a, odd=True)
            + _views(rng, 'b', 30) + _views(rng, 'c', 30))
    sets = [FeatureSet(f'e{i}', i, {'f': r}, 'abc'[i // 30]) for i, r in enumerate(rows)]
    return construct_data(sets, ['f'])


def _pairs(rng, n):
    """Unlabelled pairs of either class: an odd first view, a usual second one, or two usual."""
    pairs = []
    for i in range(n):
        label = 'abc'[i % 3]
        first = _views(rng, label, 1, odd=i % 4 != 3)[0]
        second = _views(rng, label, 1)[0]
        pairs.append((FeatureSet(f'p{i}', 0, {'f': first}), FeatureSet(f'q{i}', 0, {'f': second})))
    return pairs


def test_a_class_without_odd_frames_learns_the_odd_look_from_pairs_of_any_class():
    rng = np.random.default_rng(0)
    data = _data(rng)
    views = construct_pairs(_pairs(rng, 12), data)
    odd_b = np.vstack(_views(rng, 'b', 40, odd=True))
    odd_a = np.vstack(_views(rng, 'a', 40, odd=True))
    usual = np.vstack(_views(rng, 'a', 20) + _views(rng, 'b', 20) + _views(rng, 'c', 20))
    truth = ['a'] * 20 + ['b'] * 20 + ['c'] * 20
    plain = train_model(data, 'random_forest', seed=1)
    varied = train_model(data, 'random_forest', seed=1, views=views)
    # without variations the only class with odd frames takes every odd view
    assert np.mean(np.array(plain.predict_matrix(odd_b)[0]) == 'b') < 0.2
    assert np.mean(np.array(varied.predict_matrix(odd_b)[0]) == 'b') > 0.9
    assert np.mean(np.array(varied.predict_matrix(odd_a)[0]) == 'a') > 0.9
    assert varied.predict_matrix(usual)[0] == truth == plain.predict_matrix(usual)[0]
    # 9 of the 12 pairs have an odd first view; the 3 usual pairs teach nothing
    assert varied.variations_.pairs == 12 and varied.variations_.odd == 9
    assert len(varied.variations_.shifts) == 9
    assert np.allclose(varied.variations_.shifts.mean(axis=0), ODD, atol=0.5)


def test_the_open_set_detector_and_the_validation_see_real_observations_only():
    rng = np.random.default_rng(1)
    data = _data(rng)
    views = construct_pairs(_pairs(rng, 12), data)
    plain = train_model(data, 'random_forest', seed=1, cv_folds=3)
    varied = train_model(data, 'random_forest', seed=1, cv_folds=3, views=views)
    probe = np.vstack(_views(rng, 'b', 10, odd=True) + _views(rng, 'a', 10))
    assert np.array_equal(plain.judge_matrix(probe).scores, varied.judge_matrix(probe).scores)
    assert plain.novelty_threshold_ == varied.novelty_threshold_
    assert plain.cv_accuracy_ == varied.cv_accuracy_
    assert plain.training_samples_ == varied.training_samples_ == len(data)
    # a different model, named apart, the same one again from the same inputs
    assert varied.model_id != plain.model_id
    assert train_model(data, 'random_forest', seed=1, views=views).model_id == varied.model_id


def test_only_pairs_with_exactly_one_odd_view_count_in_either_order():
    rng = np.random.default_rng(2)
    data = _data(rng, odd_a=0)
    usual = np.vstack(_views(rng, 'a', 3))
    odd = np.vstack(_views(rng, 'b', 3, odd=True))
    first = np.vstack([odd[0], usual[0], usual[1], odd[1]])
    second = np.vstack([usual[2], odd[2], usual[1] + 0.1, odd[1] + 0.1])
    found = view_variations(data.X, data.y, first, second)
    assert found.pairs == 4 and found.odd == 2
    assert np.allclose(found.shifts, [odd[0] - usual[2], odd[2] - usual[0]])


def test_the_limit_is_a_seeded_choice_and_copies_make_rows_for_every_class():
    rng = np.random.default_rng(3)
    data = _data(rng)
    first = np.vstack(_views(rng, 'a', 10, odd=True))
    second = np.vstack(_views(rng, 'a', 10))
    settings = VariationSettings(limit=4, copies=2)
    one = view_variations(data.X, data.y, first, second, settings, seed=5)
    assert one.odd == 10 and len(one.shifts) == 4
    assert np.array_equal(one.shifts, view_variations(data.X, data.y, first, second, settings,
                                                      seed=5).shifts)
    X, y = with_variations(data.X, data.y, one, settings, seed=5)
    assert len(X) == len(data) + 3 * 4 * 2
    assert sorted(y[len(data):].tolist()) == ['a'] * 8 + ['b'] * 8 + ['c'] * 8
    assert np.array_equal(X[:len(data)], data.X)
    empty = Variations(np.zeros((0, 4)), 3, 0)
    assert with_variations(data.X, data.y, empty)[0] is data.X


def test_bad_pairs_are_dropped_with_their_reason_and_bad_settings_refused():
    rng = np.random.default_rng(4)
    data = _data(rng)
    good = FeatureSet('g', 0, {'f': np.zeros(4)})
    pairs = [(good, FeatureSet('n', 0, {'f': np.array([np.nan, 0.0, 0.0, 0.0])})),
             (good, FeatureSet('w', 0, {'f': np.array([1.0, 2.0, 3.0])})),
             (good, FeatureSet('m', 0, {'other': np.array([1.0])})),
             (good, good),
             (good, FeatureSet('ok', 0, {'f': ODD}))]
    views = construct_pairs(pairs, data)
    assert views.ids == ['g/ok'] and views.first.shape == (1, 4)
    assert 'non-finite' in views.rejected['g/n'] and 'component' in views.rejected['g/w']
    assert 'missing' in views.rejected['g/m'] and 'one episode' in views.rejected['g/g']
    with pytest.raises(ValueError, match='as many first'):
        view_variations(data.X, data.y, np.zeros((2, 4)), np.zeros((1, 4)))
    with pytest.raises(ValueError, match='components'):
        view_variations(data.X, data.y, np.zeros((1, 3)), np.zeros((1, 3)))
    for bad in (dict(factor=0.0), dict(factor=float('nan')), dict(copies=0), dict(limit=-1)):
        with pytest.raises(ValueError):
            VariationSettings(**bad)
