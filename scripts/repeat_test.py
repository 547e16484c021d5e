"""Run one test (or several) N times, each in a fresh pytest process with its own ROS domain;
prints each run's outcome and the count that passed (flakiness shows, it is not retried away).

    source scripts/env.sh && python scripts/repeat_test.py \\
        tests/graph/test_graph_loop.py::test_graph_as_separate_processes --n 20
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('tests', nargs='+', help='pytest node ids')
    parser.add_argument('--n', type=int, default=20)
    args = parser.parse_args()
    passed = 0
    for run in range(args.n):
        env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
               'TLI_TEST_DOMAIN_ID': str(160 + (os.getpid() + 3 * run) % 60)}
        started = time.monotonic()
        result = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                                 *args.tests], env=env, capture_output=True, text=True)
        ok = result.returncode == 0
        passed += ok
        last = (result.stdout.strip().splitlines() or [''])[-1]
        print(f'run {run + 1:>3}/{args.n}: {"passed" if ok else "FAILED"} in '
              f'{time.monotonic() - started:.0f} s ({last})', flush=True)
        if not ok:
            print(result.stdout[-3000:], flush=True)
    print(f'{passed} of {args.n} runs passed')
    return 0 if passed == args.n else 1


if __name__ == '__main__':
    sys.exit(main())
