"""Experiment 2 (output category and model adaptation) through the composed TLI graph.

Per round, with a fresh graph and the round's seed:

1. the world presents `train_per_round` labelled episodes (only known objects exist yet: the
   scenario's later objects have `appears_after` >= this count) and thinking adapts: M_0;
2. deployment: the world presents `evidence_batch` unlabelled episodes, now with the new
   category, distractors and transient anomalies mixed in, and thinking adapts again (what it
   does is the method);
3. test: `test_per_round` unlabelled episodes, equally many of every known object and of every
   new-category object (by name), recognised by M_0 (open set as the method does it) and by the
   final model. The evaluator compares with the world's ground truth and the scenario's
   `evaluation.new_categories`.

Metrics (per round; the tables average them):
* unknown_detection_rate: new-category test episodes that M_0 with the method's open-set
  judgement calls unexplained;
* new_category_formation_accuracy: share of the true new categories that some created category
  matches (it receives >= `MATCH` of their test episodes, and >= `MATCH` of the test episodes it
  receives are theirs);
* false_category_creation_rate: 1 when a category was created that matches no new category;
* model_update_success_rate: 1 when every new category was formed and the final model recognises
  old and new categories (accuracy >= `UPDATE_ACCURACY` on the whole test set, new episodes
  counted right when given the matched name) without forgetting more than `UPDATE_FORGETTING`;
* forgetting_rate: max(0, accuracy of M_0 - accuracy of the final model) on the known-category
  test episodes.

Open-set quality of M_0 and of the final model, whatever the method (their novelty scores on
the test episodes and on as many of every distractor, presented after the test; the episodes a
model's outputs do not cover are its unknowns: for M_0 the new categories and the distractors,
for the final model the distractors and any new category no created one matches):
* open_set_auroc_initial / _final: area under the ROC curve of the scores (unknown = positive);
* false_alarm_at_99_initial / _final: share of covered episodes called unknown at the score
  threshold that calls 99 % of the unknowns unknown;
* known_false_alarm_rate_final: covered test episodes the final model's own threshold calls
  unexplained (beside known_false_alarm_rate, M_0's with the method's open-set judgement);
* false_unknown_initial / _final: the same at each model's own threshold over the covered test
  episodes whose first frame is normal (false unknowns), and glitch_unexplained_initial /
  _final over those whose first frame carries the world's transient anomaly (a colour cast,
  an occlusion: called unexplained, the criterion does its job; thinking's second view then
  tells it from a new kind).

Forgetting measured harder, last of all: as many episodes of every known object as
the test has, shared among the world's anomaly kinds, each with its first frame set carrying
one (the evaluator forces it through PlaceObject's `anomaly`):
* accuracy_hard_initial / _final: the two models' accuracy on them;
* forgetting_hard: max(0, the first minus the second);
* hard_lost: the episodes M_0 names right and the final model does not ('true -> final').

The new kinds under the same odd views, after that: as many episodes of every new object,
shared among the anomaly kinds in the same way; new_kind_anomalies: anomaly kind -> [episodes
the final model names with the category matched to their kind, episodes shown]; pooled over
the rounds in the summary (`new_kind_anomaly_recall`).

formed_from: every accepted category's member views by the world's truth ('object' or
'object/anomaly' of the first frame -> views), to see what a false category was made of;
final_confusion: the final model's labels of the test episodes by true category, those whose
first frame carries an anomaly apart ('category/anomaly'); final_unexplained: the covered test
episodes the final model's own threshold calls unexplained, by the same keys.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
import time
from typing import Any

import numpy as np
from sklearn.metrics import roc_auc_score, roc_curve
from tli_msgs.msg import CandidateUpdate

from tli_bringup.experiments.protocol import ExperimentSpec, Metric, Pooled, round_bag
from tli_bringup.graph import composed_graph
from tli_bringup.graph_config import GraphConfig

# method -> (thinking strategy, open-set evaluation)
METHODS = {
    'closed_set': ('fixed', False),
    'open_set': ('fixed', True),
    'random': ('random', True),
    'proposed': ('proposed', True),
}
MATCH = 0.9
UPDATE_ACCURACY = 0.9
UPDATE_FORGETTING = 0.05

SPEC = ExperimentSpec(
    name='output_adaptation',
    title='Experiment 2: output category and model adaptation',
    methods=tuple(METHODS),
    metrics=(Metric('unknown_detection_rate', 'Unk.'),
             Metric('new_category_formation_accuracy', 'New'),
             Metric('false_category_creation_rate', 'False'),
             Metric('model_update_success_rate', 'Model'),
             Metric('forgetting_rate', 'Forget'),
             Metric('open_set_auroc_initial', 'AUROC0'),
             Metric('false_alarm_at_99_initial', 'FA99 0'),
             Metric('open_set_auroc_final', 'AUROC'),
             Metric('false_alarm_at_99_final', 'FA99'),
             Metric('false_unknown_initial', 'FU 0'),
             Metric('false_unknown_final', 'FU'),
             Metric('forgetting_hard', 'Forget hard')),
    paper={'closed_set': {'unknown_detection_rate': 0.0, 'new_category_formation_accuracy': 0.0,
                          'false_category_creation_rate': 0.0, 'model_update_success_rate': 0.0,
                          'forgetting_rate': 0.0},
           'open_set': {'unknown_detection_rate': 0.997, 'new_category_formation_accuracy': 0.0,
                        'false_category_creation_rate': 0.0, 'model_update_success_rate': 0.0,
                        'forgetting_rate': 0.0},
           'random': {'unknown_detection_rate': 0.997,
                      'new_category_formation_accuracy': 0.167,
                      'false_category_creation_rate': 0.367,
                      'model_update_success_rate': 0.167, 'forgetting_rate': 0.001},
           'proposed': {'unknown_detection_rate': 0.997,
                        'new_category_formation_accuracy': 1.0,
                        'false_category_creation_rate': 0.0, 'model_update_success_rate': 1.0,
                        'forgetting_rate': 0.003}},
    plots=(('unknown_detection_rate', 'unknown_detection'),
           ('model_update_success_rate', 'model_update_success')),
    pooled=(Pooled('new_kind_anomaly_recall', 'new_kind_anomalies',
                   'New kinds under odd views named as their category, by anomaly kind'),),
)
DEFAULT_SCENARIO = 'output_adaptation'


def match_categories(created: Sequence[str], predicted: Sequence[str], truth: Sequence[str],
                     new_categories: Sequence[str]) -> dict[str, str]:
    """true new category -> the created category that matches it (see the module doc)."""
    predicted, truth = np.asarray(predicted), np.asarray(truth)
    matches = {}
    for true in new_categories:
        ours = truth == true
        if not ours.any():
            continue
        for name in created:
            given = predicted == name
            if given.any() and np.mean(given[ours]) >= MATCH and np.mean(ours[given]) >= MATCH:
                matches[true] = name
    return matches


def forgetting(before: Sequence[str], after: Sequence[str], truth: Sequence[str]) -> float:
    """Loss of accuracy on the same (known-category) episodes, never negative."""
    truth = np.asarray(truth)
    if truth.size == 0:
        return 0.0
    acc_before = float(np.mean(np.asarray(before) == truth))
    acc_after = float(np.mean(np.asarray(after) == truth))
    return max(0.0, acc_before - acc_after)


def open_set_quality(scores: Sequence[float], unknown: Sequence[bool],
                     detection: float = 0.99) -> tuple[float, float]:
    """(AUROC, false alarm rate at `detection`) of novelty scores for telling the `unknown`
    episodes from the others; NaN where a side is empty or a score is not finite."""
    scores, unknown = np.asarray(scores, dtype=float), np.asarray(unknown, dtype=bool)
    if not unknown.any() or unknown.all() or not np.isfinite(scores).all():
        return float('nan'), float('nan')
    fpr, tpr, _ = roc_curve(unknown, scores)
    return float(roc_auc_score(unknown, scores)), float(fpr[np.argmax(tpr >= detection)])


def split_false_alarms(explained: Sequence[bool], known: Sequence[bool],
                       glitched: Sequence[bool], name: str) -> dict[str, float]:
    """`false_unknown_<name>`: covered episodes with a normal first frame called unexplained;
    `glitch_unexplained_<name>`: covered episodes with a glitched first frame called so (NaN
    where there is none)."""
    unexplained = ~np.asarray(explained, dtype=bool)
    known, glitched = np.asarray(known, dtype=bool), np.asarray(glitched, dtype=bool)
    normal, odd = known & ~glitched, known & glitched
    return {f'false_unknown_{name}': float(unexplained[normal].mean()) if normal.any()
            else float('nan'),
            f'glitch_unexplained_{name}': float(unexplained[odd].mean()) if odd.any()
            else float('nan')}


def round_metrics(created: Sequence[str], new_categories: Sequence[str], truth: Sequence[str],
                  initial_labels: Sequence[str], initial_explained: Sequence[bool],
                  final_labels: Sequence[str]) -> dict[str, Any]:
    """Every metric of one round from the test episodes' truth and the two models' answers."""
    truth = np.asarray(truth)
    novel = np.isin(truth, list(new_categories))
    explained = np.asarray(initial_explained, dtype=bool)
    matches = match_categories(created, final_labels, truth, new_categories)
    false_created = [c for c in created if c not in matches.values()]
    renamed = np.array([matches.get(t, t) for t in truth])
    final = np.asarray(final_labels)
    forget = forgetting(np.asarray(initial_labels)[~novel], final[~novel], truth[~novel])
    formed = len(matches) / len(new_categories) if len(new_categories) else 0.0
    overall = float(np.mean(final == renamed)) if truth.size else 0.0
    # a success only when every new kind of the round became a category of its own
    every = bool(new_categories) and len(matches) == len(new_categories)
    success = every and overall >= UPDATE_ACCURACY and forget <= UPDATE_FORGETTING
    return {
        'unknown_detection_rate': float(np.mean(~explained[novel])) if novel.any() else 0.0,
        'known_false_alarm_rate': float(np.mean(~explained[~novel])) if (~novel).any() else 0.0,
        'new_category_formation_accuracy': float(formed),
        'false_category_creation_rate': float(bool(false_created)),
        'false_categories': len(false_created),
        'model_update_success_rate': float(success),
        'forgetting_rate': float(forget),
        'final_accuracy': overall,
        'matches': matches,
    }


def _per_kind(per_object: int, kinds: Sequence[str]) -> int:
    """Episodes of an object per anomaly kind: `per_object` shared among the kinds, rounded
    up (at least one)."""
    return max(1, -(-per_object // len(kinds)))


def hard_forgetting(driver, world, known_objects: Sequence[str], per_object: int,
                    initial, final) -> dict[str, float]:
    """`accuracy_hard_initial` / `_final` and `forgetting_hard` on a harder known test:
    `per_object` episodes of every known object, shared among the world's anomaly kinds (each
    episode's first frame set carries one, forced through PlaceObject's `anomaly`); poses as
    the world draws them. NaN for a world without anomalies."""
    kinds = world.world.anomalies.drawn_kinds
    if not kinds or not known_objects:
        return {'accuracy_hard_initial': float('nan'), 'accuracy_hard_final': float('nan'),
                'forgetting_hard': float('nan'), 'hard_lost': {}}
    each = _per_kind(per_object, kinds)
    hard = [e for name in known_objects for kind in kinds
            for e in driver.present(each, labelled=False, object_name=name, anomaly=kind)]
    truth = np.asarray(driver.truth(hard))
    before = np.asarray(driver.recognize(hard, initial.model.model_id))
    after = np.asarray(driver.recognize(hard, final.model.model_id))
    lost = Counter(f'{t} -> {a}' for t, b, a in zip(truth, before, after) if b == t != a)
    return {'accuracy_hard_initial': float(np.mean(before == truth)),
            'accuracy_hard_final': float(np.mean(after == truth)),
            'forgetting_hard': forgetting(before, after, truth),
            'hard_lost': dict(sorted(lost.items()))}


def new_kind_anomalies(driver, world, novel_objects: Sequence[str], per_object: int,
                       final, matches: Mapping[str, str]) -> dict[str, list[int]]:
    """How the final model names the new kinds' odd views: anomaly kind -> [episodes named the
    category matched to their kind, episodes shown]; `per_object` episodes of every new object,
    shared among the world's anomaly kinds (first frame set forced through PlaceObject's
    `anomaly`). A kind no created category matches names none. Empty for a world without
    anomalies or without new kinds."""
    kinds = world.world.anomalies.drawn_kinds
    if not kinds or not novel_objects:
        return {}
    each = _per_kind(per_object, kinds)
    counts = {}
    for kind in kinds:
        shown = [e for name in novel_objects
                 for e in driver.present(each, labelled=False, object_name=name, anomaly=kind)]
        truth = driver.truth(shown)
        named = driver.recognize(shown, final.model.model_id)
        hits = sum(p == matches.get(t) for t, p in zip(truth, named))
        counts[kind] = [int(hits), len(shown)]
    return counts


def run_round(method: str, index: int, scenario: str = DEFAULT_SCENARIO,
              base_seed: int = 1000, bag_dir: str = '',
              params: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """One round of one method; every method of a round sees the same world seed."""
    from tli_sim.scenario import load_scenario

    world = load_scenario(scenario)
    new_categories = list(world.evaluation.new_categories)
    distractors = set(world.evaluation.distractors)
    known_objects = [o.name for o in world.objects
                     if o.category not in new_categories and o.name not in distractors]
    novel_objects = [o.name for o in world.objects if o.category in new_categories]
    strategy, open_set = METHODS[method]
    seed = base_seed + index
    started = time.monotonic()
    bag = round_bag(bag_dir, method, index) if bag_dir else ''
    config = GraphConfig(scenario=scenario, seed=seed, strategy=strategy, bag=bag,
                         thinking_overrides={'open_set': open_set}, recognition=False, lean=True,
                         params=params)
    with composed_graph(config, quiet=True) as driver:
        driver.wait_for_graph()
        protocol = world.protocol
        train = driver.present(protocol.train_per_round, labelled=True)
        driver.wait_in_memory(train, labelled=True)
        driver.adapt()
        initial = driver.objects[-1]
        checks_before = len(driver.open_set_checks)
        stream = driver.present(protocol.evidence_batch, labelled=False)
        driver.wait_in_memory(stream, labelled=False)
        result = driver.adapt()
        final = driver.objects[-1]
        per_object = max(1, protocol.test_per_round // (len(known_objects) + len(novel_objects)))
        test = [e for name in known_objects + novel_objects
                for e in driver.present(per_object, labelled=False, object_name=name)]
        truth = driver.truth(test)
        initial_labels, initial_explained = driver.recognize_open(
            test, initial.model.model_id, open_set=open_set)
        final_labels = driver.recognize(test, final.model.model_id)
        created = [c for c in final.outputs if c not in initial.outputs]
        metrics = round_metrics(created, new_categories, truth, initial_labels,
                                initial_explained, final_labels)
        # open-set quality of both models, on the test and as many of every distractor
        odd = [e for name in sorted(distractors)
               for e in driver.present(per_object, labelled=False, object_name=name)]
        judged = test + odd
        judged_truth = truth + driver.truth(odd)
        covered = {'initial': set(initial.outputs),
                   'final': set(initial.outputs) | set(metrics['matches'])}
        for name, model in (('initial', initial), ('final', final)):
            unknown = [t not in covered[name] for t in judged_truth]
            auroc, false_alarm = open_set_quality(
                driver.novelty_scores(judged, model.model.model_id), unknown)
            metrics[f'open_set_auroc_{name}'] = auroc
            metrics[f'false_alarm_at_99_{name}'] = false_alarm
        _, final_explained = driver.recognize_open(test, final.model.model_id)
        final_known = [t in covered['final'] for t in truth]
        metrics['known_false_alarm_rate_final'] = float(np.mean(
            [not e for e, k in zip(final_explained, final_known) if k])) if any(
            final_known) else 0.0
        # The same false alarms at each model's own threshold, apart by the episode's first
        # frame: a normal view of a covered object called unexplained is a false unknown; a
        # glitched frame (the world's transient anomaly) called so is the criterion working.
        glitched = [bool(a) for a in driver.truth_anomalies(test)]
        _, initial_own = driver.recognize_open(test, initial.model.model_id)
        for name, explained in (('initial', initial_own), ('final', final_explained)):
            known = [t in covered[name] for t in truth]
            metrics.update(split_false_alarms(explained, known, glitched, name))
        # Forgetting measured harder: every known object again in each of the world's anomaly
        # kinds (first frame set), after everything else, recognised by both models.
        metrics.update(hard_forgetting(driver, world, known_objects, per_object, initial, final))
        # The new kinds under the same odd views, named by the final model.
        metrics['new_kind_anomalies'] = new_kind_anomalies(
            driver, world, novel_objects, per_object, final, metrics['matches'])
        # What the first open-set check of the deployment flagged, by true category.
        flagged: dict[str, int] = {}
        for check in driver.open_set_checks[checks_before:checks_before + 1]:
            for e, ok in zip(check.episode_ids, check.explained):
                if not ok:
                    category = driver.truth([e])[0]
                    flagged[category] = flagged.get(category, 0) + 1
        # What each accepted category was formed from, by the world's truth (object and the
        # first frame's anomaly of every member view): where a false category comes from.
        accepted = {v.candidate_id for v in driver.verifications if v.accepted}
        formed_from = {}
        for c in driver.candidates:
            if c.candidate_id in accepted and c.operation == CandidateUpdate.OP_ADD_OUTPUTS \
                    and c.episode_ids:
                kinds = [f'{t.object_name}/{t.anomaly}' if t.anomaly else t.object_name
                         for t in driver.truths(list(c.episode_ids))]
                formed_from[','.join(c.outputs)] = dict(sorted(Counter(kinds).items()))
        shown = [f'{t}/{a}' if a else t for t, a in zip(truth, driver.truth_anomalies(test))]
        confusion = {t: dict(sorted(Counter(p for u, p in zip(shown, final_labels)
                                            if u == t).items())) for t in set(shown)}
        unexplained = Counter(u for u, k, e in zip(shown, final_known, final_explained)
                              if k and not e)
        return {
            'seed': seed,
            'bag': bag,
            'scenario': scenario,
            **metrics,
            'formed_from': formed_from,
            'final_confusion': dict(sorted(confusion.items())),
            'final_unexplained': dict(sorted(unexplained.items())),
            'initial_outputs': list(initial.outputs),
            'final_outputs': list(final.outputs),
            'created_categories': created,
            'initial_model': {'model_id': initial.model.model_id,
                              'model_type': initial.model.model_type},
            'final_model': {'model_id': final.model.model_id,
                            'model_type': final.model.model_type,
                            'validation_score': final.model.validation_score},
            'stream_flagged_by_truth': flagged,
            'cycles': int(result.cycles),
            'accepted_updates': int(result.accepted_updates),
            'rejected_updates': int(result.rejected_updates),
            'evidence_cost': float(driver.state.evidence_cost),
            'verifications': [{'candidate_id': v.candidate_id, 'accepted': bool(v.accepted),
                               'reason': v.reason} for v in driver.verifications],
            'elapsed_s': round(time.monotonic() - started, 2),
        }
