"""How far beyond the open-set threshold the known categories' odd observations and a new
object kind lie (no ROS): the figures behind thinking's `category_min_novelty`.

Trains the learning core's model with its novelty criterion on `train` labelled episodes of the
known objects of an open world (experiment 4's problem size by default), then prints the
quantiles of novelty score / threshold for fresh known episodes judged unexplained (false
alarms), for the new objects and for the distractors.

    python scripts/novelty_ratio.py output_adaptation --seeds 4 [--pooled]
"""

from __future__ import annotations

import argparse

import numpy as np
from open_set_check import episode
from tli_learning.learner import construct_data, train_model
from tli_sim.scenario import load_scenario
from tli_sim.world import World


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('scenario')
    parser.add_argument('--seeds', type=int, default=4)
    parser.add_argument('--train', type=int, default=24)
    parser.add_argument('--test', type=int, default=30, help='fresh episodes per object')
    parser.add_argument('--trees', type=int, default=25)
    parser.add_argument('--pooled', action='store_true',
                        help='one pooled novelty scale for all classes (novelty_class_scales '
                             'false)')
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    new = set(scenario.evaluation.new_categories)
    odd = set(scenario.evaluation.distractors)
    known = [o.name for o in scenario.objects if o.labelled and o.category not in new | odd]
    groups: dict[str, list[float]] = {'known, unexplained': [], 'new': [], 'distractor': []}
    features = list(scenario.perception.initial_features)
    for seed in range(args.seeds):
        with World(scenario, seed) as world:
            train = [episode(world, known[i % len(known)])[0] for i in range(args.train)]
            model = train_model(construct_data(train, features), 'random_forest', seed,
                                novelty={'class_scales': not args.pooled},
                                n_estimators=args.trees)
            for spec in scenario.objects:
                for _ in range(args.test):
                    fs, _ = episode(world, spec.name)
                    judged = model.judge_matrix(construct_data([fs], model.features,
                                                               require_label=False).X)
                    ratio = float(judged.scores[0] / judged.threshold)
                    if spec.category in new:
                        groups['new'].append(ratio)
                    elif spec.category in odd:
                        groups['distractor'].append(ratio)
                    elif ratio > 1.0:
                        groups['known, unexplained'].append(ratio)
    print(f'{args.scenario}: novelty score / threshold, {args.seeds} seeds, {args.train} '
          f'labelled episodes; quantiles 0, 5, 25, 50, 75, 100 %')
    for name, values in groups.items():
        q = np.quantile(values, [0, .05, .25, .5, .75, 1]) if values else []
        print(f'  {name:20s} n={len(values):4d}  ' + ' '.join(f'{v:5.2f}' for v in q))


if __name__ == '__main__':
    main()
