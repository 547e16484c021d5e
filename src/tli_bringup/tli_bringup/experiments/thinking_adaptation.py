"""Experiment 4: learning-enhanced thinking (which evidence helps which learning need).

Per round, with the round's seed, the robot meets `PER_KIND` instances of each learning need of
experiments 1-3 on their worlds (a recognition need on experiment 1's tabletop: the initial
inputs do not tell the objects apart; a category need on experiment 2's: observations the model
does not explain; a routine need on experiment 3's washing machine: the reactive routine is
slow), interleaved in a seeded order, all sharing the round's K_t. For every problem thinking
selects evidence sources (up to `BUDGET`), learning learns from what the source gave, and
verification decides; a failed direct selection may be widened to related history (scope
expansion). The first `ADAPTATION` problems of each kind are where Phi_t may learn;
the metrics are measured on the rest. In a third of the problems of each kind and phase
(`SHORT_SHARE`) the direct evidence is short (few samples, few unexplained observations, one
execution): there widening the scope is what helps. See `tli_bringup.experiments.problems`
for the sources and `tli_thinking.evidence_loop` for the methods.

Metrics (per round, over the test problems; the tables average them):
* useful_evidence_selection_rate: selections (direct or widened) from which learning made a
  verified update, over all selections;
* average_evidence_cost: evidence batches collected per problem (one per selection);
* repeated_error_rate: failed selections of a (source, scope) that had already failed for the
  same kind of need in this round (an invalid choice made again), over all selections;
* thinking_success_rate: problems whose first plan (first selection) led to a verified update;
* scope_expansion_success_rate: widened selections that found related records and led to a
  verified update, over widened selections (rounds without any are left out of the mean);
* problem_success_rate: problems solved within the budget (reported, not in the paper).
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import pickle
import time
from typing import Any

import numpy as np

from tli_bringup.experiments.problems import (all_sources, Camera, CategoryProblem, Device,
                                              RecognitionProblem, Round, RoutineProblem)
from tli_bringup.experiments.protocol import ExperimentSpec, Metric
from tli_thinking.categories import CategoryCriteria
from tli_thinking.evidence_loop import DIRECT, EvidenceThinking, METHODS
from tli_thinking.evidence_policy import ThinkingMemory
from tli_thinking.reasoning import Protocol

DEFAULT_SCENARIO = 'feature_adaptation,output_adaptation,washing_machine'
KINDS = ('inputs', 'outputs', 'actions')
PER_KIND = 12
ADAPTATION = 8          # per kind; the rest are test problems
SHORT_SHARE = 1 / 3     # problems whose direct evidence is short
BUDGET = 3
SIZES = {
    'recognition_batch': 30, 'recognition_short': 8, 'recognition_holdout': 16,
    'category_known': 24, 'category_new': 8, 'category_short': 3, 'category_distractors': 3,
    'routine_executions': 2, 'routine_short': 1,
}
CACHE_DIR = 'output/thinking_adaptation/world_cache'
CRITERIA = CategoryCriteria(min_instances=6, min_sources=1, resamples=10)

SPEC = ExperimentSpec(
    name='thinking_adaptation',
    title='Experiment 4: learning-enhanced thinking',
    methods=METHODS,
    metrics=(Metric('useful_evidence_selection_rate', 'Useful'),
             Metric('average_evidence_cost', 'Cost'),
             Metric('repeated_error_rate', 'Repeat'),
             Metric('thinking_success_rate', 'Think'),
             Metric('scope_expansion_success_rate', 'Scope'),
             Metric('problem_success_rate', 'Solved')),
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


class Worlds:
    """The three simulated worlds of a round and the problem factories on them."""

    def __init__(self, scenario: str, round_: Round, replay: dict | None = None) -> None:
        from tli_sim.device import load_device_scenario
        from tli_sim.device_world import DeviceWorld
        from tli_sim.scenario import load_scenario
        from tli_sim.world import World

        names = [n.strip() for n in scenario.split(',')]
        if len(names) != 3:
            raise ValueError(f'experiment 4 needs three scenarios (recognition, category, '
                             f'device), comma-separated; got {scenario!r}')
        self.round = round_
        recognition, category = load_scenario(names[0]), load_scenario(names[1])
        self._worlds = [World(recognition, round_.seed), World(category, round_.seed + 1),
                        DeviceWorld(load_device_scenario(names[2]), round_.seed + 2)]
        replay = replay or {}
        self.recognition = Camera(self._worlds[0], round_, replay.get('recognition', ()))
        self.category = Camera(self._worlds[1], round_, replay.get('category', ()))
        self.device = Device(self._worlds[2], round_)
        objects = category.objects
        self.new = list(category.evaluation.new_categories)
        self.distractors = list(category.evaluation.distractors)
        self.known = [o.name for o in objects
                      if o.labelled and o.category not in self.new + self.distractors]
        self.sources = all_sources(list(recognition.perception.offered_features))

    def made(self) -> dict:
        return {'recognition': self.recognition.made, 'category': self.category.made}

    def close(self) -> None:
        for world in self._worlds:
            world.close()

    def problem(self, kind: str, short: bool):
        s = SIZES
        if kind == 'inputs':
            scenario = self.recognition.world.scenario
            return RecognitionProblem(
                self.recognition, scenario.perception.initial_features,
                s['recognition_short'] if short else s['recognition_batch'],
                s['recognition_holdout'], self.sources, Protocol())
        if kind == 'outputs':
            scenario = self.category.world.scenario
            return CategoryProblem(
                self.category, scenario.perception.initial_features, self.known, self.new,
                self.distractors, s['category_known'],
                s['category_short'] if short else s['category_new'],
                s['category_distractors'], self.sources, CRITERIA)
        return RoutineProblem(self.device, self.device.scenario.robot.initial_routine,
                              s['routine_short'] if short else s['routine_executions'],
                              self.sources)


def _cache_file(cache_dir: str, scenario: str, seed: int) -> pathlib.Path | None:
    """Where the tabletop observations of a round are kept for the other methods' runs: keyed
    by everything that decides them (scenario files, sizes, the problem and perception code)."""
    if not cache_dir:
        return None
    from tli_bringup.experiments import problems
    from tli_perception import features
    from tli_sim.scenario import resolve_scenario

    key = hashlib.sha1()
    for name in scenario.split(',')[:2]:
        key.update(resolve_scenario(name.strip()).read_bytes())
    for module in (problems, features):
        key.update(pathlib.Path(module.__file__).read_bytes())
    key.update(json.dumps([SIZES, PER_KIND, ADAPTATION, sorted(KINDS)]).encode())
    return pathlib.Path(cache_dir) / f'round_{seed}_{key.hexdigest()[:12]}.pickle'


def run_round(method: str, index: int, scenario: str = DEFAULT_SCENARIO,
              base_seed: int = 1000, memory: ThinkingMemory | None = None,
              cache_dir: str = CACHE_DIR, per_kind: int = PER_KIND,
              adaptation: int = ADAPTATION) -> dict[str, Any]:
    """One round of one method; every method of a round meets the same problems.

    ``memory``: Phi_t to start from (the demo's persisted one); a fresh one when None.
    ``cache_dir``: where the round's tabletop observations are kept for the other methods
    ('' : render them every time; the results are the same either way). ``per_kind`` and
    ``adaptation``: a shorter round (the demo's).
    """
    from tli_memory.store import KnowledgeStore

    seed = base_seed + index
    started = time.monotonic()
    round_ = Round(KnowledgeStore(), seed)
    thinking = EvidenceThinking(method, seed=seed, budget=BUDGET,
                                memory=memory if memory is not None else ThinkingMemory())
    cache = _cache_file(cache_dir, scenario, seed) if (per_kind, adaptation) == (
        PER_KIND, ADAPTATION) else None
    replay = None
    if cache is not None and cache.exists():
        with open(cache, 'rb') as f:
            replay = pickle.load(f)
    worlds = Worlds(scenario, round_, replay)
    rows = []
    try:
        order = schedule(np.random.default_rng(seed), per_kind, adaptation)
        for number, (kind, short, phase) in enumerate(order):
            round_.problem = number
            problem = worlds.problem(kind, short)
            result = thinking.solve(problem)
            rows.append({
                'problem': number, 'kind': kind, 'short': short, 'phase': phase,
                'direct_records': int(problem.direct_records()), 'solved': result.solved,
                'cost': result.cost,
                'selections': [{'source': s.source, 'scope': s.scope, 'expansion': s.expansion,
                                'records': s.records, 'related': s.related, 'useful': s.useful,
                                'widening_helped': s.widening_helped,
                                'repeated_error': s.repeated_error, 'reason': s.reason}
                               for s in result.selections]})
        if cache is not None and replay is None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            tmp = cache.with_name(f'{cache.name}.{os.getpid()}.tmp')
            with open(tmp, 'wb') as f:
                pickle.dump(worlds.made(), f)
            os.replace(tmp, cache)
    finally:
        worlds.close()
    return {'seed': seed, 'scenario': scenario, **round_metrics(rows),
            'adaptation': round_metrics([r for r in rows if r['phase'] == 'adaptation']),
            'per_kind': {k: round_metrics([r for r in rows if r['kind'] == k
                                           and r['phase'] == 'test']) for k in KINDS},
            'phi': thinking.memory.to_dict(), 'problems': rows,
            'elapsed_s': round(time.monotonic() - started, 2)}


def round_metrics(rows: list[dict[str, Any]], phase: str = 'test') -> dict[str, float]:
    """The metrics of the module docstring over the rows of one phase (all when none match)."""
    chosen = [r for r in rows if r['phase'] == phase] or rows
    selections = [s for r in chosen for s in r['selections']]
    widened = [s for s in selections if s['scope'] != DIRECT]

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
