"""`tli_demo`: the TLI node graph end to end on one or more scenarios.

For every scenario: starts every node in its own process (or composed, with --composed) plus
the recorder, presents labelled training episodes, lets thinking adapt, tests the models before
and after on fresh episodes. When the scenario's world holds objects that appear later (an open
world), the world then presents unlabelled deployment episodes, thinking adapts again, and the
report shows which categories it formed from what it could not explain. A device scenario (the
washing machine) is a series of tasks instead: thinking performs each with its routine, learns a
shorter routine from its executions, verifies it by repeated execution and adopts it; the report
lists every task. Then learning-enhanced thinking: a series of learning problems of the three
kinds (recognition, new category, routine) on which thinking selects evidence sources and learns
which help (Phi_t); the report plots the useful-evidence rate over the problems. Prints a
summary, writes a Markdown report and says where each bag is.

What the robot learns is kept in --state (default output/state): memory's K_t journal and
thinking's Phi_t + O_t per scenario graph, and the evidence-selection Phi_t. A second demo
starts from it (new episodes: the world's seed moves on with every run); --reset starts afresh.

With --live [PORT] a live view (`live_view`, its own process) serves every graph of the demo to
Foxglove while it runs, and goes on serving after the report until Ctrl-C.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import os
import pathlib
import shutil
import signal
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from tqdm import tqdm

from tli_bringup.driver import WorldDriver
from tli_bringup.graph import (compose, destroy, raise_stopped, start_processes, stop_processes,
                               Stopped)
from tli_bringup.graph_config import GraphConfig, is_device_scenario, node_parameters

PHASES = {0: 'idle', 1: 'evaluate', 2: 'identify need', 3: 'plan evidence', 4: 'collect',
          5: 'learn', 6: 'verify', 7: 'update objects'}


def bag_summary(bag: pathlib.Path) -> dict[str, int]:
    """Messages per topic, read back from the bag's files (not from the recorder's counts)."""
    from tli_common.bag_reader import BagReader

    counts: dict[str, int] = {}
    with BagReader(bag) as reader:
        for connection in reader.connections:
            counts[connection.topic] = counts.get(connection.topic, 0) + connection.count
    return counts


def accuracy(predicted, truth) -> float:
    return float(np.mean([p == t for p, t in zip(predicted, truth)])) if truth else float('nan')


def _verification_lines(plans, verifications, evidence) -> list[str]:
    lines = []
    for plan in plans:
        lines.append(f'## {plan.plan_id}: {plan.need.description}')
        if plan.evidence_source:
            lines.append(f'- evidence source {plan.evidence_source}'
                         + (f' widened by {plan.scope}' if plan.scope else '')
                         + f' ({plan.selection})')
        if plan.candidate_features:
            ranked = ', '.join(f'{n} ({s:.2f})' for n, s in zip(plan.candidate_features,
                                                               plan.candidate_scores))
            lines.append(f'- candidates in screening order: {ranked}')
        for request in plan.evidence:
            lines.append(f'- evidence: {request.source}, {request.count or "all"}: '
                         f'{request.description}')
        for v in (v for v in verifications if v.plan_id == plan.plan_id):
            verdict = 'ACCEPTED' if v.accepted else (
                'inconclusive' if v.inconclusive else 'rejected')
            used = sum(len(evidence[e].episode_ids) for e in v.evidence_ids if e in evidence)
            figures = (f'repeats {[round(b, 2) for b in v.baseline_scores]} -> '
                       f'{[round(c, 2) for c in v.candidate_scores]}')
            lines.append(f'- {verdict} {v.candidate_id}: {v.reason}; {figures}; evidence '
                         f'{list(v.evidence_ids)} ({used} episodes)')
        lines.append('')
    return lines


@contextlib.contextmanager
def _graph(name: str, args, out: pathlib.Path, driver_class):
    """A fresh graph of the scenario (node processes, or composed with --composed) recording to
    a new bag, with a driver of driver_class ready; yields (driver, bag), stops all on exit.
    With --attach: the graph is already running (on this host or others); no node is started,
    the bag is --bag's (None: recorded where this host cannot read it)."""
    rclpy.init()
    executor = SingleThreadedExecutor()
    processes = {}
    nodes = []
    try:
        if args.attach:
            bag = pathlib.Path(args.bag).resolve() if args.bag else None
            print(f'{name}: attaching to a running graph (starting no node); waiting for '
                  f'{", ".join(driver_class.GRAPH_NODES)} on ROS_DOMAIN_ID '
                  f'{os.environ.get("ROS_DOMAIN_ID", "0")}, discovery range '
                  f'{os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")}', flush=True)
        else:
            stamp = datetime.datetime.now().strftime('%Y_%m_%d-%H_%M_%S')
            bag = (out / f'bag_{name}_{stamp}').resolve()
            state = str(args.state_path / pathlib.Path(name).stem) if args.state_path else ''
            params = node_parameters(GraphConfig(scenario=name, seed=args.seed, bag=str(bag),
                                                 record_sensors=args.record_sensors,
                                                 state_dir=state))
            if args.composed:
                nodes = compose(rclpy.get_default_context(), executor, params)
                print(f'{name}: composed {len(nodes)} nodes in one process')
            else:
                processes = start_processes(params, out / 'logs' / name)
                print(f'{name}: started {len(processes)} node processes: '
                      f'{", ".join(processes)} (logs in {out / "logs" / name})')
        driver = driver_class(spin_once=lambda t: executor.spin_once(timeout_sec=t))
        executor.add_node(driver)
        nodes.append(driver)
        driver.wait_for_graph(timeout=args.graph_timeout)
        yield driver, bag
    finally:
        destroy(executor, nodes)
        executor.shutdown()
        rclpy.try_shutdown()
        stop_processes(processes)


def _bag_lines(bag: pathlib.Path | None, recording: bool = False) -> tuple[list[str], str]:
    """The report's lines on the bag and the console's line (a bag elsewhere: said so;
    `recording`: its recorder is still writing it, the counts are those so far)."""
    if bag is None:
        return (["## Bag: recorded by the graph's recorder_node (not on this host)"],
                "\nbag:    recorded by the graph's recorder_node; pass --bag to summarise it\n")
    if not bag.exists():
        return ([f'## Bag: {bag} (not found)'],
                f'\nbag:    {bag} not found (has the graph a recorder_node writing it?)\n')
    counts = bag_summary(bag)
    so_far = ' so far (its recorder is still writing it)' if recording else ''
    return ([f'## Bag: {bag}{so_far}'] + [f'- {topic}: {n} messages'
                                           for topic, n in sorted(counts.items())],
            f'\nbag:    {bag}  ({sum(counts.values())} messages{so_far}; open it in Foxglove '
            'or with `ros2 bag info`)\n')


def run_scenario(name: str, args, out: pathlib.Path) -> list[str]:
    """One scenario through a fresh graph; returns the report's lines."""
    from tli_sim.scenario import load_scenario
    world = load_scenario(name)
    open_world = any(o.appears_after > 0 for o in world.objects)
    deployment = []
    with _graph(name, args, out, WorldDriver) as (driver, bag):
        protocol = world.protocol
        stream = protocol.evidence_batch if open_world else 0
        total = protocol.train_per_round + protocol.test_per_round + stream
        with tqdm(total=total, desc=name, unit='ep') as bar:
            bar.set_postfix_str('training episodes')
            train = driver.present(protocol.train_per_round, labelled=True, progress=bar.update)
            driver.wait_in_memory(train, labelled=True)

            def feedback(fb) -> None:
                bar.set_postfix_str(f'thinking: {PHASES.get(fb.phase, fb.phase)} {fb.detail}')

            started = time.monotonic()
            result = driver.adapt(feedback=feedback)
            first = driver.objects[-1]
            if open_world:
                bar.set_postfix_str('deployment: unlabelled episodes')
                deployment = driver.present(stream, labelled=False, progress=bar.update)
                driver.wait_in_memory(deployment, labelled=False)
                result = driver.adapt(feedback=feedback)
            adapt_s = time.monotonic() - started
            bar.set_postfix_str('test episodes')
            if open_world:  # every object equally often, the later ones included
                per_object = max(1, protocol.test_per_round // len(world.objects))
                test = [e for spec in world.objects
                        for e in driver.present(per_object, labelled=False,
                                                object_name=spec.name, progress=bar.update)]
            else:
                test = driver.present(protocol.test_per_round, labelled=False,
                                      progress=bar.update)
        truth = driver.truth(test)
        objects_of = dict(zip(test, driver.truth_objects(test)))
        initial = next(o for o in driver.objects if o.model.model_id)
        final = driver.objects[-1]
        before = driver.recognize(test, initial.model.model_id)
        after_labels, after_explained = driver.recognize_open(test, final.model.model_id)
        _, first_explained = driver.recognize_open(test, first.model.model_id)
        verifications = list(driver.verifications)
        evidence = {e.evidence_id: e for e in driver.evidence}
        plans = list(driver.plans)
        state = driver.state

    lines = [
        f'# TLI demo: {world.name}', '',
        f'- active features before: {list(initial.input_features)}',
        f'- active features after:  {list(final.input_features)}',
        f'- outputs before: {list(first.outputs)}; after: {list(final.outputs)}',
        f'- accuracy on {len(test)} fresh test episodes of known categories: before '
        f'{accuracy(*_known(before, truth, first.outputs)):.3f}, after '
        f'{accuracy(*_known(after_labels, truth, first.outputs)):.3f}',
        f'- adaptation: {result.cycles} cycles, {result.accepted_updates} accepted, '
        f'{result.rejected_updates} rejected, evidence cost {state.evidence_cost:.0f} episodes, '
        f'{adapt_s:.1f} s',
        f'- model: {final.model.model_type} {final.model.model_id} '
        f'(cross-validated {final.model.validation_score:.3f})', '']
    if open_world:
        lines += ["## What the test episodes were called (rows: the world's objects)", '',
                  '| object | unexplained by the first model | answers of the final model |',
                  '| --- | --- | --- |']
        for spec in world.objects:
            ids = [i for i, e in enumerate(test) if objects_of[e] == spec.name]
            answers: dict[str, int] = {}
            for i in ids:
                key = after_labels[i] if after_explained[i] else f'unexplained ({after_labels[i]})'
                answers[key] = answers.get(key, 0) + 1
            flagged = sum(not first_explained[i] for i in ids)
            text = ', '.join(f'{k} x{n}' for k, n in sorted(answers.items(),
                                                             key=lambda kv: -kv[1]))
            lines.append(f'| {spec.name} | {flagged}/{len(ids)} | {text} |')
        lines.append('')
    lines += _verification_lines(plans, verifications, evidence)
    bag_lines, bag_line = _bag_lines(bag, recording=args.attach)
    lines += bag_lines
    print('\n'.join(lines[:9]))
    for line in lines[9:]:
        if line.startswith(('- ACCEPTED', '## plan', '|')):
            print(line)
    print(bag_line)
    return lines + ['']


DEVICE_TASKS = 6


def run_device_scenario(name: str, args, out: pathlib.Path) -> list[str]:
    """A device scenario through a fresh graph: a series of tasks; returns the report's lines."""
    from tli_bringup.device_driver import DeviceDriver, task_succeeded
    from tli_sim.device import load_device_scenario

    device = load_device_scenario(name)
    task = device.robot.task
    rows = []
    with _graph(name, args, out, DeviceDriver) as (driver, bag):
        for number in tqdm(range(DEVICE_TASKS), desc=name, unit='task'):
            driver.reset(args.seed * 1000 + number)
            result = driver.perform(task.target, task.done_labels, task.time_limit_s)
            truth = driver.device_truth()
            execution = next(e for e in driver.executions
                             if e.execution_id == result.execution_id)
            rows.append((number + 1, execution, truth,
                         task_succeeded(truth, task.target, task.time_limit_s), result.adapted))
        final = driver.objects[-1]
        verifications = list(driver.verifications)
        plans = list(driver.plans)
        candidates = list(driver.candidates)

    from tli_common.routines import routine_spec

    initial = routine_spec(device.robot.initial_routine)
    lines = [f'# TLI demo: {device.name}', '',
             f'- task: select {task.target!r} and start it (done when {list(task.done_labels)} '
             f'are lit) within {task.time_limit_s:.1f} s', f'- A_0: {initial}', '',
             '| task | purpose | routine | steps | duration [s] | device runs | success | '
             'A_t changed |', '| --- | --- | --- | --- | --- | --- | --- | --- |']
    for number, execution, truth, success, adapted in rows:
        lines.append(f'| {number} | {execution.purpose} | {execution.routine} | '
                     f'{len(execution.steps)} | {execution.duration:.2f} | '
                     f'{truth.running_mode or "-"} | {"yes" if success else "no"} | '
                     f'{"yes" if adapted else ""} |')
    lines.append('')
    for plan in plans:
        lines.append(f'## {plan.plan_id}: {plan.need.description}')
        lines += [f'- evidence: {r.source}, {r.count}: {r.description}' for r in plan.evidence]
        for candidate in (c for c in candidates if c.plan_id == plan.plan_id):
            actions = [s.action for s in candidate.routine.steps]
            lines.append(f'- candidate {candidate.candidate_id}: {actions}')
            lines += [f'  - {finding}' for finding in candidate.findings]
    for v in verifications:
        lines.append(f'- {"ACCEPTED" if v.accepted else "rejected"} {v.candidate_id}: '
                     f'{v.reason}')
    routines = {r.name: r for r in final.routines}
    for relation in final.relations:
        if relation.kind == relation.KIND_ACTION and relation.routine in routines:
            steps = [s.action for s in routines[relation.routine].steps]
            lines.append(f'- R_t: {relation.routine} {steps} -> {relation.goal} '
                         f'(reliability {relation.reliability:.2f})')
    lines.append('')
    bag_lines, bag_line = _bag_lines(bag, recording=args.attach)
    lines += bag_lines
    print('\n'.join(line for line in lines if not line.startswith('- /')))
    print(bag_line)
    return lines + ['']


def _known(predicted, truth, known):
    pairs = [(p, t) for p, t in zip(predicted, truth) if t in set(known)]
    return [p for p, _ in pairs], [t for _, t in pairs]


THINKING_PROBLEMS_PER_KIND = 5


def run_thinking(args, out: pathlib.Path) -> list[str]:
    """Learning-enhanced thinking: learning problems of the three kinds (experiment 4's, on
    their simulated worlds) with Phi_t kept in the state folder; plots the useful-evidence rate
    of this and every earlier run."""
    from tli_bringup.experiments import thinking_adaptation as exp4
    from tli_thinking.evidence_preferences import ThinkingMemory

    state_dir = args.state_path / 'thinking_problems' if args.state_path else None
    phi_file = state_dir / 'thinking.json' if state_dir else None
    memory = ThinkingMemory.load(phi_file) if phi_file else ThinkingMemory()
    known = len(memory.sources.preferences())
    print(f'learning-enhanced thinking: {3 * THINKING_PROBLEMS_PER_KIND} learning problems '
          'posed to the node graph, '
          + (f'Phi_t from {phi_file} ({known} learned preferences)' if known
             else 'Phi_t from scratch'))
    started = time.monotonic()
    result = exp4.run_round('proposed', 0, base_seed=args.seed,
                            per_kind=THINKING_PROBLEMS_PER_KIND,
                            adaptation=THINKING_PROBLEMS_PER_KIND,
                            bag_dir=str(out / 'thinking_bags'),
                            state_dir=str(state_dir) if state_dir else '')
    if phi_file:
        memory = ThinkingMemory.load(phi_file)
    elapsed = time.monotonic() - started
    curve = exp4.useful_curve([result['problems']]).tolist()
    history = []
    if phi_file:
        history_file = args.state_path / 'phi_history.json'
        if history_file.exists():
            history = json.loads(history_file.read_text())
        history.append(curve)
        history_file.write_text(json.dumps(history))
    else:
        history = [curve]
    plot = _plot_useful(history, out / 'useful_evidence_over_time.png')
    rows = result['problems']
    half = len(rows) // 2
    start = (f'learned in {len(history) - 1} earlier run(s)' if known
             else 'nothing learned yet')
    lines = ['# TLI demo: learning-enhanced thinking', '',
             f'- Phi_t at the start: {start} ({phi_file or "not kept"})',
             f'- {len(rows)} learning problems in {elapsed:.0f} s; useful evidence selection '
             f'rate {exp4.round_metrics(rows[:half])["useful_evidence_selection_rate"]:.2f} in '
             f'the first {half}, '
             f'{exp4.round_metrics(rows[half:])["useful_evidence_selection_rate"]:.2f} in the '
             f'last {len(rows) - half}; evidence cost {result["average_evidence_cost"]:.2f} '
             'batches per problem',
             f'- plot over all runs: {plot}; the events are in {result["bag"]}', '',
             '| # | need | short | selections (source / scope: verified?) |', '|---|---|---|---|']
    for row in rows:
        picks = '; '.join(f'{s["source"]} / {s["scope"] or "direct"}: '
                          f'{"yes" if s["useful"] else "no"}' for s in row['selections'])
        lines.append(f'| {row["problem"]} | {row["kind"]} | {"yes" if row["short"] else ""} '
                     f'| {picks} |')
    lines += ['', '## Phi_t: posterior usefulness per kind of need (top 3)']
    for context, arms in sorted(memory.sources.counts_.items()):
        top = sorted(arms, key=lambda a: -memory.sources.mean(context, a))[:3]
        lines.append(f'- {context}: ' + ', '.join(
            f'{a} {memory.sources.mean(context, a):.2f}' for a in top))
    for context, arms in sorted(memory.scopes.counts_.items()):
        top = sorted(arms, key=lambda a: -memory.scopes.mean(context, a))[:2]
        lines.append(f'- scope expansion for {context}: ' + ', '.join(
            f'{a} {memory.scopes.mean(context, a):.2f}' for a in top))
    print('\n'.join(lines[:5]))
    return lines + ['']


def _plot_useful(history: list[list[float]], path: pathlib.Path) -> pathlib.Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=120)
    start = 0
    for run, curve in enumerate(history):
        x = np.arange(start + 1, start + len(curve) + 1)
        ax.plot(x, curve, marker='.', linestyle='', alpha=0.5, color=f'C{run % 10}')
        window = np.convolve(np.nan_to_num(curve, nan=0.0), np.ones(5) / 5, mode='valid')
        ax.plot(x[len(x) - len(window):], window, color=f'C{run % 10}',
                label=f'run {run + 1} (moving mean of 5)')
        start += len(curve)
        ax.axvline(start + 0.5, color='grey', linestyle=':', linewidth=1)
    ax.set_xlabel('learning problem (all demo runs)')
    ax.set_ylabel('useful evidence selection rate')
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=7, loc='lower right')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path.resolve()


def _start_state(args) -> None:
    """Reset or resume the state folder; the world's seed moves on with every kept run."""
    args.state_path = pathlib.Path(args.state) if args.state else None
    if args.state_path is None:
        return
    if args.reset and args.state_path.exists():
        shutil.rmtree(args.state_path)
        print(f'state: reset ({args.state_path} deleted)')
    args.state_path.mkdir(parents=True, exist_ok=True)
    runs_file = args.state_path / 'runs.json'
    runs = json.loads(runs_file.read_text())['runs'] if runs_file.exists() else 0
    runs_file.write_text(json.dumps({'runs': runs + 1}))
    args.seed += 1000 * runs
    print(f'state: {args.state_path.resolve()} (run {runs + 1}' + (
        ', resuming what earlier runs learned; --reset to start afresh)' if runs else ')'))


def main(argv: list[str] | None = None) -> int:
    """The demo; a graph that does not answer ends it with one line saying why (exit 1)."""
    from tli_bringup.driver import DriverError
    try:
        return _main(argv)
    except DriverError as err:
        print(f'tli_demo: {err}', file=sys.stderr)
        return 1


def _main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenario', action='append', default=None,
                        help='scenario name or file; repeat for several (default: '
                             'feature_adaptation, output_adaptation, washing_machine)')
    parser.add_argument('--seed', type=int, default=7)
    parser.add_argument('--output', default='output/demo')
    parser.add_argument('--composed', action='store_true',
                        help='compose every node in this process instead of one process each')
    parser.add_argument('--record-sensors', action='store_true',
                        help='also record images and the scale in the bag')
    parser.add_argument('--state', default='output/state',
                        help="where K_t, O_t and Phi_t are kept between runs ('' : nowhere)")
    parser.add_argument('--reset', action='store_true',
                        help='forget what earlier runs learned (delete the state folder)')
    parser.add_argument('--no-thinking', action='store_true',
                        help='skip the learning-enhanced thinking problems')
    parser.add_argument('--live', nargs='?', type=int, const=8765, default=-1, metavar='PORT',
                        help='serve the run to Foxglove on PORT (8765) and keep serving after '
                             'the report until Ctrl-C')
    parser.add_argument('--attach', action='store_true',
                        help='drive a graph that is already running (tli_graph, ros2 launch; '
                             'on this host or others) instead of starting one; one scenario, '
                             "the graph's; no learning-enhanced thinking problems")
    parser.add_argument('--bag', default='',
                        help='--attach: the bag the running graph records (to summarise it)')
    parser.add_argument('--graph-timeout', type=float, default=60.0, metavar='S',
                        help='how long to wait for the graph to come up')
    args = parser.parse_args(argv)
    if args.attach:
        if not args.scenario or len(args.scenario) != 1:
            parser.error('--attach drives one running graph: name its scenario once '
                         '(--scenario S)')
        if args.composed:
            parser.error('--attach starts no node: --composed does not apply')
        if not args.no_thinking:
            print('--attach: the learning-enhanced thinking problems need graphs of their own; '
                  'skipped (as with --no-thinking)')
            args.no_thinking = True
        args.state = ''   # what the graph learns is kept by its own nodes (tli_graph --state)
    elif args.bag:
        parser.error('--bag goes with --attach (a graph the demo starts records its own bag)')
    out = pathlib.Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    _start_state(args)
    live = _start_live(args.live, out) if args.live >= 0 else {}
    try:
        lines = []
        for name in args.scenario or ['feature_adaptation', 'output_adaptation',
                                      'washing_machine']:
            run = run_device_scenario if is_device_scenario(name) else run_scenario
            lines += run(name, args, out)
        if not args.no_thinking:
            lines += run_thinking(args, out)
        report = out / 'report.md'
        report.write_text('\n'.join(lines))
        print(f'report: {report.resolve()}')
        if live:
            print('the live view goes on serving (replay a bag into it with tli_replay); '
                  'Ctrl-C stops', flush=True)
            # Ctrl-C and SIGTERM alike (also where SIGINT came ignored): stop the live view
            previous = {s: signal.signal(s, raise_stopped) for s in (signal.SIGINT,
                                                                   signal.SIGTERM)}
            try:
                while live['live_view'].poll() is None:
                    time.sleep(0.5)
            except Stopped:
                pass
            finally:
                for s, handler in previous.items():
                    signal.signal(s, handler)
    finally:
        stop_processes(live)
    return 0


def _start_live(port: int, out: pathlib.Path) -> dict:
    """The live view in its own process; says where to connect, or why it could not start."""
    from tli_bringup.live_view import foxglove_app_url

    logs = out / 'logs' / 'live_view'
    live = start_processes({'live_view': {'port': int(port)}}, logs)
    deadline = time.monotonic() + 10.0
    log = logs / 'live_view.log'
    while time.monotonic() < deadline and 'live view on' not in _read(log):
        if live['live_view'].poll() is not None:
            raise SystemExit(f'tli_demo: the live view did not start:\n{_read(log)}')
        time.sleep(0.1)
    url = f'ws://127.0.0.1:{port}'
    print(f'live view: {url}\n  open in Foxglove: {foxglove_app_url(url)}\n  layout: '
          f'share/tli_bringup/foxglove/tli.json (README: Watch it live)', flush=True)
    return live


def _read(path: pathlib.Path) -> str:
    return path.read_text() if path.exists() else ''


if __name__ == '__main__':
    sys.exit(main())
