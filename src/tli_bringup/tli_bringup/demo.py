"""`tli_demo`: the feature-adaptation scenario end to end through the running node graph.

Starts every node in its own process (or composed, with --composed) plus the recorder, presents
labelled training episodes, lets thinking adapt, tests the models before and after on fresh
episodes, prints a summary, writes a Markdown report and says where the bag is.
"""

from __future__ import annotations

import argparse
import datetime
import pathlib
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from tqdm import tqdm

from tli_bringup.driver import WorldDriver
from tli_bringup.graph import (compose, destroy, GraphConfig, node_parameters, start_processes,
                               stop_processes)

PHASES = {0: 'idle', 1: 'evaluate', 2: 'identify need', 3: 'plan evidence', 4: 'collect',
          5: 'learn', 6: 'verify', 7: 'update objects'}


def bag_summary(bag: pathlib.Path) -> dict[str, int]:
    """Messages per topic, read back from the MCAP file with an independent reader."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    for path in sorted(bag.glob('*.mcap')):
        with path.open('rb') as f:
            summary = make_reader(f).get_summary()
            for channel_id, n in summary.statistics.channel_message_counts.items():
                topic = summary.channels[channel_id].topic
                counts[topic] = counts.get(topic, 0) + n
    return counts


def accuracy(predicted, truth) -> float:
    return float(np.mean([p == t for p, t in zip(predicted, truth)])) if truth else float('nan')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenario', default='feature_adaptation')
    parser.add_argument('--seed', type=int, default=7)
    parser.add_argument('--output', default='output/demo')
    parser.add_argument('--composed', action='store_true',
                        help='compose every node in this process instead of one process each')
    parser.add_argument('--record-sensors', action='store_true',
                        help='also record images and the scale in the bag')
    args = parser.parse_args(argv)

    from tli_sim.scenario import load_scenario
    world = load_scenario(args.scenario)
    out = pathlib.Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    stamp = datetime.datetime.now().strftime('%Y_%m_%d-%H_%M_%S')
    bag = (out / f'bag_{stamp}').resolve()
    config = GraphConfig(scenario=args.scenario, seed=args.seed, bag=str(bag),
                         record_sensors=args.record_sensors)
    params = node_parameters(config)

    rclpy.init()
    executor = SingleThreadedExecutor()
    processes = {}
    nodes = []
    try:
        if args.composed:
            nodes = compose(rclpy.get_default_context(), executor, params)
            print(f'composed {len(nodes)} nodes in one process')
        else:
            processes = start_processes(params, out / 'logs')
            print(f'started {len(processes)} node processes: {", ".join(processes)} '
                  f'(logs in {out / "logs"})')
        driver = WorldDriver(spin_once=lambda t: executor.spin_once(timeout_sec=t))
        executor.add_node(driver)
        nodes.append(driver)
        driver.wait_for_graph(timeout=60.0)
        if not args.composed:
            driver.probe_pipeline()
        protocol = world.protocol
        total = protocol.train_per_round + protocol.test_per_round
        with tqdm(total=total, desc='episodes', unit='ep') as bar:
            bar.set_postfix_str('training episodes')
            train = driver.present(protocol.train_per_round, labelled=True, progress=bar.update)
            driver.wait_in_memory(train, labelled=True)

            def feedback(fb) -> None:
                bar.set_postfix_str(f'thinking: {PHASES.get(fb.phase, fb.phase)} {fb.detail}')

            started = time.monotonic()
            result = driver.adapt(feedback=feedback)
            adapt_s = time.monotonic() - started
            bar.set_postfix_str('test episodes')
            test = driver.present(protocol.test_per_round, labelled=False, progress=bar.update)
        truth = driver.truth(test)
        initial = next(o for o in driver.objects if o.model.model_id)
        final = driver.objects[-1]
        acc_before = accuracy(driver.recognize(test, initial.model.model_id), truth)
        acc_after = accuracy(driver.recognize(test, final.model.model_id), truth)
        verifications = list(driver.verifications)
        evidence = {e.evidence_id: e for e in driver.evidence}
        plans = list(driver.plans)
        state = driver.state
    finally:
        destroy(executor, nodes)
        executor.shutdown()
        rclpy.try_shutdown()
        stop_processes(processes)

    x0 = list(initial.input_features)
    lines = [
        f'# TLI demo: {world.name}', '',
        f'- active features before: {x0}',
        f'- active features after:  {list(final.input_features)}',
        f'- accuracy on {len(test)} fresh test episodes: before {acc_before:.3f}, '
        f'after {acc_after:.3f}',
        f'- adaptation: {result.cycles} cycles, {result.accepted_updates} accepted, '
        f'{result.rejected_updates} rejected, evidence cost {state.evidence_cost:.0f} episodes, '
        f'{adapt_s:.1f} s',
        f'- model: {final.model.model_type} {final.model.model_id} '
        f'(cross-validated {final.model.validation_score:.3f})', '']
    for plan in plans:
        ranked = ', '.join(f'{n} ({s:.2f})' for n, s in zip(plan.candidate_features,
                                                           plan.candidate_scores))
        lines.append(f'## {plan.plan_id}: {plan.need.description}')
        lines.append(f'- candidates in screening order: {ranked}')
        for v in (v for v in verifications if v.plan_id == plan.plan_id):
            verdict = 'ACCEPTED' if v.accepted else 'rejected'
            used = sum(len(evidence[e].episode_ids) for e in v.evidence_ids if e in evidence)
            lines.append(f'- {verdict} {v.candidate_id}: {v.reason}; repeats '
                         f'{[round(b, 2) for b in v.baseline_scores]} -> '
                         f'{[round(c, 2) for c in v.candidate_scores]}; evidence '
                         f'{list(v.evidence_ids)} ({used} episodes)')
        lines.append('')
    counts = bag_summary(bag)
    lines.append(f'## Bag: {bag}')
    lines += [f'- {topic}: {n} messages' for topic, n in sorted(counts.items())]
    report = out / 'report.md'
    report.write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines[:8]))
    for line in lines[8:]:
        if line.startswith('- ACCEPTED') or line.startswith('## plan'):
            print(line)
    print(f'\nbag:    {bag}  ({sum(counts.values())} messages; open it in Foxglove or with '
          f'`ros2 bag info`)')
    print(f'report: {report.resolve()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
