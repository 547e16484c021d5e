"""Where experiment 4's test selections failed, from its round files (no ground truth needed).

    python scripts/thinking_failures.py output/thinking_adaptation [--method proposed]

Per method: per kind of need, the test selections that led to a verified update out of all, the
repeated errors (a failed selection of a (source, scope) that had failed before for that kind in
the round) with their round, problem and verdict, and how often each category criterion was
among a failed category selection's reasons (its last verdict's: with several groups, the last
one rejected). Also the mean repeat rate over rounds (the table's figure) and the widened
pools' sizes (related records per widened selection).
"""

from __future__ import annotations

import argparse
import collections
import math
import pathlib
import re
import sys

import numpy as np

from tli_bringup.experiments.protocol import load_round

CRITERION = re.compile(r'([a-z_]+) [-+0-9.]+ vs [-+0-9.]+')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('folder', type=pathlib.Path,
                        help="an experiment's output folder (holding rounds/<method>/)")
    parser.add_argument('--method', default='', help='only this method')
    args = parser.parse_args()
    methods = sorted(p.name for p in (args.folder / 'rounds').glob('*') if p.is_dir())
    if args.method:
        methods = [m for m in methods if m == args.method]
    if not methods:
        print(f'no round files under {args.folder / "rounds"}', file=sys.stderr)
        return 1
    for method in methods:
        rounds = []
        for path in sorted((args.folder / 'rounds' / method).glob('round_*.json')):
            data = load_round(path)
            if data is not None:
                rounds.append(data)
        print(f'== {method}: {len(rounds)} complete rounds')
        useful: dict[str, list[int]] = collections.defaultdict(lambda: [0, 0])
        criteria: collections.Counter[str] = collections.Counter()
        repeats, related = [], []
        for data in rounds:
            for problem in data['problems']:
                if problem['phase'] != 'test':
                    continue
                for s in problem['selections']:
                    useful[problem['kind']][0] += bool(s['useful'])
                    useful[problem['kind']][1] += 1
                    if s['scope']:
                        related.append(s['related'])
                    if not s['useful'] and problem['kind'] == 'outputs':
                        criteria.update(set(CRITERION.findall(s['reason'])))
                    if s.get('repeated_error'):
                        repeats.append((data['round'], problem['problem'], problem['kind'],
                                        s['source'], s['scope'] or 'direct', s['reason']))
        for kind, (good, total) in sorted(useful.items()):
            print(f'  {kind}: {good}/{total} test selections useful')
        rates = [d['repeated_error_rate'] for d in rounds
                 if math.isfinite(d['repeated_error_rate'])]
        print(f'  repeated errors: {len(repeats)}; repeat rate (mean over rounds) '
              f'{np.mean(rates) if rates else float("nan"):.4f}')
        for r, p, kind, source, scope, reason in repeats:
            print(f'    round {r:2d} problem {p:2d} {kind}: {source} / {scope}: {reason[:100]}')
        if criteria:
            print('  failed category selections by criterion: '
                  + ', '.join(f'{c} {n}' for c, n in criteria.most_common()))
        if related:
            print(f'  widened test selections: {len(related)}, related records median '
                  f'{np.median(related):.0f}, max {max(related)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
