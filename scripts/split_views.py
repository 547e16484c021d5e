"""Which instances split a category group? Read from a round's bag (no ground truth).

For every category verdict in the bag that failed view consistency (or, with ``--all``, every
category verdict), prints the group's instances whose views are not all in the group: each
view's novelty over the open-set threshold, whether another published group of the same plan
holds it, and a feature's values for the views in and out (``--feature``, default colour).

    python scripts/split_views.py output/thinking_adaptation/bags/proposed/round_03
"""

from __future__ import annotations

import argparse
import collections
import pathlib

import numpy as np

from tli_common.bag_format import build_typestore
from tli_common.bag_reader import BagReader

TOPICS = ('/tli/observations', '/tli/thinking/evidence', '/tli/learning/candidate',
          '/tli/thinking/verification', '/tli/thinking/open_set')
OP_ADD_OUTPUTS = 2


def read(bag: pathlib.Path):
    observations, evidence, candidates, verdicts, novelty = {}, [], {}, [], {}
    store = build_typestore()
    with BagReader(bag) as reader:
        connections = [c for c in reader.connections if c.topic in TOPICS]
        for connection, _, raw in reader.messages(connections=connections):
            m = store.deserialize_cdr(raw, connection.msgtype)
            if connection.topic == '/tli/observations':
                observations[m.episode_id] = {f.name: np.asarray(f.values) for f in m.features}
            elif connection.topic == '/tli/thinking/evidence':
                evidence.append(m)
            elif connection.topic == '/tli/learning/candidate':
                candidates[m.candidate_id] = m
            elif connection.topic == '/tli/thinking/verification':
                verdicts.append(m)
            else:
                for e, score in zip(m.episode_ids, m.novelty_scores):
                    novelty[e] = score / m.threshold if m.threshold > 0 else float('nan')
    return observations, evidence, candidates, verdicts, novelty


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('bag', type=pathlib.Path)
    parser.add_argument('--feature', default='colour')
    parser.add_argument('--all', action='store_true', help='every category verdict')
    args = parser.parse_args()
    observations, evidence, candidates, verdicts, novelty = read(args.bag)
    first_of = {}                      # other view -> the episode it shows again
    for e in evidence:
        first_of.update({a: b for a, b in zip(e.episode_ids, e.revisit_of) if b})
    views = collections.defaultdict(list)
    for again, first in first_of.items():
        views[first].append(again)
    groups = collections.defaultdict(list)
    for c in candidates.values():
        if c.operation == OP_ADD_OUTPUTS:
            groups[c.plan_id].append(c)

    def instance(e: str) -> str:
        seen = set()
        while e in first_of and e not in seen:
            seen.add(e)
            e = first_of[e]
        return e

    def values(e: str) -> str:
        v = observations.get(e, {}).get(args.feature)
        return 'n/a' if v is None else np.array2string(v, precision=2)

    for v in verdicts:
        candidate = candidates.get(v.candidate_id)
        if candidate is None or candidate.operation != OP_ADD_OUTPUTS:
            continue
        criteria = dict(zip(v.criteria, zip(v.criterion_values, v.criterion_passed)))
        if 'view_consistency' not in criteria:
            continue
        if not args.all and criteria['view_consistency'][1]:
            continue
        members = set(candidate.episode_ids)
        others = {e for g in groups[v.plan_id] if g.candidate_id != candidate.candidate_id
                  for e in g.episode_ids}
        keys = sorted({instance(e) for e in members})
        print(f'{v.candidate_id}: {"accepted" if v.accepted else "rejected"}, view consistency '
              f'{criteria["view_consistency"][0]:.3f}, {len(keys)} instances ({v.reason[:90]})')
        for k in keys:
            every = [k] + views.get(k, [])
            out = [e for e in every if e not in members]
            if not out:
                continue
            for e in every:
                where = ('in' if e in members else
                         'another group' if e in others else 'no published group')
                print(f'  {k}  {e}  {where:18s}  novelty {novelty.get(e, float("nan")):.2f}  '
                      f'{args.feature} {values(e)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
