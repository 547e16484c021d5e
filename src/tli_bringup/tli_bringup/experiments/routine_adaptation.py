"""Experiment 3 (action routine reconstruction) on the simulated washing machine.

Per round, with a fresh graph and the round's seed, the evaluator gives thinking
`ADAPTATION_TASKS` tasks and then the scenario's `evaluation.test_tasks` test tasks (the robot's
task from the scenario: select the target mode and start it within the time limit). Before
every task the device is reset (a new load: machine off). What thinking does between tasks is
the method:

* fixed: always the reactive routine A_0;
* random: random action search (random open-loop sequences as tasks; no verification);
* rl: tabular Q-learning over the device's actions (trial and error);
* proposed: reconstruction from the execution history, verified by repeated execution.

Metrics (per round; the tables average them), judged on the device's ground truth:
* task_success_rate: test tasks whose machine runs the target mode, started within the limit;
* average_action_length: steps of the routine's executions in the test tasks;
* adaptation_time: executions the method needed before it obtained a new routine: for the
  proposed method the history executions learning reconstructed it from plus its verification
  runs; for the search methods their trials (all of them when none was adopted); 0 for fixed;
* routine_compression_ratio: 1 - test length / length of the first (reactive) execution;
* failed_trial_rate: failed executions among the trials and verification runs (0 without).
"""

from __future__ import annotations

from collections.abc import Mapping
import time
from typing import Any

import numpy as np

from tli_bringup.device_driver import task_succeeded
from tli_bringup.experiments.protocol import ExperimentSpec, Metric, round_bag
from tli_bringup.graph import composed_graph
from tli_bringup.graph_config import GraphConfig

METHODS = ('fixed', 'random', 'rl', 'proposed')
ADAPTATION_TASKS = 14
TRIAL_PURPOSES = ('trial', 'verification')

SPEC = ExperimentSpec(
    name='routine_adaptation',
    title='Experiment 3: action routine reconstruction',
    methods=METHODS,
    metrics=(Metric('task_success_rate', 'Succ.'),
             Metric('average_action_length', 'Len.', 2),
             Metric('adaptation_time', 'Time', 1),
             Metric('routine_compression_ratio', 'Comp.'),
             Metric('failed_trial_rate', 'Fail')),
    paper={'fixed': {'task_success_rate': 0.0, 'average_action_length': 13.0,
                     'adaptation_time': 0.0, 'routine_compression_ratio': 0.0,
                     'failed_trial_rate': 0.0},
           'random': {'task_success_rate': 0.067, 'average_action_length': 4.27,
                      'adaptation_time': 10.0, 'routine_compression_ratio': 0.671,
                      'failed_trial_rate': 0.933},
           'rl': {'task_success_rate': 1.0, 'average_action_length': 4.0,
                  'adaptation_time': 3.9, 'routine_compression_ratio': 0.692,
                  'failed_trial_rate': 0.293},
           'proposed': {'task_success_rate': 1.0, 'average_action_length': 4.0,
                        'adaptation_time': 5.0, 'routine_compression_ratio': 0.692,
                        'failed_trial_rate': 0.0}},
    plots=(('task_success_rate', 'task_success'),
           ('average_action_length', 'action_length'),
           ('routine_compression_ratio', 'compression')),
)
DEFAULT_SCENARIO = 'washing_machine'


def round_metrics(method: str, tasks: list[dict[str, Any]],
                  test: list[dict[str, Any]]) -> dict[str, Any]:
    """The round's metrics from its task records (see the module docstring)."""
    initial_length = float(tasks[0]['length']) if tasks else float('nan')
    test_length = float(np.mean([t['length'] for t in test])) if test else float('nan')
    trials = [t for t in tasks if t['purpose'] in TRIAL_PURPOSES]
    adopted_at = next((i for i, t in enumerate(tasks) if t['adopted']), None)
    if method == 'proposed':
        used = [t for t in tasks[:adopted_at + 1] if t['purpose'] == 'verification'] \
            if adopted_at is not None else []
        history = [t for t in tasks[:adopted_at + 1]
                   if t['purpose'] == 'task' and t['goal_reached']] if adopted_at is not None \
            else []
        adaptation = float(len(used) + len(history)) if adopted_at is not None else float(
            len(trials))
    else:
        before = tasks[:adopted_at + 1] if adopted_at is not None else tasks
        adaptation = float(sum(t['purpose'] in TRIAL_PURPOSES for t in before))
    failed = sum(not t['success'] for t in trials)
    return {
        'task_success_rate': float(np.mean([t['success'] for t in test])) if test else 0.0,
        'average_action_length': test_length,
        'adaptation_time': adaptation,
        'routine_compression_ratio': float(max(0.0, 1.0 - test_length / initial_length)),
        'failed_trial_rate': float(failed / len(trials)) if trials else 0.0,
        'trials': len(trials),
        'failed_trials': int(failed),
        'initial_length': initial_length,
        'adopted_at_task': -1 if adopted_at is None else int(adopted_at),
    }


def run_round(method: str, index: int, scenario: str = DEFAULT_SCENARIO,
              base_seed: int = 1000, bag_dir: str = '',
              params: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """One round of one method; every method of a round sees the same world seeds."""
    from tli_sim.device import load_device_scenario

    device = load_device_scenario(scenario)
    task = device.robot.task
    seed = base_seed + index
    started = time.monotonic()
    bag = round_bag(bag_dir, method, index) if bag_dir else ''
    config = GraphConfig(scenario=scenario, seed=seed, strategy=method, bag=bag,
                         recognition=False, lean=True, params=params)
    records: list[dict[str, Any]] = []
    with composed_graph(config, quiet=True) as driver:
        driver.wait_for_graph()
        total = ADAPTATION_TASKS + device.evaluation.test_tasks
        for number in range(total):
            driver.reset(seed * 1000 + number)
            revision = driver.objects[-1].revision
            result = driver.perform(task.target, task.done_labels, task.time_limit_s)
            truth = driver.device_truth()
            execution = next(e for e in driver.executions
                             if e.execution_id == result.execution_id)
            records.append({
                'task': number,
                'phase': 'adaptation' if number < ADAPTATION_TASKS else 'test',
                'purpose': execution.purpose,
                'routine': execution.routine,
                'origin': execution.origin,
                'length': len(execution.steps),
                'actions': [s.action for s in execution.steps],
                'goal_reached': bool(execution.goal_reached),
                'robot_success': bool(execution.success),
                'success': task_succeeded(truth, task.target, task.time_limit_s),
                'duration': round(float(execution.duration), 3),
                'start_time': round(float(truth.start_time), 3),
                'running_mode': truth.running_mode,
                'missed_presses': int(truth.missed_presses),
                'dropped_presses': int(truth.dropped_presses),
                'adopted': bool(result.adapted) and driver.objects[-1].revision > revision
                and _adopted_for_goal(driver.objects[-1]),
            })
        final = driver.objects[-1]
        state = driver.state
    adaptation = records[:ADAPTATION_TASKS]
    test = records[ADAPTATION_TASKS:]
    return {
        'seed': seed,
        'scenario': scenario,
        'bag': bag,
        **round_metrics(method, adaptation, test),
        'final_routines': [{'name': r.name, 'origin': r.origin,
                            'actions': [s.action for s in r.steps]} for r in final.routines],
        'action_relations': [{'routine': r.routine, 'goal': r.goal,
                              'reliability': r.reliability}
                             for r in final.relations if r.kind == r.KIND_ACTION],
        'accepted_updates': int(state.accepted_updates) if state else 0,
        'rejected_updates': int(state.rejected_updates) if state else 0,
        'verifications': [{'candidate_id': v.candidate_id, 'accepted': bool(v.accepted),
                           'reason': v.reason} for v in driver.verifications],
        'tasks': records,
        'elapsed_s': round(time.monotonic() - started, 2),
    }


def _adopted_for_goal(objects) -> bool:
    """O_t relates some routine to a goal (A_t holds more than the general routine)."""
    return any(r.kind == r.KIND_ACTION for r in objects.relations)
