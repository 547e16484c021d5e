"""The graph in a world whose look drifts: the deployed model is learned again when its
accuracy on new labelled evidence drops, not before (thinking's accuracy watch)."""

from __future__ import annotations

import time

from tli_bringup.graph import composed_graph
from tli_bringup.graph_config import GraphConfig
from tli_sim.scenario import load_scenario

SCENARIO = 'drift'
WATCH = {'autonomous': True, 'autonomous_period': 0.3, 'watch_window': 40,
         'evaluate_every': 100_000,      # no evaluation by count: only the watch starts one
         'evidence_batch': 24, 'holdout_batch': 16, 'verify.repeats': 4}


def _idle(driver, seconds: float) -> None:
    """Let the autonomous watch look at what came in (it runs every autonomous_period)."""
    end = time.monotonic() + seconds
    driver.spin_until(lambda: time.monotonic() > end, seconds + 5.0, 'time to pass')


def test_a_drifting_look_gets_the_model_learned_again_once_its_accuracy_drops():
    world = load_scenario(SCENARIO)
    drift = world.object('apple').drift
    with composed_graph(GraphConfig(scenario=SCENARIO, seed=21,
                                    thinking_overrides=WATCH)) as driver:
        driver.wait_for_graph()
        driver.wait_in_memory(driver.present(20, labelled=True), labelled=True)
        driver.adapt()
        first = driver.objects[-1].model.model_id
        assert first
        # the rest of the labelled episodes before the drift starts (a whole watch window):
        # the watch judges M_0 on them and finds nothing to learn
        before = driver.present(drift.after - 20, labelled=True)
        assert len(before) >= WATCH['watch_window']
        driver.wait_in_memory(before, labelled=True)
        _idle(driver, 3.0)
        assert driver.objects[-1].model.model_id == first
        assert driver.state.cycles == 1 or driver.state.phase == 0
        # the apples ripen: the model is learned again on what memory now holds
        ripening = driver.present(drift.until - drift.after + 60, labelled=True)
        driver.wait_in_memory(ripening, labelled=True)
        driver.spin_until(lambda: driver.objects[-1].model.model_id != first, 60.0,
                          'thinking to learn M_t again once the apples ripened')
        driver.spin_until(lambda: driver.state.phase == 0, 60.0, 'thinking to settle')
        final = driver.objects[-1].model.model_id
        # the first model was wrong on ripe apples; the new one is right on them and still on
        # the others
        ripe = driver.present(12, labelled=False, object_name='apple')
        assert driver.recognize(ripe, first).count('apple') <= 6
        assert driver.recognize(ripe, final).count('apple') >= 11
        others = [e for name in ('tomato', 'cup')
                  for e in driver.present(6, labelled=False, object_name=name)]
        assert driver.recognize(others, final) == driver.truth(others)
