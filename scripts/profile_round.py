"""Where one experiment round's time goes: the round's main thread sampled, time per phase.

The experiments compose every node in one process and spin one single-threaded executor, so
the main thread's stack says what a round is doing at any moment. A sampler thread looks at it
every `--period` seconds and charges the sample to the innermost frame of our packages on it
(a scikit-learn fit called by learning counts as learning, pybullet called by the simulator as
the simulator; learning's joblib threads are waited for by that fit), or to the executor's wait
when the thread sits in rclpy waiting for the next callback. Waits are also listed by the
driver or evaluator step that waits (an answer, a result, the start-up handshake, a settling
pause), and a module body being run is charged to imports (once per process: an experiment's
worker pays it in its first round only):

    python scripts/profile_round.py thinking_adaptation --method proposed --seed 1000
    python scripts/profile_round.py feature_adaptation --method fixed --top 25

Sampling costs little (one stack walk per period); the figures are shares of the round's wall
time, printed with the functions seen most often.
"""

from __future__ import annotations

import argparse
import collections
import importlib
import os
import sys
import tempfile
import threading
import time

PACKAGES = {
    'tli_learning': 'learning (fits, cross-validation, novelty)',
    'tli_sim': 'simulator (physics, rendering)',
    'tli_perception': 'perception (feature extraction)',
    'tli_memory': 'memory',
    'tli_thinking': 'thinking',
}
IDLE = 'executor waiting for the next callback'
IMPORTS = 'imports (once per process)'
# driver helpers that only wait: a wait is charged to the step that called them, naming the
# helper; the spinning frames between are passed over
WAIT_HELPERS = {'_pause', 'call', 'call_many', 'settle'}
SPINNING = {'spin_until', 'spin_once', '<lambda>'}


def classify(frame) -> tuple[str, str]:
    """(phase, innermost function of ours) of one stack."""
    innermost = frame
    while frame is not None:
        path = frame.f_code.co_filename.replace(os.sep, '/')
        if frame.f_code.co_name == '<module>' and '/tli_' in path:
            return IMPORTS, _where(frame)
        for package, phase in PACKAGES.items():
            if f'/{package}/' in path:
                return phase, _where(frame)
        if '/tli_common/bag_writer.py' in path or '/tli_bringup/recorder' in path:
            return 'bag recording', _where(frame)
        if '/tli_common/' in path:
            return 'common (conversions, drains, logs)', _where(frame)
        if '/tli_bringup/' in path:
            inner = innermost.f_code.co_filename.replace(os.sep, '/')
            if '/rclpy/' in inner and 'executors' in inner:
                return IDLE, _where(innermost)
            return 'evaluator, drivers, graph set-up', _where(frame)
        frame = frame.f_back
    return 'other', _where(innermost) if innermost is not None else '?'


def waiter(frame) -> str:
    """The driver or evaluator step an executor wait is for: the innermost tli_bringup frame
    that is not a waiting helper, with the helper it called (``settle``, ``call``, ...)."""
    helper = ''
    while frame is not None:
        path = frame.f_code.co_filename.replace(os.sep, '/')
        name = frame.f_code.co_name
        if '/tli_bringup/' in path and name not in SPINNING:
            if name not in WAIT_HELPERS:
                return _where(frame) + (f' -> {helper}' if helper else '')
            helper = name
        frame = frame.f_back
    return '?'


def _where(frame) -> str:
    code = frame.f_code
    path = code.co_filename.replace(os.sep, '/')
    short = '/'.join(path.split('/')[-2:])
    return f'{short}:{code.co_name}'


class Sampler(threading.Thread):
    def __init__(self, period: float) -> None:
        super().__init__(daemon=True)
        self.period = period
        self.phases: collections.Counter[str] = collections.Counter()
        self.functions: collections.Counter[tuple[str, str]] = collections.Counter()
        self.waits: collections.Counter[str] = collections.Counter()
        self.samples = 0
        self._stop_event = threading.Event()
        self._main = threading.main_thread().ident

    def run(self) -> None:
        while not self._stop_event.wait(self.period):
            frame = sys._current_frames().get(self._main)
            if frame is None:
                continue
            phase, where = classify(frame)
            self.phases[phase] += 1
            self.functions[(phase, where)] += 1
            if phase == IDLE:
                self.waits[waiter(frame)] += 1
            self.samples += 1

    def stop(self) -> None:
        self._stop_event.set()
        self.join()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('experiment')
    parser.add_argument('--method', default='proposed')
    parser.add_argument('--seed', type=int, default=1000, help='round seed (index 0)')
    parser.add_argument('--period', type=float, default=0.005, help='[s] between samples')
    parser.add_argument('--top', type=int, default=15, help='functions listed')
    parser.add_argument('--no-bag', action='store_true', help='record no bag')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    module = importlib.import_module(f'tli_bringup.experiments.{args.experiment}')
    with tempfile.TemporaryDirectory() as tmp:
        sampler = Sampler(args.period)
        started = time.monotonic()
        sampler.start()
        try:
            result = module.run_round(args.method, 0, base_seed=args.seed,
                                      bag_dir='' if args.no_bag else tmp)
        finally:
            sampler.stop()
        wall = time.monotonic() - started
    n = max(sampler.samples, 1)
    print(f'{args.experiment} / {args.method}, seed {args.seed}: {wall:.1f} s wall '
          f'(round elapsed_s {result.get("elapsed_s", float("nan")):.1f}), {n} samples')
    for phase, count in sampler.phases.most_common():
        print(f'  {phase:45s} {wall * count / n:8.1f} s  {100 * count / n:5.1f} %')
    print('\nmost seen functions of ours (innermost on the stack):')
    for (phase, where), count in sampler.functions.most_common(args.top):
        print(f'  {100 * count / n:5.1f} %  {where}  [{phase}]')
    if sampler.waits:
        print('\nexecutor waits by the step that waits:')
        for where, count in sampler.waits.most_common(args.top):
            print(f'  {wall * count / n:6.1f} s  {100 * count / n:5.1f} %  {where}')


if __name__ == '__main__':
    main()
