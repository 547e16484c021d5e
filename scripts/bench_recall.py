"""Recall latency of the memory node's knowledge store at 10k and 100k stored events.

Fills a KnowledgeStore (the core the memory node answers Recall from) with a mix of events
(plans, evidence, verifications, routine executions, action steps) and observations, then
times the queries Recall makes. Prints the median and 95th percentile per query and size.

Then the durable K_t: the same mix as real serialized tli_msgs messages through the journal
(serialize, append + commit, ingest, as the memory node does per received message): ingest
rate, journal size on disk, restart time (replay into a fresh store) and the latency of the
related-records recall (shared inputs, shared outputs, executions by goal / actions).

    source scripts/env.sh && python scripts/bench_recall.py [--sizes 10000 100000]
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import tempfile
import time

import numpy as np

from tli_common.features import FeatureSet
from tli_memory.store import EventKind, KnowledgeStore

KINDS = (EventKind.ACTION_STEP, EventKind.ACTION_STEP, EventKind.ACTION_STEP,
         EventKind.EXECUTION, EventKind.EVIDENCE, EventKind.PLAN, EventKind.VERIFICATION)


def fill(events: int, seed: int = 0) -> KnowledgeStore:
    rng = np.random.default_rng(seed)
    store = KnowledgeStore()
    for i in range(events // 10):   # one observation (with a label) per ten events
        features = {'f0': np.array([float(i)]), 'f1': rng.normal(size=3)}
        store.add_observation(FeatureSet(episode_id=f'e{i}', stamp_ns=i, features=features))
        store.add_label(f'e{i}', f'c{i % 4}', i)
    for i in range(events):
        kind = KINDS[i % len(KINDS)]
        store.add_event(kind, f'{kind.value}-{i}', plan_id=f'p{i % 200}', stamp_ns=i)
    return store


def timed(query, repeats: int) -> tuple[float, float]:
    samples = []
    for _ in range(repeats):
        started = time.perf_counter()
        query()
        samples.append((time.perf_counter() - started) * 1e3)
    samples.sort()
    return statistics.median(samples), samples[int(0.95 * (len(samples) - 1))]


def messages(events: int, seed: int = 0) -> list[tuple[str, str, object]]:
    """(topic, msgtype, message) of the same mix as fill, as the memory node receives them."""
    from tli_msgs.msg import (ActionStep, Evidence, ExecutedStep, Feature, LabelFeedback,
                              LearningPlan, Observation, RoutineExecution, RoutineStep,
                              VerificationResult)

    from tli_common import topics

    rng = np.random.default_rng(seed)
    out = []
    act, sense = RoutineStep.KIND_ACT, RoutineStep.KIND_SENSE
    for i in range(events // 10):
        msg = Observation(episode_id=f'e{i}', features=[
            Feature(name='f0', values=[float(i)]), Feature(name='f1', values=rng.normal(size=3))])
        msg.header.stamp.nanosec = i
        out.append((topics.OBSERVATIONS, 'tli_msgs/msg/Observation', msg))
        out.append((topics.LABELS, 'tli_msgs/msg/LabelFeedback',
                    LabelFeedback(episode_id=f'e{i}', label=f'c{i % 4}')))
    for i in range(events):
        kind, plan = KINDS[i % len(KINDS)], f'p{i % 200}'
        if kind is EventKind.ACTION_STEP:
            out.append((topics.ACTION_STEPS, 'tli_msgs/msg/ActionStep', ActionStep(
                execution_id=f'x{i // 7}', index=i % 7, action=f'press:b{i % 5}', routine=plan,
                success=True)))
        elif kind is EventKind.EXECUTION:
            actions = [(f'press:b{(i + k) % 5}', act) for k in range(3)] + [('observe', sense)]
            out.append((topics.EXECUTIONS, 'tli_msgs/msg/RoutineExecution', RoutineExecution(
                execution_id=f'x{i}', routine=plan, goal=f'g{i % 10}', success=True,
                steps=[ExecutedStep(action=a, kind=k, outcome='done') for a, k in actions])))
        elif kind is EventKind.EVIDENCE:
            out.append((topics.EVIDENCE, 'tli_msgs/msg/Evidence', Evidence(
                evidence_id=f'ev{i}', plan_id=plan, episode_ids=[f'e{i % 100}'])))
        elif kind is EventKind.PLAN:
            out.append((topics.PLANS, 'tli_msgs/msg/LearningPlan',
                        LearningPlan(plan_id=plan, strategy='s')))
        else:
            out.append((topics.VERIFICATIONS, 'tli_msgs/msg/VerificationResult',
                        VerificationResult(candidate_id=f'c{i}', plan_id=plan)))
    return out


def _rss_mb() -> float:
    for line in pathlib.Path('/proc/self/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024
    return float('nan')


def _rss_live(size: int) -> float:
    """RSS of a process holding K_t as the live node does (messages received and kept)."""
    from tli_memory.memory_node import ingest

    from rclpy.serialization import serialize_message

    store = KnowledgeStore()
    for _, msgtype, msg in messages(size):
        ingest(store, msg, serialize_message(msg), msgtype)
    return _rss_mb()


def _rss_restarted(snapshot: str) -> float:
    """RSS of a process that restarted from the snapshot and answered a recall of everything
    (the lazy payloads deserialized)."""
    from tli_memory.snapshot import payload, read_snapshot

    store = read_snapshot(snapshot).store
    for record in store.observations().records:
        payload(record)
    return _rss_mb()


def bench_durable(size: int, repeats: int, directory: pathlib.Path) -> None:
    """Journal ingest, size, restart and related recall for one size."""
    from rclpy.serialization import serialize_message

    from tli_memory.journal import Journal
    from tli_memory.memory_node import execution_actions, execution_goal, ingest, replay

    received = messages(size)
    path = directory / f'k_{size}.sqlite'
    store = KnowledgeStore()
    with Journal(path) as journal:
        started = time.perf_counter()
        for topic, msgtype, msg in received:      # as the memory node does
            data = serialize_message(msg)
            journal.append(topic, msgtype, data, time.time_ns())
            ingest(store, msg, data, msgtype)
        ingest_s = time.perf_counter() - started
    disk = sum(p.stat().st_size for p in directory.glob(f'{path.name}*'))
    print(f'{size:>8} {"ingest: " + f"{len(received)} messages":<44} '
          f'{len(received) / ingest_s:>10.0f} msg/s  ({ingest_s:.1f} s)')
    print(f'{size:>8} {"journal size on disk":<44} {disk / 1e6:>10.1f} MB')
    samples = []
    for _ in range(3):
        started = time.perf_counter()
        with Journal(path) as journal:
            restored_store = KnowledgeStore()
            restored, skipped = replay(restored_store, journal.replay())
        samples.append(time.perf_counter() - started)
        assert restored == len(received) and not skipped
    assert restored_store.totals() == store.totals()
    print(f'{size:>8} {"restart: replay into a fresh store (3 runs)":<44} '
          f'{statistics.median(samples):>10.2f} s median, {max(samples):.2f} s max')

    from tli_memory.snapshot import read_snapshot, write_snapshot
    snapshot = directory / f'k_{size}.sqlite.snapshot'
    started = time.perf_counter()
    snapshot_size = write_snapshot(snapshot, store, len(received))
    print(f'{size:>8} {"snapshot: write (the node does it every 20k)":<44} '
          f'{time.perf_counter() - started:>10.2f} s, {snapshot_size / 1e6:.1f} MB')
    samples = []
    for _ in range(3):
        started = time.perf_counter()
        with Journal(path) as journal:
            loaded = read_snapshot(snapshot)
            replay(loaded.store, journal.replay(loaded.seq))     # the tail: nothing here
        samples.append(time.perf_counter() - started)
    assert loaded.store.totals() == store.totals()
    print(f'{size:>8} {"restart: snapshot + journal tail (3 runs)":<44} '
          f'{statistics.median(samples):>10.2f} s median, {max(samples):.2f} s max')
    import multiprocessing
    context = multiprocessing.get_context('spawn')
    with context.Pool(1) as pool:
        live = pool.apply(_rss_live, (size,))
    with context.Pool(1) as pool:
        restarted = pool.apply(_rss_restarted, (str(snapshot),))
    print(f'{size:>8} {"RSS: live store / restarted from snapshot":<44} '
          f'{live:>7.0f} MB / {restarted:.0f} MB ({restarted / live:.2f}x)')

    kw = {'goal_of': execution_goal, 'actions_of': execution_actions}
    started = time.perf_counter()
    store.related(['f1'], [0.0, 0.0, 0.0], max_results=20)
    print(f'{size:>8} {"related, first query (stacks the matrix)":<44} '
          f'{(time.perf_counter() - started) * 1e3:>10.3f}')
    queries = {
        'related: shared inputs f1, closest 20': lambda: store.related(
            ['f1'], [0.1, -0.2, 0.3], max_results=20),
        'related: shared inputs f0+f1, all': lambda: store.related(
            ['f0', 'f1'], [5.0, 0.1, -0.2, 0.3]),
        'related: shared outputs (one label)': lambda: store.related(query_labels=['c1']),
        'related: label + inputs, closest 20': lambda: store.related(
            ['f1'], [0.1, -0.2, 0.3], query_labels=['c1'], max_results=20),
        'related: executions by goal': lambda: store.related(goal='g3', **kw),
        'related: executions by actions': lambda: store.related(
            query_actions=['press:b1', 'press:b3'], **kw),
        'related: executions by goal + actions, last 50': lambda: store.related(
            goal='g3', query_actions=['press:b3'], max_results=50, **kw),
    }
    for name, query in queries.items():
        median, p95 = timed(query, repeats)
        print(f'{size:>8} {name:<44} {median:>10.3f} {p95:>8.3f}')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[10_000, 100_000])
    parser.add_argument('--repeats', type=int, default=50)
    parser.add_argument('--no-durable', action='store_true',
                        help='only the in-memory recall figures')
    args = parser.parse_args(argv)
    print(f'{"events":>8} {"query":<44} {"median ms":>10} {"p95 ms":>8}')
    for size in args.sizes:
        started = time.perf_counter()
        store = fill(size)
        fill_s = time.perf_counter() - started
        n_obs = size // 10
        queries = {
            'events of one plan (evidence)': lambda: store.events(EventKind.EVIDENCE, 'p7'),
            'last 50 executions of one routine': lambda: store.events(EventKind.EXECUTION,
                                                                      'p3', 50),
            'all verifications': lambda: store.events(EventKind.VERIFICATION),
            '10 observations by episode id': lambda: store.observations(
                [f'e{i}' for i in range(0, n_obs, max(1, n_obs // 10))]),
            'all labelled observations': lambda: store.observations(labelled_only=True),
            'totals': store.totals,
        }
        for name, query in queries.items():
            median, p95 = timed(query, args.repeats)
            print(f'{size:>8} {name:<44} {median:>10.3f} {p95:>8.3f}')
        print(f'{size:>8} {"(filling the store took " + f"{fill_s:.1f} s)":<44}')
    if args.no_durable:
        return 0
    print()
    print('durable K_t (journal in a temporary directory)')
    print(f'{"events":>8} {"measure":<44} {"median ms":>10} {"p95 ms":>8}')
    with tempfile.TemporaryDirectory(prefix='bench_recall_') as directory:
        for size in args.sizes:
            bench_durable(size, args.repeats, pathlib.Path(directory))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
