"""Where one experiment round's time goes: a round under cProfile, time per phase.

The experiments compose every node in one process and spin one single-threaded executor, so a
deterministic profile of the main thread sees every callback (learning's fits run in joblib
threads that the caller waits for: their time shows under the fit that waits). Phases are
the packages and modules the time is spent in (inclusive time of the outermost frame of each,
so a fit called from learning's service counts once, as learning):

    python scripts/profile_round.py thinking_adaptation --method proposed --seed 1000
    python scripts/profile_round.py feature_adaptation --method fixed --top 25

cProfile's own overhead inflates Python-heavy phases (roughly 1.3-2x); the shares are the
figure to read, the wall time without the profiler is in the round file's `elapsed_s`.
"""

from __future__ import annotations

import argparse
import cProfile
import importlib
import os
import pstats
import tempfile
import time

# phase: substrings of the file path of a frame (first match wins, in this order)
PHASES = (
    ('graph start-up and shutdown', ('tli_bringup/graph.py:composed_graph',)),
    ('learning (fits, cross-validation, novelty)', ('tli_learning/',)),
    ('simulator (physics, rendering)', ('tli_sim/',)),
    ('perception (feature extraction)', ('tli_perception/',)),
    ('memory', ('tli_memory/',)),
    ('thinking', ('tli_thinking/',)),
    ('bag recording', ('tli_common/bag.py', 'tli_bringup/recorder')),
    ('evaluator and drivers', ('tli_bringup/',)),
)


def _phase(filename: str) -> str | None:
    for name, needles in PHASES:
        if any(n.split(':')[0] in filename for n in needles):
            return name
    return None


def phase_times(stats: pstats.Stats) -> dict[str, float]:
    """Inclusive seconds per phase, counting a function only where no caller of the same phase
    is on the stack (its callers' phases differ): the outermost frames of each phase."""
    out: dict[str, float] = {}
    for (filename, _, _), (_, _, _, cumulative, callers) in stats.stats.items():
        phase = _phase(filename)
        if phase is None:
            continue
        # the share of this function's time reached from callers of another phase
        outer = sum(ct for (cfile, _, _), (_, _, _, ct) in callers.items()
                    if _phase(cfile) != phase)
        total_ct = sum(ct for (_, _, _, ct) in callers.values()) or cumulative
        if total_ct > 0:
            out[phase] = out.get(phase, 0.0) + cumulative * outer / total_ct
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('experiment')
    parser.add_argument('--method', default='proposed')
    parser.add_argument('--seed', type=int, default=1000, help='round seed (index 0)')
    parser.add_argument('--top', type=int, default=15, help='functions listed by own time')
    parser.add_argument('--no-bag', action='store_true', help='record no bag')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    module = importlib.import_module(f'tli_bringup.experiments.{args.experiment}')
    with tempfile.TemporaryDirectory() as tmp:
        profiler = cProfile.Profile()
        started = time.monotonic()
        profiler.enable()
        result = module.run_round(args.method, 0, base_seed=args.seed,
                                  bag_dir='' if args.no_bag else tmp)
        profiler.disable()
        wall = time.monotonic() - started
    stats = pstats.Stats(profiler)
    phases = phase_times(stats)
    print(f'{args.experiment} / {args.method}, seed {args.seed}: {wall:.1f} s under the '
          f'profiler (round file elapsed_s {result.get("elapsed_s", float("nan")):.1f})')
    for name, seconds in sorted(phases.items(), key=lambda kv: -kv[1]):
        print(f'  {name:45s} {seconds:8.1f} s  {100 * seconds / wall:5.1f} %')
    rest = wall - sum(phases.values())
    print(f'  {"waits, ROS transport, other":45s} {rest:8.1f} s  {100 * rest / wall:5.1f} %')
    print(f'\ntop {args.top} functions by own time:')
    stats.sort_stats('tottime').print_stats(args.top)


if __name__ == '__main__':
    main()
