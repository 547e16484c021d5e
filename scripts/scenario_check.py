"""Offline check of a scenario's difficulty: accuracy of each feature set on the world's data.

Runs the world, perception and learning cores directly (no ROS) with the experiment's protocol
sizes: a random forest trained on `train` labelled episodes, tested on `test` fresh ones, over
several seeds. Used when writing scenarios (e.g. to see that X_0 alone is not enough).

    python scripts/scenario_check.py feature_adaptation --seeds 5
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from tli_learning.learner import construct_data, make_estimator
from tli_common.features import FeatureSet
from tli_perception.features import ColourReference, extract_features, Intrinsics
from tli_sim.scenario import load_scenario
from tli_sim.world import World


def episodes(world: World, count: int) -> list[FeatureSet]:
    _, _, fx, fy, cx, cy = world.camera_intrinsics()
    reference = ColourReference()   # as the perception node keeps one for its camera
    out = []
    for _ in range(count):
        truth = world.place_object()
        rgb, depth = world.render()
        feats = extract_features(rgb, depth, Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy),
                                 force_n=world.scale_force(), reference=reference)
        out.append(FeatureSet(truth.episode_id, 0, {k: np.asarray(v.values)
                                                    for k, v in feats.items()}, truth.category))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('scenario')
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--train', type=int, default=0, help='default: the scenario protocol')
    parser.add_argument('--test', type=int, default=0)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    train_n = args.train or scenario.protocol.train_per_round
    test_n = args.test or scenario.protocol.test_per_round
    x0 = list(scenario.perception.initial_features)
    extra = [f for f in scenario.perception.offered_features if f not in x0]
    sets = [x0] + [x0 + [f] for f in extra] + [x0 + extra] + [[f] for f in extra]
    scores = {tuple(s): [] for s in sets}
    started = time.monotonic()
    for seed in range(args.seeds):
        with World(scenario, seed=1000 + seed) as world:
            train, test = episodes(world, train_n), episodes(world, test_n)
        for names in sets:
            d_train = construct_data(train, names)
            d_test = construct_data(test, names)
            model = make_estimator('random_forest', seed).fit(d_train.X, d_train.y)
            scores[tuple(names)].append(float(np.mean(model.predict(d_test.X) == d_test.y)))
    print(f'{scenario.name}: train {train_n}, test {test_n}, {args.seeds} seeds, '
          f'{time.monotonic() - started:.0f} s')
    for names, values in scores.items():
        print(f'  {"+".join(names):40s} {np.mean(values):.3f} +- {np.std(values):.3f}')


if __name__ == '__main__':
    main()
