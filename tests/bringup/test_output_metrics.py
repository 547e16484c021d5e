"""The metrics of experiment 2, computed on cases whose answer is known."""

import dataclasses
from types import SimpleNamespace

import pytest
from tli_bringup.experiments.output_adaptation import (forgetting, hard_forgetting,
                                                       match_categories, round_metrics)
from tli_sim.scenario import load_scenario

TRUTH = ['a'] * 10 + ['b'] * 10 + ['new'] * 10


def test_forgetting_is_the_lost_accuracy_on_old_categories():
    truth = ['a'] * 10 + ['b'] * 10
    before = list(truth)
    after = ['a'] * 10 + ['b'] * 7 + ['x'] * 3        # three old episodes now go elsewhere
    assert forgetting(before, after, truth) == pytest.approx(0.15)
    assert forgetting(after, before, truth) == 0.0    # getting better is no negative loss
    assert forgetting([], [], []) == 0.0


def test_a_created_category_matches_only_when_it_captures_the_new_one_cleanly():
    good = ['a'] * 10 + ['b'] * 10 + ['c4'] * 10
    assert match_categories(['c4'], good, TRUTH, ['new']) == {'new': 'c4'}
    split = ['a'] * 10 + ['b'] * 10 + ['c4'] * 5 + ['c5'] * 5
    assert match_categories(['c4', 'c5'], split, TRUTH, ['new']) == {}
    greedy = ['a'] * 5 + ['c4'] * 5 + ['b'] * 10 + ['c4'] * 10   # it swallowed old episodes too
    assert match_categories(['c4'], greedy, TRUTH, ['new']) == {}


def test_round_metrics_of_a_perfect_update():
    initial = ['a'] * 10 + ['b'] * 10 + ['a'] * 10            # closed set: new goes to 'a'
    explained = [True] * 20 + [False] * 10
    final = ['a'] * 10 + ['b'] * 10 + ['c4'] * 10
    m = round_metrics(['c4'], ['new'], TRUTH, initial, explained, final)
    assert m['unknown_detection_rate'] == 1.0 and m['known_false_alarm_rate'] == 0.0
    assert m['new_category_formation_accuracy'] == 1.0
    assert m['false_category_creation_rate'] == 0.0
    assert m['model_update_success_rate'] == 1.0 and m['forgetting_rate'] == 0.0


def test_round_metrics_count_false_categories_and_forgetting():
    initial = ['a'] * 10 + ['b'] * 10 + ['a'] * 10
    explained = [True] * 19 + [False] + [True] * 5 + [False] * 5
    final = ['a'] * 10 + ['b'] * 6 + ['c5'] * 4 + ['c4'] * 10  # c5 took old 'b' episodes
    m = round_metrics(['c4', 'c5'], ['new'], TRUTH, initial, explained, final)
    assert m['unknown_detection_rate'] == pytest.approx(0.5)
    assert m['known_false_alarm_rate'] == pytest.approx(0.05)
    assert m['new_category_formation_accuracy'] == 1.0
    assert m['false_category_creation_rate'] == 1.0 and m['false_categories'] == 1
    assert m['forgetting_rate'] == pytest.approx(0.2)
    assert m['model_update_success_rate'] == 0.0          # formed, but it forgot too much


def test_closed_set_round_has_no_detection_and_no_update():
    initial = ['a'] * 10 + ['b'] * 10 + ['a'] * 10
    m = round_metrics([], ['new'], TRUTH, initial, [True] * 30, initial)
    assert m['unknown_detection_rate'] == 0.0
    assert m['new_category_formation_accuracy'] == 0.0
    assert m['model_update_success_rate'] == 0.0 and m['forgetting_rate'] == 0.0


def test_open_set_quality_of_scores_whose_answer_is_known():
    from tli_bringup.experiments.output_adaptation import open_set_quality
    known = [0.1, 0.2, 0.3, 0.4]
    # perfectly separated: AUROC 1, no false alarm at 99 % detection
    assert open_set_quality(known + [0.8, 0.9], [False] * 4 + [True] * 2) == (1.0, 0.0)
    # one unknown scores below two known ones: catching it flags those two (half the known)
    auroc, false_alarm = open_set_quality(known + [0.25, 0.9], [False] * 4 + [True] * 2)
    assert auroc == pytest.approx(0.75) and false_alarm == pytest.approx(0.5)
    # nothing to tell apart, or no scores (closed set): not a number
    for scores, unknown in ((known, [False] * 4), (known, [True] * 4),
                            ([float('nan')] * 2, [False, True])):
        assert all(x != x for x in open_set_quality(scores, unknown))


def test_false_unknowns_are_counted_apart_from_glitched_frames():
    from tli_bringup.experiments.output_adaptation import split_false_alarms
    # covered: 4 normal (1 called unexplained), 2 glitched (both); the uncovered one is ignored
    explained = [True, False, True, True, False, False, False]
    known = [True, True, True, True, True, True, False]
    glitched = [False, False, False, False, True, True, False]
    assert split_false_alarms(explained, known, glitched, 'final') == {
        'false_unknown_final': 0.25, 'glitch_unexplained_final': 1.0}
    # no glitched covered episode: its share is not a number, not a perfect 0
    split = split_false_alarms(explained[:4], known[:4], glitched[:4], 'initial')
    assert split['false_unknown_initial'] == 0.25
    assert split['glitch_unexplained_initial'] != split['glitch_unexplained_initial']


class _Driver:
    """What hard_forgetting asks of a driver: presented episodes and two models' answers."""

    def __init__(self, wrong_after: set[str]):
        self.asked: list[tuple[str, str, int]] = []
        self.objects: dict[str, str] = {}
        self.wrong_after = wrong_after

    def present(self, count, labelled, object_name='', anomaly=''):
        assert not labelled
        self.asked.append((object_name, anomaly, count))
        ids = [f'{object_name}-{anomaly}-{k}' for k in range(count)]
        self.objects.update({e: object_name for e in ids})
        return ids

    def truth(self, ids):
        return [self.objects[e] for e in ids]

    def recognize(self, ids, model_id):
        return ['x' if model_id == 'final' and e.split('-')[1] in self.wrong_after
                else self.objects[e] for e in ids]


def _world(probability, **ranges):
    world = load_scenario('output_adaptation_anomalies')
    anomalies = dataclasses.replace(world.world.anomalies, probability=probability, **ranges)
    return dataclasses.replace(world, world=dataclasses.replace(world.world,
                                                                anomalies=anomalies))


def test_forgetting_measured_harder_shares_the_test_among_the_worlds_anomaly_kinds():
    model = SimpleNamespace
    initial = model(model=model(model_id='initial'))
    final = model(model=model(model_id='final'))
    driver = _Driver(wrong_after={'occlusion'})
    got = hard_forgetting(driver, _world(0.16), ['apple', 'cup'], 15, initial, final)
    # four kinds: 4 episodes of each per object (15 shared, rounded up), every kind asked for
    assert driver.asked == [(name, kind, 4) for name in ('apple', 'cup') for kind in
                            ('colour_cast', 'occlusion', 'partial_view', 'motion_blur')]
    assert got['accuracy_hard_initial'] == 1.0
    assert got['accuracy_hard_final'] == pytest.approx(0.75)   # the occluded quarter lost
    assert got['forgetting_hard'] == pytest.approx(0.25)
    assert got['hard_lost'] == {'apple -> x': 4, 'cup -> x': 4}
    one = _Driver(wrong_after=set())
    got = hard_forgetting(one, _world(0.16, occlusion=None, partial_view=None,
                                      motion_blur=None), ['apple'], 15, initial, final)
    assert one.asked == [('apple', 'colour_cast', 15)] and got['forgetting_hard'] == 0.0
    calm = _Driver(wrong_after=set())
    got = hard_forgetting(calm, _world(0.0), ['apple'], 15, initial, final)
    assert calm.asked == [] and got.pop('hard_lost') == {}
    assert all(v != v for v in got.values())   # NaN: nothing to measure


def test_a_model_update_succeeds_only_when_every_new_kind_was_formed():
    truth = TRUTH + ['other'] * 10
    initial = ['a'] * 10 + ['b'] * 10 + ['a'] * 20
    explained = [True] * 20 + [False] * 20
    both = ['a'] * 10 + ['b'] * 10 + ['c4'] * 10 + ['c5'] * 10
    m = round_metrics(['c4', 'c5'], ['new', 'other'], truth, initial, explained, both)
    assert m['new_category_formation_accuracy'] == 1.0 and m['model_update_success_rate'] == 1.0
    # the second kind went to a known category: formed half, and no successful update
    one = ['a'] * 10 + ['b'] * 10 + ['c4'] * 10 + ['b'] * 10
    m = round_metrics(['c4'], ['new', 'other'], truth, initial, explained, one)
    assert m['new_category_formation_accuracy'] == 0.5 and m['model_update_success_rate'] == 0.0


def test_the_new_kinds_odd_views_are_counted_per_anomaly_kind():
    from tli_bringup.experiments.output_adaptation import new_kind_anomalies
    final = SimpleNamespace(model=SimpleNamespace(model_id='final'))
    driver = _Driver(wrong_after={'occlusion'})
    got = new_kind_anomalies(driver, _world(0.16), ['domino'], 15, final, {'domino': 'domino'})
    assert driver.asked == [('domino', kind, 4) for kind in
                            ('colour_cast', 'occlusion', 'partial_view', 'motion_blur')]
    assert got == {'colour_cast': [4, 4], 'occlusion': [0, 4], 'partial_view': [4, 4],
                   'motion_blur': [4, 4]}
    # a kind no created category matches names none of its views
    unmatched = new_kind_anomalies(_Driver(set()), _world(0.16), ['domino'], 15, final, {})
    assert all(hits == 0 and shown == 4 for hits, shown in unmatched.values())
    assert new_kind_anomalies(_Driver(set()), _world(0.0), ['domino'], 15, final, {}) == {}
