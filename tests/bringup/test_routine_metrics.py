"""Experiment 3's per-round metrics from task records (no ROS)."""

import pytest

from tli_bringup.experiments.routine_adaptation import round_metrics


def task(purpose='task', length=13, success=False, reached=True, adopted=False):
    return {'purpose': purpose, 'length': length, 'success': success, 'goal_reached': reached,
            'adopted': adopted}


def test_proposed_counts_history_and_verification_runs():
    tasks = [task(), task(), task('verification', 4, True),
             task('verification', 4, True, adopted=True)] + [task(length=4, success=True)] * 3
    test = [task(length=4, success=True)] * 5
    m = round_metrics('proposed', tasks, test)
    assert m['task_success_rate'] == 1.0 and m['average_action_length'] == 4.0
    assert m['adaptation_time'] == 4.0 and m['failed_trial_rate'] == 0.0
    assert m['routine_compression_ratio'] == pytest.approx(1 - 4 / 13)
    assert m['adopted_at_task'] == 3


def test_search_counts_trials_and_their_failures():
    tasks = [task(), task('trial', 3), task('trial', 5), task('trial', 4, True),
             task('trial', 4, True, adopted=True), task(length=4, success=True)]
    m = round_metrics('rl', tasks, [task(length=4, success=True)] * 2)
    assert m['adaptation_time'] == 4.0 and m['trials'] == 4
    assert m['failed_trial_rate'] == 0.5
    never = [task()] + [task('trial', 4)] * 10
    m = round_metrics('random', never, [task(length=4)] * 3)
    assert m['adaptation_time'] == 10.0 and m['failed_trial_rate'] == 1.0
    assert m['task_success_rate'] == 0.0 and m['adopted_at_task'] == -1


def test_fixed_changes_nothing():
    m = round_metrics('fixed', [task()] * 4, [task()] * 5)
    assert m == {**m, 'task_success_rate': 0.0, 'average_action_length': 13.0,
                 'adaptation_time': 0.0, 'routine_compression_ratio': 0.0,
                 'failed_trial_rate': 0.0}
