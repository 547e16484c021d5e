"""Experiment 1 (input feature adaptation) through the composed TLI graph.

Per round: a fresh graph with the round's seed; the world presents `train_per_round` labelled
episodes; thinking runs the Adapt loop (its strategy is the method); the world then presents
`test_per_round` unlabelled episodes which the final model recognises; the evaluator compares with
the world's ground truth and with the scenario's `evaluation.useful_features`.
"""

from __future__ import annotations

from collections.abc import Mapping
import time
from typing import Any

import numpy as np

from tli_bringup.experiments.protocol import ExperimentSpec, Metric, round_bag
from tli_bringup.graph import composed_graph
from tli_bringup.graph_config import GraphConfig

SPEC = ExperimentSpec(
    name='feature_adaptation',
    title='Experiment 1: input feature adaptation',
    methods=('fixed', 'random', 'proposed'),
    metrics=(Metric('accuracy_after_adaptation', 'Acc.'),
             Metric('useful_feature_discovery_rate', 'Disc.'),
             Metric('false_feature_acceptances', 'False'),
             Metric('adaptation_steps', 'Steps', 2),
             Metric('evidence_cost', 'Cost', 1)),
    paper={'fixed': {'accuracy_after_adaptation': 0.419, 'useful_feature_discovery_rate': 0.0,
                     'false_feature_acceptances': 0.0, 'adaptation_steps': 0.0},
           'random': {'accuracy_after_adaptation': 0.704,
                      'useful_feature_discovery_rate': 0.633,
                      'false_feature_acceptances': 1.833, 'adaptation_steps': 2.4},
           'proposed': {'accuracy_after_adaptation': 0.845,
                        'useful_feature_discovery_rate': 0.933,
                        'false_feature_acceptances': 0.3, 'adaptation_steps': 1.5}},
    plots=(('accuracy_after_adaptation', 'accuracy'), ('evidence_cost', 'evidence_cost')),
)
DEFAULT_SCENARIO = 'feature_adaptation'


def run_round(method: str, index: int, scenario: str = DEFAULT_SCENARIO,
              base_seed: int = 1000, bag_dir: str = '',
              params: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """One round of one method; every method of a round sees the same world seed."""
    from tli_sim.scenario import load_scenario

    world = load_scenario(scenario)
    seed = base_seed + index
    started = time.monotonic()
    bag = round_bag(bag_dir, method, index) if bag_dir else ''
    config = GraphConfig(scenario=scenario, seed=seed, strategy=method, bag=bag,
                         recognition=False, lean=True, params=params)
    with composed_graph(config, quiet=True) as driver:
        driver.wait_for_graph()
        initial = list(driver.objects[-1].input_features)
        train = driver.present(world.protocol.train_per_round, labelled=True)
        driver.wait_in_memory(train, labelled=True)
        result = driver.adapt()
        final = driver.objects[-1]
        test = driver.present(world.protocol.test_per_round, labelled=False)
        predicted = driver.recognize(test, final.model.model_id)
        truth = driver.truth(test)
        added = [f for f in final.input_features if f not in initial]
        useful = list(world.evaluation.useful_features)
        return {
            'seed': seed,
            'bag': bag,
            'scenario': scenario,
            'accuracy_after_adaptation': float(np.mean([p == t
                                                        for p, t in zip(predicted, truth)])),
            'useful_feature_discovery_rate': float(all(u in added for u in useful)),
            'false_feature_acceptances': float(sum(f not in useful for f in added)),
            'adaptation_steps': float(result.accepted_updates + result.rejected_updates),
            'evidence_cost': float(driver.state.evidence_cost),
            'initial_features': initial,
            'final_features': list(final.input_features),
            'added_features': added,
            'cycles': int(result.cycles),
            'verifications': [{'candidate_id': v.candidate_id, 'accepted': bool(v.accepted),
                               'mean_improvement': v.mean_improvement, 'reason': v.reason}
                              for v in driver.verifications],
            'model': {'model_id': final.model.model_id, 'model_type': final.model.model_type,
                      'validation_score': final.model.validation_score},
            'elapsed_s': round(time.monotonic() - started, 2),
        }
