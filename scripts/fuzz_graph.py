"""Fuzz the simulated graph's interfaces (separate node processes) with hypothesis-generated
messages on every topic it subscribes to, every service and every action; prints the calls
made, the node processes that crashed (target 0), the rejections the nodes logged, and the good
records (observations with labels sent afterwards) that did not reach memory (target 0).

    source scripts/env.sh && python scripts/fuzz_graph.py --n 10000 [--seed 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--n', type=int, default=10000)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--domain', type=int, default=200 + os.getpid() % 30)
    parser.add_argument('--keep-logs', default='', help='copy the node logs here')
    args = parser.parse_args()
    from tli_bringup.fuzz import fuzz_graph

    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix='tli_fuzz_') as tmp:
        def progress(k: int) -> None:
            if k % 500 == 0:
                print(f'  {k} messages sent ({time.monotonic() - started:.0f} s)', flush=True)

        report = fuzz_graph(args.n, args.seed, tmp, args.domain, progress)
        if args.keep_logs:
            import shutil
            shutil.copytree(f'{tmp}/logs', args.keep_logs, dirs_exist_ok=True)
    print(f'endpoints fuzzed:        {report.endpoints}')
    print(f'calls made:              {sum(report.calls.values())} '
          f'({", ".join(f"{k} {v}" for k, v in sorted(report.calls.items()))})')
    print(f'unanswered in time:      {sum(report.unanswered.values())} '
          f'{dict(report.unanswered) if report.unanswered else ""}')
    print(f'client-side errors:      {dict(report.client_errors) or 0}')
    print(f'node processes crashed:  {len(report.crashed)} {report.crashed or ""}')
    print(f'rejections logged:       {report.rejections_logged}')
    print(f'good records lost:       {report.good_lost} of {report.good_sent}')
    print(f'time:                    {time.monotonic() - started:.0f} s')
    return 0 if not report.crashed and not report.good_lost else 1


if __name__ == '__main__':
    sys.exit(main())
