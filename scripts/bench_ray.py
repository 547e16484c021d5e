"""Rounds on Ray against a `--jobs` pool, on this machine: wall time, Ray's cost per round, and
what that cost means for a cluster.

Runs `tli_experiment feature_adaptation routine_adaptation --rounds N --no-bags` (every
method: the shortest rounds, where overhead shows) once with `--jobs J` and once with `--ray`
(a local Ray instance of this machine's CPUs), checks that the round files are the same
(`scripts/compare_rounds.py`), and prints both wall times, the Ray run's own figures (its
start, per round the time on the worker beside the round, and the time from the round's end to
the driver), and the projection for `--machines` machines of `--cores` cores: the rounds'
time (measured here for experiments 1 and 3, `--other-round-seconds` for the rest) over the
cluster's round slots, plus the measured overhead per round and the start.

    python scripts/bench_ray.py
    python scripts/bench_ray.py --rounds 2 --other-round-seconds 12021 --other-rounds 300
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXPERIMENTS = ['feature_adaptation', 'routine_adaptation']


def run(output: pathlib.Path, rounds: int, tail: list[str]) -> tuple[float, str]:
    command = ['tli_experiment', *EXPERIMENTS, '--rounds', str(rounds), '--no-bags',
               '--output', str(output), *tail]
    started = time.monotonic()
    done = subprocess.run(command, capture_output=True, text=True)
    wall = time.monotonic() - started
    if done.returncode != 0:
        sys.exit(f'{" ".join(command)} exited {done.returncode}:\n{done.stdout[-3000:]}'
                 f'{done.stderr[-3000:]}')
    return wall, done.stdout + done.stderr


def round_seconds(output: pathlib.Path) -> list[float]:
    return [json.loads(p.read_text())['elapsed_s']
            for name in EXPERIMENTS for p in (output / name / 'rounds').glob('*/round_*.json')]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rounds', type=int, default=2, help='rounds of every method')
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--machines', type=int, default=8)
    parser.add_argument('--cores', type=int, default=2, help='cores (round slots) per machine')
    parser.add_argument('--other-round-seconds', type=float, default=0.0,
                        help="the other experiments' rounds' time in all (s, one round per "
                        'core), for the projection')
    parser.add_argument('--other-rounds', type=int, default=0,
                        help='how many rounds that is')
    parser.add_argument('--full-rounds', type=int, default=30,
                        help='rounds of every method of experiments 1 and 3 in the projection')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    folder = pathlib.Path(tempfile.mkdtemp(prefix='tli_bench_ray_'))
    jobs_wall, _ = run(folder / 'jobs', args.rounds, ['--jobs', str(args.jobs)])
    ray_wall, text = run(folder / 'ray', args.rounds, ['--ray'])
    for name in EXPERIMENTS:
        same = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'compare_rounds.py'),
                               str(folder / 'jobs' / name), str(folder / 'ray' / name)],
                              capture_output=True, text=True)
        print(f'{name}: {same.stdout.strip().splitlines()[-1]}')
        if same.returncode != 0:
            print(same.stdout)
            return 1
    ready = float(re.search(r'Ray: .* ready in ([\d.]+) s', text).group(1))
    closed = float(re.search(r'Ray: session closed in ([\d.]+) s', text).group(1))
    figures = [tuple(map(float, m)) for m in re.findall(
        r'Ray: per round ([\d.]+) s on the worker beside the round itself, ([\d.]+) s from '
        r'its end', text)]
    seconds = round_seconds(folder / 'ray')
    n = len(seconds)
    start = ready + closed
    per_round = sum(f[0] + f[1] for f in figures) / len(figures)
    print(f'{n} rounds (experiments 1 and 3, every method, {args.rounds} each), this machine '
          f'({os.cpu_count()} CPUs):')
    print(f'  --jobs {args.jobs}: {jobs_wall:.1f} s wall')
    print(f'  --ray (local): {ray_wall:.1f} s wall, {100 * (ray_wall / jobs_wall - 1):+.1f} %')
    print(f'  Ray: start and shutdown {start:.2f} s (once per run); per round '
          f'{per_round:.3f} s (on the worker beside the round, and back to the driver)')
    print(f'  rounds themselves: mean {sum(seconds) / n:.1f} s')
    # the projection: every round's time over the cluster's slots, plus Ray's own
    scale = args.full_rounds / args.rounds
    work = sum(seconds) * scale + args.other_round_seconds
    count = round(n * scale) + args.other_rounds
    slots = args.machines * args.cores
    total = work / slots + count * per_round / slots + start
    print(f'projection, {count} rounds on {args.machines} machines x {args.cores} cores '
          f'({slots} slots): ({work:.0f} s of rounds + {count} x {per_round:.3f} s) / {slots} '
          f'+ {start:.2f} s start = {total:.0f} s = {total / 60:.1f} min (plus what the '
          "experiments' ends leave idle, at most the longest round each)")
    return 0


if __name__ == '__main__':
    sys.exit(main())
