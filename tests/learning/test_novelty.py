"""The open-set criterion and model selection of the learning core (no ROS)."""

import numpy as np
import pytest
from scipy import stats
from sklearn.datasets import make_circles

from tli_learning.learner import (construct_data, MODEL_TYPES, select_model_type, train_model)
from tli_learning.novelty import ClassNovelty
from tli_common.features import FeatureSet


def blobs(rng, centres, n, spread=1.0):
    X = np.vstack([rng.normal(c, spread, size=(n, len(c))) for c in centres])
    y = np.repeat([f'k{i}' for i in range(len(centres))], n)
    return X, y


CENTRES = [np.zeros(6), np.r_[8.0, np.zeros(5)], np.r_[0.0, 8.0, np.zeros(4)]]
# The blobs below are Gaussian, so the calibration alone (margin 1) must hold on them; the
# default margin is for rendered worlds, whose known views have heavier tails.
EXACT = {'margin': 1.0}


def test_unknown_blob_is_unexplained_and_known_data_is_explained():
    rng = np.random.default_rng(0)
    X, y = blobs(rng, CENTRES, 15)
    detector = ClassNovelty(seed=0, **EXACT).fit(X, y)
    fresh, _ = blobs(rng, CENTRES, 200)
    novel = rng.normal(np.r_[0.0, 0.0, 8.0, 0.0, 0.0, 0.0], 1.0, size=(200, 6))
    known_alarm = 1.0 - detector.judge(fresh).explained.mean()
    detected = 1.0 - detector.judge(novel).explained.mean()
    assert detected >= 0.99
    assert known_alarm <= 0.05
    assert detector.judge(novel[:3]).nearest[0] in {'k0', 'k1', 'k2'}


def test_threshold_comes_from_out_of_fold_scores():
    rng = np.random.default_rng(1)
    X, y = blobs(rng, CENTRES, 20)
    loose = ClassNovelty(quantile=0.999, margin=1.5).fit(X, y)
    tight = ClassNovelty(quantile=0.6, margin=1.0).fit(X, y)
    assert tight.threshold_ < loose.threshold_
    # Out-of-fold scores are larger than in-sample ones: the calibration is not optimistic.
    assert np.median(loose.oof_scores_) > np.median(loose.score(X))
    chi = np.sqrt(stats.chi2.ppf(0.999, 6) / stats.chi2.ppf(0.5, 6))
    assert loose.threshold_ == pytest.approx(1.5 * np.median(loose.oof_scores_) * chi)
    # equal blobs: every class's scale is about the pooled one
    assert np.allclose(loose.class_scales_, 1.0, atol=0.25)


def test_a_wide_class_keeps_its_own_scale_when_a_tight_class_joins():
    """One class varies three times as much as the others (a pose-dependent look): with its own
    scale its fresh members stay explained, and a tight class added later (a new category)
    does not make the wide one's threshold tighter; a kind as far from the classes as they
    are from each other is still unknown."""
    rng = np.random.default_rng(5)
    centres = [np.zeros(6), np.r_[12.0, np.zeros(5)], np.r_[0.0, 12.0, np.zeros(4)]]
    spreads = (1.0, 3.0, 1.0)
    def draw(n, which=range(3)):
        X = np.vstack([rng.normal(centres[i], spreads[i], size=(n, 6)) for i in which])
        return X, np.repeat([f'k{i}' for i in which], n)
    X, y = draw(20)
    tight = np.r_[0.0, 0.0, 12.0, 0.0, 0.0, 0.0]
    Xt = np.vstack([X, rng.normal(tight, 0.3, size=(20, 6))])
    yt = np.r_[y, ['k3'] * 20]
    before = ClassNovelty(seed=0, **EXACT).fit(X, y)
    after = ClassNovelty(seed=0, **EXACT).fit(Xt, yt)
    assert before.class_scales_[1] > 2.0 * before.class_scales_[0]
    wide, _ = draw(300, which=[1])
    for detector in (before, after):
        assert np.mean(~detector.judge(wide).explained) <= 0.03
    novel = rng.normal(np.r_[-12.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0, size=(200, 6))
    assert np.mean(~after.judge(novel).explained) >= 0.99
    # one pooled scale (novelty_class_scales false): the wide class's members are called
    # unknown, more so once the tight class has joined
    pooled = [ClassNovelty(seed=0, class_scales=False, **EXACT).fit(*data)
              for data in ((X, y), (Xt, yt))]
    assert all(np.all(p.class_scales_ == 1.0) for p in pooled)
    alarms = [np.mean(~p.judge(wide).explained) for p in pooled]
    assert 0.5 <= alarms[0] < alarms[1]
    # without data for folds every class keeps scale 1
    assert np.all(ClassNovelty().fit(X[[0, 20, 40]], y[[0, 20, 40]]).class_scales_ == 1.0)


@pytest.mark.parametrize('look_min', [0, 2])
def test_mislabelled_looking_outliers_do_not_inflate_the_statistics(look_min):
    rng = np.random.default_rng(7)
    X, y = blobs(rng, CENTRES, 20, spread=0.3)
    glitched = X.copy()
    glitched[::10] += rng.normal(0.0, 6.0, size=glitched[::10].shape)  # 10 % sensor glitches
    clean = ClassNovelty(look_min=look_min, **EXACT).fit(X, y)
    robust = ClassNovelty(look_min=look_min, **EXACT).fit(glitched, y)
    novel = rng.normal(np.r_[2.0, 2.0, 0.0, 0.0, 0.0, 0.0], 0.3, size=(100, 6))
    assert np.mean(~robust.judge(novel).explained) >= 0.99
    assert robust.threshold_ < 1.5 * clean.threshold_
    # scattered glitches are no look of their class
    assert len(robust.owner_) == len(CENTRES)


@pytest.mark.parametrize('seed', range(4))
def test_a_class_seen_in_two_looks_explains_both(seed):
    """Three of a class's 20 members are another look of it, far from the rest (a capsule
    standing among lying ones): as glitches they are left out of the statistics and that
    look's fresh members are unknown; as a look of their own they are explained, and a kind
    as far from every class is still unknown."""
    rng = np.random.default_rng(seed)
    X, y = blobs(rng, CENTRES, 20)
    standing = np.r_[0.0, 0.0, 0.0, 12.0, 0.0, 0.0]
    X[:3] = rng.normal(standing, 1.0, size=(3, 6))          # k0's members 0-2
    one = ClassNovelty(seed=0, **EXACT).fit(X, y)
    two = ClassNovelty(seed=0, look_min=2, **EXACT).fit(X, y)
    assert len(one.owner_) == 3 and sorted(two.owner_.tolist()) == [0, 0, 1, 2]
    fresh = rng.normal(standing, 1.0, size=(200, 6))
    assert np.mean(~one.judge(fresh).explained) >= 0.9
    assert np.mean(~two.judge(fresh).explained) <= 0.05
    assert set(two.judge(fresh).nearest) == {'k0'}
    others, _ = blobs(rng, CENTRES, 100)
    assert np.mean(~two.judge(others).explained) <= 0.05
    novel = rng.normal(np.r_[0.0, 0.0, 0.0, 0.0, 12.0, 0.0], 1.0, size=(200, 6))
    assert np.mean(~two.judge(novel).explained) >= 0.99


@pytest.mark.parametrize('kwargs', [{'quantile': 0.2}, {'quantile': 1.0}, {'margin': 0.5},
                                    {'look_min': 1}, {'look_min': -2}])
def test_bad_parameters_are_refused(kwargs):
    with pytest.raises(ValueError):
        ClassNovelty(**kwargs)


def test_bad_data_is_refused():
    with pytest.raises(ValueError, match='non-empty'):
        ClassNovelty().fit(np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(ValueError, match='one label per row'):
        ClassNovelty().fit(np.zeros((4, 3)), np.array(['a', 'b']))


def _sets(X, y, prefix='e'):
    return [FeatureSet(f'{prefix}{i}', i, {'f': row}, str(label))
            for i, (row, label) in enumerate(zip(X, y))]


def test_trained_model_reports_open_set_judgement():
    rng = np.random.default_rng(2)
    X, y = blobs(rng, CENTRES, 15)
    model = train_model(construct_data(_sets(X, y), ['f']), seed=0, novelty=EXACT)
    novel = rng.normal(np.r_[0.0, 0.0, 8.0, 0.0, 0.0, 0.0], 1.0, size=(5, 6))
    labels, confidences, judged = model.predict_open(_sets(novel, ['?'] * 5, 'n'))
    assert len(labels) == 5 and set(labels) <= {'k0', 'k1', 'k2'}  # closed set forces a class
    assert not judged.explained.any()
    assert model.novelty_threshold_ == pytest.approx(judged.threshold)


def test_model_selection_picks_the_type_that_validates_best():
    X, y = make_circles(n_samples=120, noise=0.05, factor=0.4, random_state=0)
    data = construct_data(_sets(X, np.where(y == 1, 'inner', 'outer')), ['f'])
    best, scores = select_model_type(data, 5, seed=0, model_types=('logistic', 'knn'))
    assert best == 'knn'
    assert scores['knn'] > 0.95 > 0.7 > scores['logistic']
    best_all, all_scores = select_model_type(data, 5, seed=0)
    assert set(all_scores) == set(MODEL_TYPES)
    assert all_scores[best_all] == max(all_scores.values())


def test_model_selection_without_validation_keeps_the_first_type():
    data = construct_data(_sets(np.arange(8.0).reshape(4, 2), ['a', 'a', 'a', 'b']), ['f'])
    best, scores = select_model_type(data, 5, model_types=('knn', 'logistic'))
    assert best == 'knn' and all(np.isnan(v) for v in scores.values())
    with pytest.raises(ValueError, match='no model types'):
        select_model_type(data, 5, model_types=())


def test_standardize_is_the_scalers_transform_bit_for_bit():
    from sklearn.preprocessing import StandardScaler

    from tli_learning.novelty import standardize

    rng = np.random.default_rng(4)
    X = rng.normal(size=(80, 6)) * rng.uniform(0.01, 100, 6) + rng.normal(size=6) * 10
    X[:, 2] = 7.0                                      # constant: scale_ 1
    scaler = StandardScaler().fit(X)
    for rows in (X, X[:1], rng.normal(size=(5, 6)) * 1e3):
        assert np.array_equal(standardize(scaler, rows), scaler.transform(rows))
    odd = X[:3].copy()
    odd[1, 4] = np.nan
    assert np.array_equal(standardize(scaler, odd), scaler.transform(odd), equal_nan=True)
    rows = X[:4].copy()
    standardize(scaler, rows)
    assert np.array_equal(rows, X[:4])                # the input is left alone
