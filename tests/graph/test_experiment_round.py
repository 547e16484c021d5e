"""One experiment-1 round through the composed graph: same seed, same result; sane metrics."""

from tli_bringup.experiments import feature_adaptation


def _strip(result: dict) -> dict:
    return {k: v for k, v in result.items() if k != 'elapsed_s'}


def test_a_round_is_deterministic_and_discovers_the_useful_feature():
    first = feature_adaptation.run_round('proposed', 3)
    second = feature_adaptation.run_round('proposed', 3)
    assert _strip(first) == _strip(second)
    assert first['useful_feature_discovery_rate'] == 1.0
    assert first['false_feature_acceptances'] == 0.0
    assert first['accuracy_after_adaptation'] >= 0.85
    assert first['evidence_cost'] > 0 and first['adaptation_steps'] >= 1


def test_the_fixed_baseline_never_changes_its_inputs():
    result = feature_adaptation.run_round('fixed', 3)
    assert result['final_features'] == result['initial_features']
    assert result['evidence_cost'] == 0.0 and result['adaptation_steps'] == 0.0


def test_an_unseen_world_in_the_same_format_works_too():
    """A scenario where texture, not colour, tells the objects apart: nothing is hard-wired."""
    from tli_sim.scenario import load_scenario

    world = load_scenario('feature_adaptation_texture')
    result = feature_adaptation.run_round('proposed', 0, scenario='feature_adaptation_texture')
    assert set(result['added_features']) == set(world.evaluation.useful_features)
    assert result['accuracy_after_adaptation'] >= 0.8


def test_an_experiment_2_round_is_deterministic_in_an_unseen_open_world():
    """Experiment 2 on a world where the new category differs in shape, not colour."""
    from tli_bringup.experiments import output_adaptation

    first = output_adaptation.run_round('proposed', 0, scenario='output_adaptation_shapes')
    second = output_adaptation.run_round('proposed', 0, scenario='output_adaptation_shapes')
    assert _strip(first) == _strip(second)
    assert first['new_category_formation_accuracy'] == 1.0
    assert first['false_category_creation_rate'] == 0.0
    assert first['model_update_success_rate'] == 1.0
    assert first['unknown_detection_rate'] >= 0.9
    assert first['forgetting_rate'] <= 0.05
