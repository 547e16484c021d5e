"""How long memory_node (a separate process, as `ros2 run` starts it) takes to exit after SIGTERM
right after a burst: 5,000 observations and labels (half malformed, as in
tests/memory/test_memory_burst.py), all of them ingested, then the stop signal. Prints each
trial's exit time and the slowest; a node that has not exited after --patience seconds is
reported and killed.

    source scripts/env.sh && python scripts/bench_node_stop.py [--trials 25] [--patience 30]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'tests'))

from memory.test_memory_burst import _burst, GOOD, start_memory  # noqa: E402
from rosgraph import RosGraph  # noqa: E402
from tli_msgs.srv import Recall  # noqa: E402


def trial(log: pathlib.Path, patience: float) -> float | None:
    """Seconds from SIGTERM to exit, None if it did not exit within `patience`."""
    graph = RosGraph()
    proc, pubs, recall = start_memory(graph, log)
    try:
        for kind, msg in _burst():
            pubs[kind].publish(msg)
        good = [f'good-{i:05d}' for i in range(GOOD)]
        request = Recall.Request(kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=good,
                                 labelled_only=True, without_features=True)
        deadline = time.monotonic() + 60.0
        while len(graph.call(recall, request, 30.0).episode_ids) < GOOD:
            if time.monotonic() > deadline:
                raise RuntimeError(f'the burst was not ingested in 60 s (log: {log})')
            graph.spin_for(0.5)
        signalled = time.monotonic()
        proc.terminate()
        try:
            proc.wait(patience)
            return time.monotonic() - signalled
        except subprocess.TimeoutExpired:
            return None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        graph.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--trials', type=int, default=25)
    parser.add_argument('--patience', type=float, default=30.0)
    args = parser.parse_args()
    times = []
    with tempfile.TemporaryDirectory(prefix='tli_stop_') as tmp:
        for i in range(args.trials):
            took = trial(pathlib.Path(tmp) / f'memory_{i}.log', args.patience)
            times.append(took)
            print(f'trial {i}: ' + (f'exited {took:.2f} s after SIGTERM' if took is not None
                                    else f'NOT exited after {args.patience:.0f} s (killed)'),
                  flush=True)
    stuck = sum(t is None for t in times)
    done = [t for t in times if t is not None]
    print(f'{args.trials} trials: {stuck} did not exit; slowest exit '
          f'{max(done):.2f} s, {sum(t > 1.0 for t in done)} took over 1 s' if done else
          f'{args.trials} trials: none exited')
    return 1 if stuck else 0


if __name__ == '__main__':
    sys.exit(main())
