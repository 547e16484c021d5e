"""Thinking core without ROS: Evaluate/IdentifyNeed, screening, splits, Verify, O_t, Phi_t."""

import numpy as np
import pytest
from tli_common.features import FeatureSet
from tli_thinking.objects import LearningObjectSet, ModelRecord
from tli_thinking.candidate_book import CandidateBook, random_expansion
from tli_thinking.reasoning import (COMPONENT_INPUTS, Evaluation, identify_need, make_splits,
                                    VerificationProtocol, screen_candidates, verify)


def _samples(n=80, seed=0):
    """Four classes; 'a' separates two pairs, 'b' separates all four, 'c' and 'd' are noise."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        k = i % 4
        feats = {
            'a': np.array([float(k // 2) + rng.normal(0, 0.2)]),
            'b': np.array([float(k) + rng.normal(0, 0.1), rng.normal(0, 1)]),
            'c': rng.normal(0, 1, 3),
            'd': np.array([rng.uniform()]),
        }
        out.append(FeatureSet(episode_id=f'e{i:03d}', stamp_ns=i, features=feats,
                              label=f'class{k}'))
    return out


def test_confused_classes_follow_the_confusion_mass():
    cm = np.array([[10, 8, 0, 0], [7, 11, 0, 0], [0, 0, 18, 0], [0, 0, 1, 17]])
    ev = Evaluation(accuracy=0.78, classes=('w', 'x', 'y', 'z'), confusion=cm, samples=72)
    assert ev.confused_classes(mass=0.8) == ('w', 'x')
    assert set(ev.confused_classes(mass=1.0)) == {'w', 'x', 'y', 'z'}
    perfect = Evaluation(1.0, ('w', 'x'), np.diag([5, 5]), 10)
    assert perfect.confused_classes() == ()


@pytest.mark.parametrize('acc,samples,cands,expected', [
    (0.5, 40, ['c'], COMPONENT_INPUTS),
    (0.95, 40, ['c'], None),        # sufficient
    (0.5, 5, ['c'], None),          # not enough evidence to judge
    (0.5, 40, [], None),            # nothing left to try
    (float('nan'), 40, ['c'], None),
])
def test_identify_need(acc, samples, cands, expected):
    ev = Evaluation(acc, ('p', 'q'), np.array([[5, 5], [5, 5]]), samples)
    need = identify_need(ev, ['a'], cands, sufficient_accuracy=0.9, min_samples=12)
    assert (need.component if need else None) == expected


def test_screening_ranks_the_informative_candidate_first_and_is_deterministic():
    samples = _samples()
    ranked = screen_candidates(samples, ['c', 'd', 'b'], (), seed=3)
    assert ranked[0][0] == 'b'
    assert ranked[0][1] > 2 * max(score for name, score in ranked[1:])
    assert ranked == screen_candidates(samples, ['c', 'd', 'b'], (), seed=3)


def test_screening_focuses_on_confused_classes():
    # 'a' separates the pairs {0,1} vs {2,3}; within the confused pair (0,1) it tells nothing.
    samples = _samples()
    focused = dict(screen_candidates(samples, ['a', 'b'], ('class0', 'class1'), seed=0))
    assert focused['b'] > focused['a']


def test_learned_preference_breaks_ties_but_does_not_override_evidence():
    samples = _samples()
    prefs = {'c': 1.0, 'b': 0.0}
    ranked = screen_candidates(samples, ['b', 'c'], (), 0, prefs, preference_weight=0.05)
    assert ranked[0][0] == 'b'


def test_splits_are_stratified_disjoint_and_deterministic():
    ids = [f'e{i}' for i in range(40)]
    labels = [f'k{i % 4}' for i in range(40)]
    splits = make_splits(ids, labels, repeats=5, holdout_fraction=0.25, seed=1)
    assert len(splits) == 5
    for train, check in splits:
        assert not set(train) & set(check)
        assert set(train) | set(check) == set(ids)
        assert sorted({labels[ids.index(e)] for e in check}) == ['k0', 'k1', 'k2', 'k3']
    assert splits == make_splits(ids, labels, 5, 0.25, 1)
    assert splits != make_splits(ids, labels, 5, 0.25, 2)
    with pytest.raises(ValueError):
        make_splits(ids, labels[:-1], 5, 0.25, 1)


def test_verify_accepts_a_consistent_gain_and_rejects_noise():
    p = VerificationProtocol(repeats=5, min_improvement=0.03, min_win_fraction=0.8,
                             confidence=0.95)
    good = verify([0.45, 0.5, 0.42, 0.48, 0.5], [0.95, 0.97, 0.9, 1.0, 0.96], p, 0.47, 0.95)
    assert good.accepted and good.lower_bound > 0.4
    noise = verify([0.45, 0.5, 0.42, 0.48, 0.5], [0.47, 0.48, 0.45, 0.47, 0.52], p, 0.47, 0.48)
    assert not noise.accepted and 'gain' in noise.reason
    lucky = verify([0.4, 0.4, 0.4, 0.4, 0.4], [0.9, 0.4, 0.4, 0.4, 0.41], p, 0.4, 0.6)
    assert not lucky.accepted  # one big win does not make a consistent gain
    no_holdout = verify([0.4] * 5, [0.9] * 5, p)
    assert not no_holdout.accepted and 'held-out' in no_holdout.reason
    fails_fresh = verify([0.4] * 5, [0.9] * 5, p, 0.5, 0.5)
    assert not fails_fresh.accepted and 'fresh' in fails_fresh.reason
    with pytest.raises(ValueError):
        verify([0.1, 0.2], [0.3], p)


def test_a_fresh_held_out_gain_must_be_no_chance():
    """Splits that share a small pool may all agree by luck; the fresh episodes decide: a gain
    of 2 episodes in 16 (both the candidate's) is no evidence, 5 of 5 is."""
    p = VerificationProtocol(repeats=5, holdout_confidence=0.9)
    splits = ([0.4, 0.4, 0.6, 0.4, 0.4], [0.6, 0.6, 0.8, 0.6, 0.6])
    chance = verify(*splits, p, 0.375, 0.5, holdout_disagreements=(2, 0))
    assert not chance.accepted and 'chance' in chance.reason and 'p 0.250' in chance.reason
    mixed = verify(*splits, p, 0.375, 0.625, holdout_disagreements=(6, 2))
    assert not mixed.accepted       # p 0.145
    clear = verify(*splits, p, 0.375, 0.688, holdout_disagreements=(5, 0))
    assert clear.accepted, clear.reason
    # the sign test can be switched off, and is not asked without the disagreements
    assert verify(*splits, VerificationProtocol(repeats=5, holdout_confidence=0.0), 0.375, 0.5,
                  holdout_disagreements=(2, 0)).accepted
    assert verify(*splits, p, 0.375, 0.5).accepted
    with pytest.raises(ValueError):
        verify(*splits, p, 0.375, 0.5, holdout_disagreements=(-1, 0))


def test_the_sign_tests_level_is_shared_among_the_looks():
    """A check that may look three times at growing fresh sets tests each look at a third of
    the level: 5 of 5 won (p 0.031) is enough for one look at 0.05, not for one of three, where
    6 of 6 (p 0.016) is; the undecided verdict lets the caller look again."""
    splits = ([0.4, 0.4, 0.6, 0.4, 0.4], [0.6, 0.6, 0.8, 0.6, 0.6])
    one = VerificationProtocol(repeats=5, holdout_confidence=0.95, holdout_extensions=0)
    three = VerificationProtocol(repeats=5, holdout_confidence=0.95, holdout_extensions=2)
    assert one.holdout_alpha == pytest.approx(0.05)
    assert three.holdout_alpha == pytest.approx(0.05 / 3)
    assert verify(*splits, one, 0.375, 0.688, holdout_disagreements=(5, 0)).accepted
    undecided = verify(*splits, three, 0.375, 0.688, holdout_disagreements=(5, 0))
    assert not undecided.accepted and undecided.holdout_undecided
    assert 'p 0.031 > 0.017' in undecided.reason
    assert verify(*splits, three, 0.375, 0.75, holdout_disagreements=(6, 0)).accepted
    # a chance gain of a useless candidate: over many draws of 16 fresh episodes the whole
    # sequential check (up to three looks at 16, 32, 48) accepts it at most 5 % of the time
    rng = np.random.default_rng(3)
    accepted = 0
    for _ in range(2000):
        won = lost = 0
        for _look in range(3):
            flips = rng.random(16) < 0.25          # a quarter of the episodes disagree
            sides = rng.random(16) < 0.5           # either model by chance
            won += int(np.sum(flips & sides))
            lost += int(np.sum(flips & ~sides))
            v = verify(*splits, three, 0.5, 0.5 + 0.1, holdout_disagreements=(won, lost))
            if not v.holdout_undecided:
                accepted += v.accepted
                break
    assert accepted / 2000 <= 0.05


def test_learning_objects_revisions():
    o = LearningObjectSet(input_features=('a',)).with_offered({'a', 'b', 'c'})
    assert o.revision == 0 and o.candidate_features == ('b', 'c')
    o2 = o.with_inputs(('a', 'b'), 'cand-1')
    assert o2.revision == 1 and o2.candidate_features == ('c',) and o.input_features == ('a',)
    m = ModelRecord(model_id='m1', input_features=('a', 'b'), classes=('p', 'q'))
    o3 = o2.with_model(m, 0.9)
    assert o3.revision == 2 and o3.outputs == ('p', 'q')
    assert o3.relations[0].inputs == ('a', 'b') and o3.relations[0].reliability == 0.9


def test_candidate_book():
    book = CandidateBook(regrowth=2.0)
    book.reject('y', 40)
    assert book.eligible(['x', 'y'], 60) == ['x']
    assert book.eligible(['x', 'y'], 80) == ['x', 'y']  # enough new evidence: try again
    book.accept('y')
    assert book.eligible(['y'], 41) == ['y']


def test_random_expansion_is_seeded_and_in_range():
    cands = ['w', 'x', 'y', 'z']
    picks = [random_expansion(cands, np.random.default_rng(s)) for s in range(200)]
    sizes = [len(p) for p in picks]
    assert min(sizes) == 1 and max(sizes) == 4
    assert all(set(p) <= set(cands) for p in picks)
    assert picks[:5] == [random_expansion(cands, np.random.default_rng(s)) for s in range(5)]
    assert random_expansion([], np.random.default_rng(0)) == []


def test_an_outdated_model_is_a_need_only_when_its_errors_are_significant():
    from tli_thinking.reasoning import COMPONENT_MODEL, identify_outdated_model
    # 8 wrong of 40 (accuracy 0.8 against 0.9): p = 0.042 < 0.05
    need = identify_outdated_model([True] * 32 + [False] * 8, 0.9, 0.05, 'm1')
    assert need.component == COMPONENT_MODEL and need.kind == 'outdated_model'
    assert need.score == pytest.approx(0.8) and need.threshold == 0.9
    assert 'm1' in need.description and '32 of the 40' in need.description
    # 7 wrong of 40 (0.825) could be bad luck of a model at 0.9; so could one error in a row
    assert identify_outdated_model([True] * 33 + [False] * 7, 0.9, 0.05, 'm1') is None
    assert identify_outdated_model([False], 0.9, 0.05, 'm1') is None
    # a stricter test asks for more
    assert identify_outdated_model([True] * 32 + [False] * 8, 0.9, 0.01, 'm1') is None
    # nothing judged: no need; where every answer must be right, one error is one
    assert identify_outdated_model([], 0.9, 0.05, 'm1') is None
    assert identify_outdated_model([True] * 39 + [False], 1.0, 0.05, 'm1') is not None


def test_the_accuracy_watch_judges_only_what_m_t_was_not_trained_on():
    from tli_thinking.reasoning import AccuracyWatch
    watch = AccuracyWatch()
    watch.adopt('m1', 4, ['a', 'b'], total=2)          # a, b: its training data
    assert not watch.due(5)                             # 3 new labels cannot fill 4
    assert watch.due(6)
    assert watch.take(['a', 'b', 'c', 'd', 'e', 'f'], 6) == ['c', 'd', 'e', 'f']
    watch.record([True, True, True, True])
    assert watch.need(0.9, 0.05) is None
    assert not watch.due(6) and watch.due(7)            # full: every quarter window (>= 1)
    assert watch.take(['a', 'c', 'g'], 7) == ['g']      # nothing is judged twice
    watch.record([False, False, False, False])          # the window keeps the latest 4
    need = watch.need(0.9, 0.05)
    assert need is not None and need.score == 0.0 and 'm1' in need.description
    watch.adopt('m2', 4, ['a', 'b', 'c', 'd', 'e', 'f', 'g'], total=7)   # a new M_t
    assert watch.need(0.9, 0.05) is None and watch.take(['g', 'h'], 8) == ['h']
