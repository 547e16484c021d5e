"""How a routine strategy does over many tasks on one device, through the composed graph.

For every seed a fresh graph (sim, perception, memory, learning, thinking) performs `--tasks`
tasks of the device file's task, the device reset before each (as in experiment 3). Printed per
seed and over all: tasks whose machine ran the target mode in time (the device's truth), in the
last half of the tasks too; adoptions (a routine became A_t's for the goal), drops (the goal fell
back to the reactive routine after a failed task), adopted routines kept through a failure;
verification runs and how many failed.

    python scripts/routine_record.py washing_machine_worn --tasks 40 --seeds 5 \\
        [-p thinking_node.routine_keep_confidence:=1.0]
"""

from __future__ import annotations

import argparse
import os

from tli_bringup.device_driver import task_succeeded
from tli_bringup.experiments.runner import checked_params, parse_param
from tli_bringup.graph import composed_graph
from tli_bringup.graph_config import GraphConfig
from tli_msgs.msg import Relation
from tli_sim.device import load_device_scenario


def adopted_routine(objects) -> str:
    """The routine R_t^act relates to a goal ('' : the reactive routine serves)."""
    return next((r.routine for r in objects.relations if r.kind == Relation.KIND_ACTION), '')


def run_seed(device_name: str, seed: int, tasks: int, strategy: str, params) -> dict[str, int]:
    device = load_device_scenario(device_name)
    task = device.robot.task
    counts = dict(in_time=0, late_half_in_time=0, adoptions=0, drops=0, kept=0,
                  verification_runs=0, verification_failed=0)
    config = GraphConfig(scenario=device_name, seed=seed, strategy=strategy, params=params)
    with composed_graph(config, quiet=True) as driver:
        driver.wait_for_graph()
        serving = adopted_routine(driver.objects[-1])
        for number in range(tasks):
            driver.reset(seed * 1000 + number)
            result = driver.perform(task.target, task.done_labels, task.time_limit_s)
            ok = task_succeeded(driver.device_truth(), task.target, task.time_limit_s)
            counts['in_time'] += ok
            counts['late_half_in_time'] += ok and number >= tasks // 2
            execution = next(e for e in driver.executions
                             if e.execution_id == result.execution_id)
            if execution.purpose == 'verification':
                counts['verification_runs'] += 1
                counts['verification_failed'] += not execution.success
            now = adopted_routine(driver.objects[-1])
            if now and not serving:
                counts['adoptions'] += 1
            elif serving and not now:
                counts['drops'] += 1
            elif serving and now and not result.success and execution.purpose == 'task':
                counts['kept'] += 1
            serving = now
    return counts


def main() -> None:
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('device', help="a device file's name (tli_sim/devices)")
    parser.add_argument('--tasks', type=int, default=40)
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--first-seed', type=int, default=1)
    parser.add_argument('--strategy', default='proposed')
    parser.add_argument('-p', '--param', action='append', type=parse_param, default=[],
                        metavar='NODE.NAME:=VALUE')
    args = parser.parse_args()
    params = checked_params(parser, args.param)
    total: dict[str, int] = {}
    half = args.tasks - args.tasks // 2
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        counts = run_seed(args.device, seed, args.tasks, args.strategy, params)
        for key, value in counts.items():
            total[key] = total.get(key, 0) + value
        print(f'seed {seed}: in time {counts["in_time"]}/{args.tasks} (last {half}: '
              f'{counts["late_half_in_time"]}), adopted {counts["adoptions"]}, dropped '
              f'{counts["drops"]}, kept through a failure {counts["kept"]}, verification runs '
              f'{counts["verification_runs"]} ({counts["verification_failed"]} failed)',
              flush=True)
    n = args.seeds * args.tasks
    print(f'all: in time {total["in_time"]}/{n} = {total["in_time"] / n:.3f}; last halves '
          f'{total["late_half_in_time"]}/{args.seeds * half} = '
          f'{total["late_half_in_time"] / (args.seeds * half):.3f}; adopted '
          f'{total["adoptions"]}, dropped {total["drops"]}, kept {total["kept"]}; verification '
          f'runs {total["verification_runs"]} ({total["verification_failed"]} failed)')


if __name__ == '__main__':
    main()
