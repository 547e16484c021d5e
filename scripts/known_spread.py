"""How wide are the known categories? Read from a round's bag (the teacher's labels).

The grouping of unexplained observations measures every distance in units of a typical known
category's spread (`tli_thinking.categories.known_spread`: the median over the classes of the
root mean square distance to the class centroid, in the space standardised on the labelled
data). Outlying labelled views (a colour cast, an occlusion) inflate a root mean square; the
median distance to the class median does not move much. The grouping leaves such views out
(`GroupSpace`, `reference_inliers`). Prints the spread with and without them, and per class
the root mean square and the median distance, for the first
`--labelled` labelled episodes of each bag (experiment 2's training episodes).

    python scripts/known_spread.py output/output_adaptation/bags/proposed/round_04 \
        [--features shape size colour] [--labelled 45]
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np
from sklearn.preprocessing import StandardScaler

from tli_common.bag_format import build_typestore
from tli_common.bag_reader import BagReader
from tli_thinking.categories import GroupSpace, known_spread, reference_inliers, spread


def labelled(bag: pathlib.Path, features: list[str], count: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """The first `count` teacher-labelled observations of a bag: (X, labels)."""
    rows, labels = {}, {}
    store = build_typestore()
    with BagReader(bag) as reader:
        topics = ('/tli/observations', '/tli/feedback/label')
        connections = [c for c in reader.connections if c.topic in topics]
        for connection, _, raw in reader.messages(connections=connections):
            m = store.deserialize_cdr(raw, connection.msgtype)
            if connection.topic == '/tli/observations':
                values = {f.name: np.asarray(f.values, dtype=float) for f in m.features}
                if all(n in values for n in features):
                    rows[m.episode_id] = np.concatenate([values[n] for n in features])
            elif m.source in ('', 'teacher'):
                labels.setdefault(m.episode_id, m.label)
    ids = [e for e in labels if e in rows][:count]
    if not ids:
        raise SystemExit(f'{bag}: no labelled observation with {features}')
    return np.vstack([rows[e] for e in ids]), np.array([labels[e] for e in ids])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('bags', nargs='+', type=pathlib.Path)
    parser.add_argument('--features', nargs='+', default=['shape', 'size', 'colour'])
    parser.add_argument('--labelled', type=int, default=45)
    args = parser.parse_args()
    for bag in args.bags:
        X, y = labelled(bag, args.features, args.labelled)
        Z = StandardScaler().fit_transform(X)
        kept = reference_inliers(Z, y)
        print(f'{bag}: {len(y)} labelled, typical spread (rms) {known_spread(Z, y):.2f}; '
              f'as the grouping takes it, without {int(np.sum(~kept))} odd views '
              f'(tli_thinking.categories.reference_inliers): {GroupSpace({}, X, y).typical:.2f}')
        for c in sorted(set(y.tolist())):
            members = Z[y == c]
            median = float(np.median(np.linalg.norm(members - np.median(members, axis=0),
                                                    axis=1)))
            print(f'  {c:12s} n={len(members):3d}  rms {spread(members):.2f}  '
                  f'median distance {median:.2f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
