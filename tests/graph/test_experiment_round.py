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
    # forgetting measured harder: the known objects again, each first frame colour-cast
    assert first['accuracy_hard_initial'] >= 0.8 and first['forgetting_hard'] <= 0.05


def test_experiment_3_rounds_are_deterministic_on_another_machine():
    """The reordered machine (quick one press away): the proposed method adopts a 3-step
    routine after 2 history executions and 2 verification runs, never fails a trial; the same
    seed gives the same round; Q-learning reaches the same routine by trial and error."""
    from tli_bringup.experiments import routine_adaptation

    first = routine_adaptation.run_round('proposed', 0, scenario='washing_machine_reordered')
    second = routine_adaptation.run_round('proposed', 0, scenario='washing_machine_reordered')
    for result in (first, second):
        result.pop('elapsed_s')
    assert first == second
    assert first['task_success_rate'] == 1.0 and first['average_action_length'] == 3.0
    assert first['adaptation_time'] == 4.0 and first['failed_trial_rate'] == 0.0
    assert first['routine_compression_ratio'] == 1 - 3 / first['initial_length']
    rl = routine_adaptation.run_round('rl', 0, scenario='washing_machine_reordered')
    assert rl['task_success_rate'] == 1.0 and rl['average_action_length'] == 3.0
    assert rl['trials'] >= 2 and rl['adopted_at_task'] >= rl['trials']
