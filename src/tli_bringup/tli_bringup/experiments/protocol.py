"""Experiment protocol: N rounds per method, one result file per round with a completion flag.

An interrupted run resumes from the first incomplete round: a round counts as done only when
its file exists and says `"complete": true` (files are written atomically, so a crash leaves
either no file or a whole one). Aggregation writes a Markdown and CSV table, a JSON summary with
one entry per method (the paper's metric names) and PNG plots under output/<experiment>/.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import contextlib
import csv
import json
import math
import os
import pathlib
import sys
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True)
class Metric:
    key: str            # key in the round files and the JSON summary (the paper's name)
    column: str         # short table header, as in the paper
    digits: int = 3


@dataclass(frozen=True)
class Pooled:
    """A rate pooled over the rounds rather than averaged: every round file holds `counts`,
    group -> [hits, shown] (an anomaly kind, say); the summary holds hits / shown per group."""
    key: str            # key in the JSON summary's `pooled`
    counts: str         # key of the counts in the round files
    title: str          # what the rate is, for the tables


@dataclass(frozen=True)
class ExperimentSpec:
    name: str
    title: str
    methods: tuple[str, ...]
    metrics: tuple[Metric, ...]
    paper: Mapping[str, Mapping[str, float]]   # method -> metric key -> the paper's figure
    plots: tuple[tuple[str, str], ...]          # (metric key, png file stem)
    pooled: tuple[Pooled, ...] = ()


class RemoteReport(Protocol):
    """What a remote run of rounds tells the user at its end."""

    def lines(self) -> list[str]: ...


@dataclass(frozen=True)
class RoundTask:
    """One experiment's round function with the run's settings: `task(method, index)` runs a
    round. Plain data, so that a worker process or another machine can run it."""
    experiment: str                     # module of tli_bringup.experiments
    scenario: str
    base_seed: int = 1000
    bag_dir: str = ''                   # '' records no bags
    params: Mapping[str, Mapping[str, Any]] | None = None

    def __call__(self, method: str, index: int) -> Mapping[str, Any]:
        import importlib

        module = importlib.import_module(f'tli_bringup.experiments.{self.experiment}')
        return module.run_round(method, index, scenario=self.scenario,
                                base_seed=self.base_seed, bag_dir=self.bag_dir,
                                params=self.params)


def round_path(out: pathlib.Path, method: str, index: int) -> pathlib.Path:
    return out / 'rounds' / method / f'round_{index:02d}.json'


def round_bag(bag_dir: str | pathlib.Path, method: str, index: int) -> str:
    """Where a round records its events (rosbag2, MCAP): <bag_dir>/<method>/round_NN. A bag an
    interrupted run left there is removed first: the round starts again from nothing."""
    import shutil

    path = pathlib.Path(bag_dir) / method / f'round_{index:02d}'
    if path.exists():
        shutil.rmtree(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return str(path.resolve())


def load_round(path: pathlib.Path) -> dict[str, Any] | None:
    """A complete round's result, or None when missing, partial or unreadable."""
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) and data.get('complete') is True else None


def write_round(path: pathlib.Path, result: Mapping[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix('.json.tmp')
    tmp.write_text(json.dumps({**result, 'complete': True}, indent=2, sort_keys=True))
    os.replace(tmp, path)


class RoundsFailed(RuntimeError):
    """Some rounds raised; the others ran to the end (their files are written)."""

    def __init__(self, failures: Sequence[tuple[str, int, BaseException]]) -> None:
        self.failures = list(failures)
        names = ', '.join(f'{m} {i}: {type(e).__name__}: {e}' for m, i, e in self.failures)
        super().__init__(f'{len(self.failures)} round(s) failed ({names})')


_HELD = contextlib.ExitStack()   # a pool worker's hold on its ROS domain, for its life


def _init_worker(domain_ids, parent: int) -> None:
    """Give every worker process a ROS domain no other round on this machine holds (the
    lock `domains.domain_lease` takes, kept until the process ends; set before rclpy starts
    there), and end it when the runner is gone: a worker the runner no longer reads from (the
    runner was killed) would go on with its round and take that ROS domain from the next
    run."""
    import threading

    from tli_bringup.experiments.domains import domain_lease

    os.environ['ROS_DOMAIN_ID'] = str(_HELD.enter_context(domain_lease(list(domain_ids))))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    def orphaned() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=orphaned, name='orphan-guard', daemon=True).start()


def stop_pool(pool, timeout: float = 5.0) -> None:
    """Cancel the rounds not started and end the workers within `timeout` s (SIGTERM, then
    SIGKILL): a round in progress is lost and runs again on resume (its file is written only
    once complete). ProcessPoolExecutor has no public way to end running workers before
    Python 3.14 (`terminate_workers`), hence its process table."""
    processes = list(getattr(pool, '_processes', {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    deadline = time.monotonic() + timeout
    for proc in processes:
        proc.join(max(0.1, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)


def run_rounds(spec: ExperimentSpec, out: pathlib.Path, rounds: int, methods: Sequence[str],
               run_one: Callable[[str, int], Mapping[str, Any]],
               progress: Callable[[str, int, bool], None] | None = None,
               jobs: int = 1, params: Mapping[str, Mapping[str, Any]] | None = None,
               remote: Callable[..., RemoteReport] | None = None) -> dict[str, list]:
    """Run every missing round; return all complete results per method (round order).

    ``params``: the node parameters `run_one` runs the graph with (`tli_experiment --param`),
    recorded in every round file; a complete round run with other ones is an error, not a
    round to mix into this run's tables.

    With jobs > 1 the missing rounds run in that many worker processes, each on its own ROS
    domain; every round is independent and seeded, so the results do not depend on `jobs`.
    With ``remote`` the missing rounds run elsewhere instead: ``remote(todo=[(method,
    index)], finish=, failed=)`` calls ``finish(method, index, result)`` or ``failed(method,
    index, exc)`` for each and returns what to tell the user (`cluster.run_rounds_ray`: every
    round a Ray task); the round files are the same.
    A round that raises is reported on stderr and the others go on; `RoundsFailed` is raised
    at the end (running again reruns the failed ones). An interrupt (Ctrl-C) stops at once.
    """
    for method in methods:
        if method not in spec.methods:
            raise ValueError(f'{spec.name} has no method {method!r}; it has {spec.methods}')
    params = {node: dict(values) for node, values in (params or {}).items()}
    todo = []
    for method in methods:
        for index in range(rounds):
            done = load_round(round_path(out, method, index))
            if done is None:
                todo.append((method, index))
                continue
            if done.get('params', {}) != params:
                raise ValueError(f'{round_path(out, method, index)} was run with the '
                                 f'parameters {done.get("params", {})}, this run has {params}; '
                                 'give it another --output')
            if progress:
                progress(method, index, True)

    failures: list[tuple[str, int, BaseException]] = []

    def finish(method: str, index: int, result: Mapping[str, Any]) -> None:
        write_round(round_path(out, method, index),
                    {**result, 'round': index, 'method': method, 'params': params})
        if progress:
            progress(method, index, False)

    def failed(method: str, index: int, exc: Exception) -> None:
        failures.append((method, index, exc))
        print(f'{spec.name}: round {index} of {method} failed: {type(exc).__name__}: {exc}',
              file=sys.stderr, flush=True)

    if remote is not None:
        if todo:
            for line in remote(todo=todo, finish=finish, failed=failed).lines():
                print(f'{spec.name}: {line}', flush=True)
    elif jobs <= 1 or len(todo) <= 1:
        for method, index in todo:
            try:
                result = run_one(method, index)
            except Exception as exc:  # noqa: BLE001 - reported, the other rounds go on
                failed(method, index, exc)
                continue
            finish(method, index, result)
    else:
        import concurrent.futures
        import multiprocessing

        from tli_bringup.experiments.domains import block

        domains = block(int(os.environ.get('ROS_DOMAIN_ID', '42')), jobs)
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=jobs, mp_context=multiprocessing.get_context('spawn'),
            initializer=_init_worker, initargs=(domains, os.getpid()))
        try:
            futures = {pool.submit(run_one, method, index): (method, index)
                       for method, index in todo}
            for future in concurrent.futures.as_completed(futures):
                method, index = futures[future]
                try:
                    result = future.result()
                except concurrent.futures.process.BrokenProcessPool:
                    raise
                except Exception as exc:  # noqa: BLE001 - reported, the other rounds go on
                    failed(method, index, exc)
                    continue
                finish(method, index, result)
        except BaseException:   # Ctrl-C, a dead worker: stop the pool now, not after the rest
            stop_pool(pool)
            raise
        pool.shutdown(wait=True)
    if failures:
        raise RoundsFailed(failures)
    results: dict[str, list] = {}
    for method in methods:
        results[method] = [load_round(round_path(out, method, i)) for i in range(rounds)]
    return results


def _stats(values: Sequence[float]) -> tuple[float, float]:
    arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if arr.size == 0:
        return float('nan'), float('nan')
    return float(arr.mean()), float(arr.std(ddof=1)) if arr.size > 1 else 0.0


def summarise(spec: ExperimentSpec, results: Mapping[str, list]) -> dict[str, Any]:
    methods = {}
    for method, rows in results.items():
        entry = {'rounds': len(rows)}
        for metric in spec.metrics:
            mean, std = _stats([row.get(metric.key) for row in rows])
            entry[metric.key] = mean
            entry[f'{metric.key}_std'] = std
        methods[method] = entry
    summary = {'experiment': spec.name, 'title': spec.title, 'methods': methods,
               'paper': {m: dict(v) for m, v in spec.paper.items()}}
    if spec.pooled:
        summary['pooled'] = {p.key: {method: pool_counts(rows, p.counts)
                                     for method, rows in results.items()}
                             for p in spec.pooled}
    return summary


def pool_counts(rows: Sequence[Mapping[str, Any]], key: str) -> dict[str, dict[str, Any]]:
    """group -> {'hits', 'shown', 'rate'} summed over the rounds' `key` counts (rate NaN
    when nothing was shown); a round without them adds nothing."""
    hits: dict[str, int] = {}
    shown: dict[str, int] = {}
    for row in rows:
        for group, (h, n) in (row.get(key) or {}).items():
            hits[group] = hits.get(group, 0) + int(h)
            shown[group] = shown.get(group, 0) + int(n)
    return {g: {'hits': hits[g], 'shown': shown[g],
                'rate': hits[g] / shown[g] if shown[g] else float('nan')}
            for g in sorted(shown)}


def results_lines(spec: ExperimentSpec, summary: Mapping[str, Any]) -> list[str]:
    """A summary's table (mean and standard deviation over rounds) and the paper's, as
    Markdown lines (a run's results.md and the repository's RESULTS.md)."""
    rounds = max((e['rounds'] for e in summary['methods'].values()), default=0)
    lines = [f'Rounds per method: {rounds} (mean, with the standard deviation over rounds in '
             'parentheses).', '',
             '| Method | ' + ' | '.join(m.column for m in spec.metrics) + ' |',
             '|---|' + '---|' * len(spec.metrics)]
    ran = summary['methods']
    order = [m for m in spec.methods if m in ran] + [m for m in ran if m not in spec.methods]
    for method in order:
        entry = ran[method]
        cells = [f'{entry[m.key]:.{m.digits}f} ({entry[m.key + "_std"]:.{m.digits}f})'
                 for m in spec.metrics]
        lines.append(f'| {method} | ' + ' | '.join(cells) + ' |')
    for pooled in spec.pooled:
        table = summary.get('pooled', {}).get(pooled.key, {})
        groups = sorted({g for counts in table.values() for g in counts})
        if not groups:
            continue
        lines += ['', f'{pooled.title}, pooled over the rounds (hits / shown):', '',
                  '| Method | ' + ' | '.join(groups) + ' |', '|---|' + '---|' * len(groups)]
        for method in order:
            counts = table.get(method)
            if not counts:
                continue
            cells = [f'{counts[g]["rate"]:.3f} ({counts[g]["hits"]}/{counts[g]["shown"]})'
                     if g in counts else '-' for g in groups]
            lines.append(f'| {method} | ' + ' | '.join(cells) + ' |')
    lines += ['', "The paper's table, for comparison:", '',
              '| Method | ' + ' | '.join(m.column for m in spec.metrics) + ' |',
              '|---|' + '---|' * len(spec.metrics)]
    for method, figures in spec.paper.items():
        cells = [f'{figures[m.key]:.{m.digits}f}' if m.key in figures else '-'
                 for m in spec.metrics]
        lines.append(f'| {method} (paper) | ' + ' | '.join(cells) + ' |')
    return lines


def write_outputs(spec: ExperimentSpec, out: pathlib.Path, summary: Mapping[str, Any],
                  results: Mapping[str, list]) -> list[pathlib.Path]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    path = out / 'summary.json'
    path.write_text(json.dumps(summary, indent=2, sort_keys=True))
    written.append(path)

    path = out / 'results.csv'
    with path.open('w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(['method', 'rounds'] + [c for m in spec.metrics
                                                for c in (m.key, f'{m.key}_std')])
        for method, entry in summary['methods'].items():
            writer.writerow([method, entry['rounds']] + [
                f'{entry[c]:.6f}' for m in spec.metrics for c in (m.key, f'{m.key}_std')])
    written.append(path)

    path = out / 'rounds.csv'
    with path.open('w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(['method', 'round', 'seed'] + [m.key for m in spec.metrics])
        for method, rows in results.items():
            for row in rows:
                writer.writerow([method, row['round'], row.get('seed', '')]
                                + [row.get(m.key) for m in spec.metrics])
    written.append(path)

    lines = [f'# {spec.title}', ''] + results_lines(spec, summary)
    path = out / 'results.md'
    path.write_text('\n'.join(lines) + '\n')
    written.append(path)

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    names = list(summary['methods'])
    for key, stem in spec.plots:
        metric = next(m for m in spec.metrics if m.key == key)
        fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
        means = [summary['methods'][n][key] for n in names]
        stds = [summary['methods'][n][key + '_std'] for n in names]
        ax.bar(names, means, yerr=stds, capsize=4, color='#4C72B0', label='this run')
        paper = [(n, spec.paper[n][key]) for n in names if key in spec.paper.get(n, {})]
        if paper:
            ax.scatter([n for n, _ in paper], [v for _, v in paper], marker='D',
                       color='#DD8452', zorder=3, label='paper')
        ax.set_ylabel(metric.column)
        ax.set_title(f'{spec.title}\n{metric.key.replace("_", " ")}', fontsize=9)
        ax.legend(fontsize=8, loc='upper left')
        fig.tight_layout()
        path = out / f'{stem}.png'
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written
