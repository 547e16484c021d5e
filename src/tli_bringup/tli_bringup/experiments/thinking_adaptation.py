"""Experiment 4: learning-enhanced thinking (which evidence helps which learning need), through
the node graph.

Per round, one graph (memory, learning, thinking, perception, the tabletop simulator with the
worlds of experiments 1 and 2, the washing machine of experiment 3 beside it, the recorder) with
the round's seed and thinking's strategy as the method. The evaluator poses `PER_KIND` learning
problems of each kind of experiments 1-3, interleaved in a seeded order, through thinking's
actions; all share the round's K_t (memory_node) and Phi_t (thinking_node):

* recognition (an inputs need, experiment 1's world): the evaluator presents labelled
  episodes, then sends Adapt with ``restart`` (a new task from X_0) and the episodes as the
  situation; thinking evaluates, finds the inputs insufficient and selects evidence;
* new category (an outputs need, experiment 2's world): labelled known objects and unlabelled
  ones with new objects and distractors among them, then Adapt as above (X_0 of that world);
* routine (an actions need, experiment 3's device): PerformTask with ``restart`` (A_0 for the
  goal again), then tasks until thinking's problem is closed (its candidate verified or
  rejected, or its budget spent); the device is reset before every task, as in experiment 3.

Every method starts from the same Phi_0 (nothing known: no screening of sources, the same
sources, among them a noise control); thinking selects up to `BUDGET` evidence sources per
problem, collects, has learning learn and verifies with the criteria of experiments 1-3 (its
one verification). A third of each kind's problems (`SHORT_SHARE`) come with short direct
evidence, where widening the scope to related history helps. The first `ADAPTATION` problems
of each kind are where Phi_t may learn; the metrics are measured on the rest.

Metrics (per round, over the test problems; the tables average them), all computed from the
plans, evidence and verdicts thinking published (the round's bag holds them too):
* useful_evidence_selection_rate: selections (direct or widened) from which learning made a
  verified update, over all selections;
* average_evidence_cost: evidence selections per problem (each one evidence batch);
* repeated_error_rate: failed selections of a (source, scope) that had already failed for the
  same kind of need in this round (an invalid choice made again), over all selections;
* thinking_success_rate: problems whose first selection led to a verified update;
* scope_expansion_success_rate: widened selections leading to a verified update, over widened
  selections (a widening for which memory found nothing is no selection; rounds without any
  widened selection are left out of the mean);
* problem_success_rate: problems solved within the budget (not in the paper);
* accepted_wrong_updates: accepted updates the evaluator finds wrong against the world's
  ground truth (a feature that is not one of the world's useful ones, a category that is not
  >= 90 % one new object kind, a routine whose verification runs did not really start the
  target program in time), over all problems of the round.
"""

from __future__ import annotations

from collections.abc import Mapping
import time
from typing import Any

import numpy as np

from tli_bringup.experiments.protocol import ExperimentSpec, Metric, round_bag
from tli_bringup.graph import composed_graph
from tli_bringup.graph_config import GraphConfig

DEFAULT_SCENARIO = 'feature_adaptation,output_adaptation,washing_machine'
METHODS = ('no_improvement', 'memory_only', 'proposed')
KINDS = ('inputs', 'outputs', 'actions')
PER_KIND = 12
ADAPTATION = 8          # per kind; the rest are test problems
SHORT_SHARE = 1 / 3     # problems whose direct evidence is short
BUDGET = 3
SIZES = {
    'recognition_batch': 30, 'recognition_short': 8, 'recognition_holdout': 16,
    'category_known': 45, 'category_known_unlabelled': 12, 'category_new': 8,
    'category_short': 3, 'category_distractors': 3, 'category_batch': 16,
    'routine_executions': 2, 'routine_short': 1,
}
PURITY = 0.9            # an accepted category must be this much one new object kind
# Thinking's parameters for the experiment: the problems' sizes, Phi_0 for every method.
THINKING = {
    'evidence_batch': 0,                     # direct evidence: the situation the task gives
    'holdout_batch': SIZES['recognition_holdout'],
    'category_batch': SIZES['category_batch'],
    'evidence_budget': BUDGET,
    'screening': False,                      # Phi_0: nothing known of any source
    'control_sources': ['random_noise'],
    'min_samples': 6,
    'max_cycles': BUDGET + 2,
}

# Learning's parameters for the experiment: a forest of 25 trees instead of 100 (its fits are
# most of a round's time; the README gives the figures before and after).
LEARNING: dict[str, Any] = {'n_estimators': 25}

SPEC = ExperimentSpec(
    name='thinking_adaptation',
    title='Experiment 4: learning-enhanced thinking',
    methods=METHODS,
    metrics=(Metric('useful_evidence_selection_rate', 'Useful'),
             Metric('average_evidence_cost', 'Cost'),
             Metric('repeated_error_rate', 'Repeat'),
             Metric('thinking_success_rate', 'Think'),
             Metric('scope_expansion_success_rate', 'Scope'),
             Metric('problem_success_rate', 'Solved'),
             Metric('accepted_wrong_updates', 'Wrong', 2)),
    paper={'no_improvement': {'useful_evidence_selection_rate': 0.272,
                              'average_evidence_cost': 2.456, 'repeated_error_rate': 0.408,
                              'thinking_success_rate': 0.272,
                              'scope_expansion_success_rate': 0.129},
           'memory_only': {'useful_evidence_selection_rate': 0.312,
                           'average_evidence_cost': 2.376, 'repeated_error_rate': 0.380,
                           'thinking_success_rate': 0.312,
                           'scope_expansion_success_rate': 0.129},
           'proposed': {'useful_evidence_selection_rate': 0.965,
                        'average_evidence_cost': 1.069, 'repeated_error_rate': 0.011,
                        'thinking_success_rate': 0.965,
                        'scope_expansion_success_rate': 0.965}},
    plots=(('useful_evidence_selection_rate', 'useful_evidence'),
           ('average_evidence_cost', 'evidence_cost')),
)


def schedule(rng: np.random.Generator, per_kind: int = PER_KIND,
             adaptation: int = ADAPTATION) -> list[tuple[str, bool, str]]:
    """(kind, short direct evidence, phase) of every problem of a round, in order."""
    if not 0 <= adaptation <= per_kind:
        raise ValueError(f'need 0 <= adaptation ({adaptation}) <= per_kind ({per_kind})')
    order = []
    for phase, count in (('adaptation', adaptation), ('test', per_kind - adaptation)):
        if count == 0:
            continue
        block = []
        for kind in KINDS:
            short = set(rng.permutation(count)[:max(1, round(SHORT_SHARE * count))].tolist())
            block += [(kind, i in short, phase) for i in range(count)]
        order += [block[i] for i in rng.permutation(len(block))]
    return order


class Evaluator:
    """The world side of a round: poses the problems through the graph's actions and judges
    what came of them with the ground truth (thinking never sees it)."""

    def __init__(self, driver, names: list[str], seed: int) -> None:
        from tli_sim.device import load_device_scenario
        from tli_sim.scenario import load_scenario

        self.driver = driver
        self.seed = seed
        self.recognition = load_scenario(names[0])
        self.category = load_scenario(names[1])
        self.device = load_device_scenario(names[2])
        self.new = set(self.category.evaluation.new_categories)
        distractors = set(self.category.evaluation.distractors)
        self.known = [o.name for o in self.category.objects
                      if o.labelled and o.category not in self.new | distractors]
        self.novel = [o.name for o in self.category.objects if o.category in self.new]
        self.distractors = [o.name for o in self.category.objects if o.category in distractors]
        self.labelled = [o.name for o in self.recognition.objects if o.labelled]
        self.task_success: dict[str, bool] = {}   # execution id -> the device's verdict
        self._tasks = 0

    def rng(self, problem: int, purpose: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, problem, purpose])

    def _problem_seed(self, problem: int) -> int:
        """The world's draws for a problem: the same whatever the method did before."""
        return int(self.rng(problem, 1).integers(2**31))

    # --- posing the problems ---------------------------------------------------------------

    def recognition_problem(self, number: int, short: bool) -> tuple[list[str], list[str]]:
        d = self.driver
        d.select_world(str(self.recognition.path), self.seed)
        d.reseed_world(self._problem_seed(number))
        n = SIZES['recognition_short' if short else 'recognition_batch']
        names = [self.labelled[i % len(self.labelled)] for i in range(n)]
        ids = [e for name in names for e in d.present(1, labelled=True, object_name=name)]
        d.wait_in_memory(ids, labelled=True)
        result = d.adapt(episode_ids=ids, restart=True,
                         initial_features=list(self.recognition.perception.initial_features),
                         max_problems=1)
        return list(result.problem_ids), ids

    def category_problem(self, number: int, short: bool) -> tuple[list[str], list[str]]:
        d = self.driver
        d.select_world(str(self.category.path), self.seed + 1)
        d.reseed_world(self._problem_seed(number))
        rng = self.rng(number, 2)
        known = [d.present(1, labelled=True, object_name=self.known[i % len(self.known)])[0]
                 for i in range(SIZES['category_known'])]
        names = [self.known[int(rng.integers(len(self.known)))]
                 for _ in range(SIZES['category_known_unlabelled'])]
        names += [self.novel[int(rng.integers(len(self.novel)))]
                  for _ in range(SIZES['category_short' if short else 'category_new'])]
        names += [self.distractors[int(rng.integers(len(self.distractors)))]
                  for _ in range(SIZES['category_distractors'])] if self.distractors else []
        unlabelled = [d.present(1, labelled=False, object_name=names[i])[0]
                      for i in rng.permutation(len(names))]
        d.wait_in_memory(known, labelled=True)
        d.wait_in_memory(unlabelled, labelled=False)
        result = d.adapt(episode_ids=known + unlabelled, restart=True,
                         initial_features=list(self.category.perception.initial_features),
                         max_problems=1)
        return list(result.problem_ids), known + unlabelled

    def routine_problem(self, number: int, short: bool) -> tuple[list[str], list[str]]:
        d = self.driver
        task = self.device.robot.task
        direct = SIZES['routine_short' if short else 'routine_executions']
        problems: list[str] = []
        executed: list[str] = []
        cap = direct + 2 * BUDGET + 1
        for k in range(cap):
            self._tasks += 1
            d.reset(int(self.rng(number, 4 + k).integers(2**31)))
            result = d.perform(task.target, task.done_labels, task.time_limit_s,
                               restart=k == 0, skip_learning=k < direct - 1)
            truth = d.device_truth()
            from tli_bringup.device_driver import task_succeeded
            self.task_success[result.execution_id] = task_succeeded(truth, task.target,
                                                                    task.time_limit_s)
            executed.append(result.execution_id)
            if result.problem_id and result.problem_id not in problems:
                problems.append(result.problem_id)
            if k >= direct - 1 and not result.problem_open:
                break
        return problems, executed

    # --- judging ---------------------------------------------------------------------------

    def selections(self, problem_ids: list[str]) -> list[dict[str, Any]]:
        """The evidence selections thinking made for these problems, with their outcomes."""
        d = self.driver
        plans = [p for p in d.plans if p.problem_id in set(problem_ids) and p.evidence_source]
        out = []
        for plan in plans:
            verdicts = [v for v in d.verifications if v.plan_id == plan.plan_id]
            related = sum(len(e.related_ids) for e in d.evidence if e.plan_id == plan.plan_id)
            records = max([e.records for e in d.evidence if e.plan_id == plan.plan_id],
                          default=0)
            useful = any(v.accepted for v in verdicts)
            related_ids = sorted({i for e in d.evidence if e.plan_id == plan.plan_id
                                  for i in e.related_ids})
            out.append({'plan_id': plan.plan_id, 'problem_id': plan.problem_id,
                        'context': f'{plan.target}/{plan.need.kind}',
                        'source': plan.evidence_source, 'scope': plan.scope,
                        'selection': plan.selection, 'records': int(records),
                        'related': int(related), 'related_ids': related_ids,
                        'useful': bool(useful),
                        'widening_helped': bool(plan.scope) and useful,
                        'inconclusive': any(v.inconclusive for v in verdicts),
                        'reason': verdicts[-1].reason if verdicts else 'no verdict'})
        return out

    def wrong(self, kind: str, selections: list[dict[str, Any]]) -> list[str]:
        """Accepted updates that the world's ground truth says are wrong."""
        d = self.driver
        out = []
        for s in selections:
            if not s['useful']:
                continue
            accepted = [v for v in d.verifications if v.plan_id == s['plan_id'] and v.accepted]
            for v in accepted:
                records = [c for c in d.candidates if c.candidate_id == v.candidate_id]
                if kind == 'inputs':
                    added = {f for c in records for f in c.features}
                    useful = set(self.recognition.evaluation.useful_features)
                    if not added or not added <= useful:
                        out.append(f'{v.candidate_id}: added {sorted(added)}')
                elif kind == 'outputs':
                    members = next((c.episode_ids for c in records if c.episode_ids), [])
                    truth = d.truth(list(members))
                    top = max(set(truth), key=truth.count) if truth else ''
                    share = truth.count(top) / len(truth) if truth else 0.0
                    if top not in self.new or share < PURITY:
                        out.append(f'{v.candidate_id}: {share:.2f} {top}')
                else:
                    runs = [e for e in v.evidence_ids if e in self.task_success]
                    if not runs or not all(self.task_success[e] for e in runs):
                        out.append(f'{v.candidate_id}: verification runs {runs} failed on the '
                                   'device')
        return out


def run_round(method: str, index: int, scenario: str = DEFAULT_SCENARIO,
              base_seed: int = 1000, per_kind: int = PER_KIND, adaptation: int = ADAPTATION,
              bag_dir: str = '', state_dir: str = '',
              params: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """One round of one method; every method of a round meets the same problems.

    ``per_kind`` and ``adaptation``: a shorter round (the demo's); ``state_dir``: keep K_t and
    Phi_t there (the demo's runs build on each other); ``bag_dir``: record the round's events.
    """
    names = [n.strip() for n in scenario.split(',')]
    if len(names) != 3:
        raise ValueError(f'experiment 4 needs three scenarios (recognition, category, '
                         f'device), comma-separated; got {scenario!r}')
    if method not in METHODS:
        raise ValueError(f'unknown method {method!r}; known: {list(METHODS)}')
    seed = base_seed + index
    started = time.monotonic()
    bag = round_bag(bag_dir, method, index) if bag_dir else ''
    config = GraphConfig(scenario=names[0], device=names[2], seed=seed, strategy=method,
                         bag=bag, thinking_overrides=THINKING, learning_overrides=LEARNING,
                         state_dir=state_dir, recognition=False, lean=True, params=params)
    rows = []
    with composed_graph(config, quiet=True) as driver:
        driver.wait_for_graph()
        judge = Evaluator(driver, names, seed)
        order = schedule(np.random.default_rng(seed), per_kind, adaptation)
        failed: dict[str, set[tuple[str, str]]] = {}
        for number, (kind, short, phase) in enumerate(order):
            pose = {'inputs': judge.recognition_problem, 'outputs': judge.category_problem,
                    'actions': judge.routine_problem}[kind]
            began = time.monotonic()
            problem_ids, direct = pose(number, short)
            selections = judge.selections(problem_ids)
            seen = failed.setdefault(kind, set())
            for s in selections:
                key = (s['source'], s['scope'])
                s['repeated_error'] = not s['useful'] and key in seen
                if not s['useful']:
                    seen.add(key)
            rows.append({'problem': number, 'kind': kind, 'short': short, 'phase': phase,
                         'problem_ids': problem_ids, 'direct': direct, 'solved': any(s['useful']
                                                                   for s in selections),
                         'cost': float(len(selections)), 'selections': selections,
                         'wrong': judge.wrong(kind, selections),
                         'elapsed_s': round(time.monotonic() - began, 2)})
        state = driver.state
        phi = dict(zip(state.preference_keys, state.preference_values)) if state else {}
    return {'seed': seed, 'scenario': scenario, 'bag': bag, **round_metrics(rows),
            'adaptation': round_metrics(rows, 'adaptation'),
            'per_kind': {k: round_metrics([r for r in rows if r['kind'] == k]) for k in KINDS},
            'phi': phi, 'problems': rows, 'elapsed_s': round(time.monotonic() - started, 2)}


def round_metrics(rows: list[dict[str, Any]], phase: str = 'test') -> dict[str, float]:
    """The metrics of the module docstring over the rows of one phase (all when none match);
    accepted_wrong_updates always over every problem given."""
    chosen = [r for r in rows if r['phase'] == phase] or rows
    selections = [s for r in chosen for s in r['selections']]
    widened = [s for s in selections if s['scope']]

    def rate(items, key) -> float:
        return float(np.mean([bool(i[key]) for i in items])) if items else float('nan')

    return {
        'useful_evidence_selection_rate': rate(selections, 'useful'),
        'average_evidence_cost': float(np.mean([r['cost'] for r in chosen])) if chosen
        else float('nan'),
        'repeated_error_rate': rate(selections, 'repeated_error'),
        'thinking_success_rate': float(np.mean([bool(r['selections'])
                                                and r['selections'][0]['useful']
                                                for r in chosen])) if chosen else float('nan'),
        'scope_expansion_success_rate': rate(widened, 'widening_helped'),
        'problem_success_rate': rate(chosen, 'solved'),
        'accepted_wrong_updates': float(sum(len(r['wrong']) for r in rows)),
        'selections': len(selections),
        'problems': len(chosen),
    }


def write_extra(out, results: dict[str, list]) -> list:
    """useful_over_time.png: the useful-evidence rate per problem position, mean over rounds."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4), dpi=120)
    for method, rounds in results.items():
        curve = useful_curve([r['problems'] for r in rounds if r])
        if curve.size:
            ax.plot(np.arange(1, curve.size + 1), curve, marker='.', label=method)
    ax.axvline(ADAPTATION * len(KINDS) + 0.5, color='grey', linestyle=':', linewidth=1)
    ax.set_xlabel('learning problem (adaptation | test)')
    ax.set_ylabel('useful evidence selection rate')
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / 'useful_over_time.png'
    fig.savefig(path)
    plt.close(fig)
    return [path]


def useful_curve(rounds: list[list[dict[str, Any]]]) -> np.ndarray:
    """Per problem position: useful selections / selections, pooled over rounds."""
    if not rounds:
        return np.zeros(0)
    n = min(len(r) for r in rounds)
    out = []
    for i in range(n):
        picks = [s['useful'] for r in rounds for s in r[i]['selections']]
        out.append(float(np.mean(picks)) if picks else float('nan'))
    return np.asarray(out)
