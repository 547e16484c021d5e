"""Offline check of an open-world scenario: how well the open-set criterion separates the new
categories, the distractors and the anomalies from the known categories (no ROS).

Trains the learning core's model (with its novelty detector) on `train` labelled episodes of the
known objects, as the experiment does, then judges fresh episodes of every object by name. Also
prints, over all seeds' fresh episodes with a normal first frame, the AUROC of the novelty
scores for telling the objects of no training class from the others, and the false-alarm rate at
99 % detection (experiment 2's `open_set_quality`). `--quantile` and `--margin` set the
detector's threshold as learning_node's `novelty_quantile` and `novelty_margin` do, `--pooled`
gives every class one pooled scale (`novelty_class_scales` false). `--with-new K` also trains
the final model of an update, with K labelled episodes of every new category added (normal
first frames), and prints the share of the known objects' fresh normal episodes it calls
unexplained, and the share of the new objects' fresh normal episodes. `--views K` also looks
at every fresh instance K times (the first view, then K - 1
revisits: the same object dropped anew, as thinking's other views are) and prints, per object,
how many of an instance's views M_0 calls unexplained (normal frames and anomalous ones alike):
how often a kind whose look depends on its pose is explained in one view and not in another.

    python scripts/open_set_check.py output_adaptation --seeds 5 [--margin 1.4] [--quantile 0.9999]
        [--pooled] [--with-new 15 [--add orange]] [--views 3]
"""

from __future__ import annotations

import argparse
from collections import defaultdict
import dataclasses
import time

import numpy as np
from tli_common.features import FeatureSet
from tli_bringup.experiments.output_adaptation import open_set_quality
from tli_learning.learner import construct_data, train_model
from tli_learning.novelty import DEFAULT_MARGIN, DEFAULT_QUANTILE, DEFAULT_LOOK_MIN
from tli_perception.features import ColourReference, extract_features, Intrinsics
from tli_sim.scenario import load_scenario
from tli_sim.world import World


REFERENCES: dict[int, ColourReference] = {}   # World.session -> its camera's reference


def episode(world: World, name: str | None = None,
            revisit: str | None = None) -> tuple[FeatureSet, str]:
    """One episode as the perception node reads it (its colour reference kept per world)."""
    _, _, fx, fy, cx, cy = world.camera_intrinsics()
    truth = world.place_object(name, revisit)
    rgb, depth = world.render()
    reference = REFERENCES.setdefault(world.session, ColourReference())
    feats = extract_features(rgb, depth, Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy),
                             force_n=world.scale_force(), reference=reference)
    fs = FeatureSet(truth.episode_id, 0, {k: np.asarray(v.values) for k, v in feats.items()},
                    world.label(truth.episode_id))
    return fs, ('anomaly' if truth.anomaly else truth.object_name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('scenario')
    parser.add_argument('--seeds', type=int, default=5)
    parser.add_argument('--test', type=int, default=40, help='fresh episodes per object')
    parser.add_argument('--quantile', type=float, default=DEFAULT_QUANTILE)
    parser.add_argument('--margin', type=float, default=DEFAULT_MARGIN)
    parser.add_argument('--look-min', type=int, default=DEFAULT_LOOK_MIN,
                        help='members far from their class together that make another look '
                             'of it (learning_node novelty_look_min; 0: one look a class)')
    parser.add_argument('--pooled', action='store_true', help='one pooled scale for all classes')
    parser.add_argument('--with-new', type=int, default=0, metavar='K',
                        help='also the final model with K labelled episodes of every new category')
    parser.add_argument('--add', default='', metavar='NAME[,NAME]',
                        help='with --with-new: only these new objects get labelled episodes (the '
                             'others are judged by the final model as kinds it has not seen)')
    parser.add_argument('--views', type=int, default=0, metavar='K',
                        help='K views of every fresh instance: unexplained views per instance')
    args = parser.parse_args()
    novelty = {'quantile': args.quantile, 'margin': args.margin,
               'class_scales': not args.pooled, 'look_min': args.look_min}
    scenario = load_scenario(args.scenario)
    features = list(scenario.perception.initial_features)
    flagged: dict[str, list[float]] = defaultdict(list)
    after: dict[str, list[float]] = defaultdict(list)
    new_objects = [o.name for o in scenario.objects
                   if o.category in scenario.evaluation.new_categories]
    added_objects = [n for n in args.add.split(',') if n] or new_objects
    unknown_names = set(added_objects) - set(new_objects)
    if unknown_names:
        parser.error(f'--add names no new object of this world: {sorted(unknown_names)} '
                     f'(its new objects: {new_objects})')
    scores, unknown = [], []
    per_instance: dict[str, list[int]] = defaultdict(list)   # object -> unexplained views
    started = time.monotonic()
    for seed in range(args.seeds):
        with World(scenario, seed=1000 + seed) as world:
            train = [episode(world)[0] for _ in range(scenario.protocol.train_per_round)]
            data = construct_data(train, features)
            model = train_model(data, seed=seed, novelty=novelty)
            classes = set(data.y.tolist())
            for spec in scenario.objects:
                for _ in range(args.test):
                    fs, kind = episode(world, spec.name)
                    judged = model.judge_matrix(construct_data([fs], features,
                                                               require_label=False).X)
                    flagged[kind].append(float(not judged.explained[0]))
                    if args.views > 1:
                        count = int(not judged.explained[0])
                        for _ in range(args.views - 1):
                            again, _ = episode(world, spec.name, fs.episode_id)
                            count += int(not model.judge_matrix(construct_data(
                                [again], features, require_label=False).X).explained[0])
                        per_instance[spec.name].append(count)
                    if kind != 'anomaly':      # a glitch is neither a known nor a new kind
                        scores.append(float(judged.scores[0]))
                        unknown.append(spec.category not in classes)
            if args.with_new and new_objects:
                added = []
                for name in added_objects:
                    label = scenario.object(name).category
                    while sum(fs.label == label for fs in added) < args.with_new:
                        fs, kind = episode(world, name)
                        if kind != 'anomaly':
                            added.append(dataclasses.replace(fs, label=label))
                final = train_model(construct_data(train + added, features), seed=seed,
                                    novelty=novelty)
                for spec in scenario.objects:
                    if spec.category not in classes and spec.name not in new_objects:
                        continue
                    judged_ok = 0
                    while judged_ok < args.test:
                        fs, kind = episode(world, spec.name)
                        if kind == 'anomaly':
                            continue
                        judged_ok += 1
                        j = final.judge_matrix(construct_data([fs], features,
                                                              require_label=False).X)
                        after[spec.name].append(float(not j.explained[0]))
    print(f'{scenario.name}: model on {scenario.protocol.train_per_round} labelled episodes, '
          f'{args.test} fresh episodes per object, {args.seeds} seeds, '
          f'{time.monotonic() - started:.0f} s; share judged unexplained:')
    for kind, values in sorted(flagged.items()):
        print(f'  {kind:12s} {np.mean(values):.3f}  (n={len(values)})')
    if after:
        share = np.mean([v for name, values in after.items() if name not in new_objects
                         for v in values])
        new_share = np.mean([v for name, values in after.items() if name in added_objects
                             for v in values])
        print(f'final model (+{args.with_new} labelled episodes of each of {added_objects}): '
              f'known objects unexplained {share:.3f}, the added ones {new_share:.3f}'
              + ''.join(f', {name} (not added) {np.mean(after[name]):.3f}'
                        for name in new_objects if name not in added_objects))
        for name, values in sorted(after.items()):
            print(f'  {name:12s} {np.mean(values):.3f}  (n={len(values)})')
    if per_instance:
        print(f'instances by how many of their {args.views} views are unexplained (0 ... '
              f'{args.views}):')
        for name, counts in sorted(per_instance.items()):
            shares = np.bincount(counts, minlength=args.views + 1) / len(counts)
            print(f'  {name:12s} ' + ' '.join(f'{v:.3f}' for v in shares) + f'  (n={len(counts)})')
    auroc, false_alarm = open_set_quality(scores, unknown)
    print(f'novelty {novelty}: AUROC {auroc:.3f}, false alarms at 99 % detection '
          f'{false_alarm:.3f} ({sum(unknown)} unknown, {len(unknown) - sum(unknown)} known)')


if __name__ == '__main__':
    main()
