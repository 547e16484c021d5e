"""Can two objects of a world be told apart under each of its anomaly kinds (no ROS)?

For every anomaly kind of the scenario (and 'none', a normal first frame), `--per` episodes of
each of the two objects with that anomaly forced, read as the perception node reads them; then
the 5-fold cross-validated accuracy of a random forest on the model's initial input features
(plus `--features`), per anomaly kind. With plenty of odd views of both objects this is what
the features allow; what thinking learns from a handful of them is another matter.

    python scripts/anomaly_separability.py output_adaptation_anomalies apple orange
"""

from __future__ import annotations

import argparse

import numpy as np
from open_set_check import REFERENCES
from sklearn.ensemble import RandomForestClassifier
from sklearn.model_selection import cross_val_score
from tli_perception.features import ColourReference, extract_features, Intrinsics
from tli_sim.scenario import load_scenario
from tli_sim.world import NO_ANOMALY, World


def reading(world: World, name: str, anomaly: str, features: list[str]) -> np.ndarray:
    """One episode of `name` with `anomaly` on its first frame, as a feature row."""
    _, _, fx, fy, cx, cy = world.camera_intrinsics()
    world.place_object(name, None, anomaly=anomaly)
    rgb, depth = world.render()
    reference = REFERENCES.setdefault(world.session, ColourReference())
    read = extract_features(rgb, depth, Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy),
                            force_n=world.scale_force(), reference=reference)
    return np.concatenate([np.asarray(read[n].values, dtype=float) for n in features])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('scenario')
    parser.add_argument('first', help='an object name of the scenario')
    parser.add_argument('second', help='another object name of the scenario')
    parser.add_argument('--per', type=int, default=40, help='episodes per object and kind')
    parser.add_argument('--seed', type=int, default=7)
    parser.add_argument('--features', nargs='*', default=[],
                        help="features beside the scenario's initial ones")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    features = list(scenario.perception.initial_features) + [
        f for f in args.features if f not in scenario.perception.initial_features]
    with World(scenario, args.seed) as world:
        kinds = [NO_ANOMALY, *world.anomaly_kinds]
        rows = {(name, kind): np.vstack([reading(world, name, kind, features)
                                         for _ in range(args.per)])
                for name in (args.first, args.second) for kind in kinds}
    print(f'{args.scenario}: {args.first} vs {args.second} on {features}, {args.per} '
          f'episodes each, seed {args.seed}; 5-fold accuracy of a random forest')
    for kind in kinds:
        X = np.vstack([rows[(args.first, kind)], rows[(args.second, kind)]])
        y = np.repeat([0, 1], args.per)
        score = cross_val_score(RandomForestClassifier(100, random_state=0), X, y, cv=5)
        print(f'  {kind:13s} {score.mean():.3f}')


if __name__ == '__main__':
    main()
