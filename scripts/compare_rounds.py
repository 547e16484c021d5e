"""Are two runs' round files the same apart from timing and paths? (issue 14: a faster path must
not move the tables)

    python scripts/compare_rounds.py output_before/thinking_adaptation output/thinking_adaptation

Compares every `rounds/<method>/round_NN.json` present in both folders, ignoring the fields that
measure time or name where the run wrote (``elapsed_s``, ``bag``, anything ending in ``_s``), and
prints per round `same` or the first paths that differ. Exit status 1 when any round differs.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from typing import Any

IGNORED = {'elapsed_s', 'bag'}


def _ignored(key: str) -> bool:
    return key in IGNORED or key.endswith('_s')


def differences(a: Any, b: Any, path: str = '') -> list[str]:
    """Paths at which a and b differ (timing and path fields left out)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            if _ignored(key):
                continue
            if key not in a or key not in b:
                out.append(f'{path}/{key} (only in {"second" if key in b else "first"})')
                continue
            out += differences(a[key], b[key], f'{path}/{key}')
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f'{path} (length {len(a)} vs {len(b)})']
        out = []
        for i, (x, y) in enumerate(zip(a, b)):
            out += differences(x, y, f'{path}[{i}]')
        return out
    if a != b and not (a != a and b != b):          # NaN equals NaN here
        return [f'{path}: {a!r} vs {b!r}']
    return []


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('first', type=pathlib.Path)
    parser.add_argument('second', type=pathlib.Path)
    parser.add_argument('--show', type=int, default=3, help='differing paths shown per round')
    args = parser.parse_args()
    first = {p.relative_to(args.first): p for p in args.first.glob('rounds/*/round_*.json')}
    second = {p.relative_to(args.second): p for p in args.second.glob('rounds/*/round_*.json')}
    common = sorted(set(first) & set(second))
    if not common:
        print('no round file is in both folders', file=sys.stderr)
        return 2
    differ = 0
    for rel in common:
        # a round file from before `params` were recorded ran with the defaults
        a, b = ({'params': {}, **json.loads(d[rel].read_text())} for d in (first, second))
        found = differences(a, b)
        differ += bool(found)
        print(f'{rel}: ' + ('same' if not found else
                            f'{len(found)} difference(s): ' + '; '.join(found[:args.show])))
    print(f'{len(common) - differ} of {len(common)} rounds the same')
    return 1 if differ else 0


if __name__ == '__main__':
    sys.exit(main())
