"""Recall latency of the memory node's knowledge store at 10k and 100k stored events.

Fills a KnowledgeStore (the core the memory node answers Recall from) with a mix of events
(plans, evidence, verifications, routine executions, action steps) and observations, then
times the queries Recall makes. Prints the median and 95th percentile per query and size.

    source scripts/env.sh && python scripts/bench_recall.py [--sizes 10000 100000]
"""

from __future__ import annotations

import argparse
import statistics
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[10_000, 100_000])
    parser.add_argument('--repeats', type=int, default=50)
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
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
