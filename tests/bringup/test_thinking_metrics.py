"""Experiment 4's schedule and per-round metrics from problem rows (no world, no ROS)."""

import math

import numpy as np
import pytest

from tli_bringup.experiments.thinking_adaptation import (ADAPTATION, KINDS, PER_KIND,
                                                         round_metrics, schedule, SHORT_SHARE,
                                                         useful_curve)


def pick(useful=False, scope='', widening_helped=False, repeated_error=False):
    return {'source': 's', 'scope': scope, 'expansion': bool(scope), 'records': 5,
            'related': 3 if widening_helped else 0, 'useful': useful,
            'widening_helped': widening_helped, 'repeated_error': repeated_error, 'reason': ''}


def row(selections, phase='test', kind='inputs', solved=None):
    solved = any(s['useful'] for s in selections) if solved is None else solved
    return {'problem': 0, 'kind': kind, 'short': False, 'phase': phase, 'solved': solved,
            'cost': float(len(selections)), 'selections': selections, 'wrong': []}


TEST_ROWS = [
    row([pick(True)]),
    row([pick(repeated_error=True), pick(True, 'r1', widening_helped=True)]),
    row([pick(), pick(scope='r2'), pick(repeated_error=True)]),
    row([]),
]
ADAPTATION_ROWS = [row([pick(), pick(), pick(True, 'r1', widening_helped=True)], 'adaptation'),
                   row([pick(True)], 'adaptation')]


def test_round_metrics_on_test_rows():
    m = round_metrics(ADAPTATION_ROWS + TEST_ROWS)
    assert m['problems'] == 4 and m['selections'] == 6
    assert m['useful_evidence_selection_rate'] == pytest.approx(2 / 6)
    assert m['average_evidence_cost'] == pytest.approx((1 + 2 + 3 + 0) / 4)
    assert m['repeated_error_rate'] == pytest.approx(2 / 6)
    # the first selection was useful only in the first problem; no selection is no success
    assert m['thinking_success_rate'] == pytest.approx(1 / 4)
    # two widened selections, one of them helped; the useful direct one does not count
    assert m['scope_expansion_success_rate'] == pytest.approx(1 / 2)
    assert m['problem_success_rate'] == pytest.approx(2 / 4)


def test_phase_filtering():
    m = round_metrics(ADAPTATION_ROWS + TEST_ROWS, phase='adaptation')
    assert m['problems'] == 2 and m['selections'] == 4
    assert m['useful_evidence_selection_rate'] == pytest.approx(2 / 4)
    assert m['thinking_success_rate'] == pytest.approx(1 / 2)
    assert m['scope_expansion_success_rate'] == 1.0
    assert m['average_evidence_cost'] == pytest.approx(2.0)
    # no row of the phase: all rows
    m = round_metrics(ADAPTATION_ROWS + TEST_ROWS, phase='nothing')
    assert m['problems'] == 6 and m['selections'] == 10


def test_scope_success_needs_a_widened_selection():
    m = round_metrics([row([pick(True)]), row([pick(), pick(True)])])
    assert math.isnan(m['scope_expansion_success_rate'])
    assert m['useful_evidence_selection_rate'] == pytest.approx(2 / 3)
    assert m['thinking_success_rate'] == pytest.approx(1 / 2)
    helped = round_metrics([row([pick(), pick(False, 'r1'), pick(True, 'r1', True)])])
    assert helped['scope_expansion_success_rate'] == pytest.approx(1 / 2)
    assert helped['thinking_success_rate'] == 0.0 and helped['problem_success_rate'] == 1.0


def test_round_metrics_without_rows_is_nan():
    m = round_metrics([])
    assert m['problems'] == 0 and m['selections'] == 0
    for key in ('useful_evidence_selection_rate', 'average_evidence_cost',
                'repeated_error_rate', 'thinking_success_rate', 'scope_expansion_success_rate',
                'problem_success_rate'):
        assert math.isnan(m[key]), key


# -- schedule ---------------------------------------------------------------------------------

@pytest.mark.parametrize('seed', [0, 1, 1000, 1017])
def test_schedule_counts(seed):
    order = schedule(np.random.default_rng(seed))
    assert len(order) == PER_KIND * len(KINDS)
    adaptation = ADAPTATION * len(KINDS)
    assert {p for _, _, p in order[:adaptation]} == {'adaptation'}
    assert {p for _, _, p in order[adaptation:]} == {'test'}
    for phase, count in (('adaptation', ADAPTATION), ('test', PER_KIND - ADAPTATION)):
        for kind in KINDS:
            mine = [short for k, short, p in order if k == kind and p == phase]
            assert len(mine) == count
            assert sum(mine) == max(1, round(SHORT_SHARE * count))
            assert abs(sum(mine) - SHORT_SHARE * count) < 1


def test_schedule_is_deterministic_and_interleaved():
    first = schedule(np.random.default_rng(5))
    assert first == schedule(np.random.default_rng(5))
    orders = [schedule(np.random.default_rng(seed)) for seed in range(6)]
    assert len({tuple(o) for o in orders}) == len(orders)
    adaptation = ADAPTATION * len(KINDS)
    for order in orders:   # the kinds are mixed, not met one block after another
        kinds = [k for k, _, _ in order[:adaptation]]
        assert sum(a != b for a, b in zip(kinds, kinds[1:])) > len(KINDS)


# -- learning curve ---------------------------------------------------------------------------

def test_useful_curve_pools_over_rounds():
    rounds = [[row([pick(True)]), row([]), row([pick(), pick(True)])],
              [row([pick(), pick(), pick(True)]), row([]), row([pick(True)]), row([pick()])]]
    curve = useful_curve(rounds)
    assert curve.shape == (3,)   # positions every round has
    assert curve[0] == pytest.approx(2 / 4)   # pooled, not the mean of 1 and 1/3
    assert math.isnan(curve[1])
    assert curve[2] == pytest.approx(2 / 3)
    assert useful_curve([]).size == 0
