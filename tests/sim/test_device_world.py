"""The device world (pybullet, no ROS): presses register only through contact, misses, timing."""

import dataclasses
import math
import pathlib
import sys
import time

import numpy as np
import pytest

from tli_sim.device import DeviceScenario, load_device_scenario
from tli_sim.device_world import BUTTON_TRAVEL, DeviceWorld, SWITCH_ON

OPEN_LOOP = ('press:power', 'press:program', 'press:program', 'press:start')
REACTIVE = ('press:power', 'press:program', 'wait', 'observe', 'press:program', 'wait',
            'observe', 'press:start', 'wait', 'observe')


def _misses(scenario: DeviceScenario, probability: float) -> DeviceScenario:
    misses = dataclasses.replace(scenario.world.misses, probability=probability)
    return dataclasses.replace(scenario, world=dataclasses.replace(scenario.world,
                                                                   misses=misses))


@pytest.fixture(scope='module')
def machine() -> DeviceScenario:
    return _misses(load_device_scenario('washing_machine'), 0.0)


@pytest.fixture(scope='module')
def reordered() -> DeviceScenario:
    return _misses(load_device_scenario('washing_machine_reordered'), 0.0)


def test_description_and_actions(machine):
    with DeviceWorld(machine) as world:
        assert world.actions() == ('press:power', 'press:program', 'press:start', 'wait',
                                   'observe')
        d = world.description()
        assert d.name == 'washing_machine' and d.buttons == ('power', 'program', 'start')
        assert d.indicator_labels == ('standard', 'heavy', 'quick', 'rinse', 'spin', 'running')
        assert d.indicator_rows == (5, 1)
        assert world.seed == machine.seed and world.sim_time == 0.0
        assert world.time_step_ns == 5_000_000
        with pytest.raises(ValueError, match='unknown action'):
            world.run('press:turbo')
        with pytest.raises(ValueError, match='unknown action'):
            world.run('judge')


def test_power_program_twice_start_runs_quick(machine):
    with DeviceWorld(machine, seed=3) as world:
        outcomes = [world.run(a) for a in OPEN_LOOP]
        truth = world.truth()
    assert all(o.success and o.attempts == 1 for o in outcomes)
    assert outcomes[0].outcome == 'pressed power (1 attempt)'
    assert truth.powered and truth.running and truth.running_mode == 'quick'
    assert truth.presses == 4 and truth.missed_presses == 0
    assert 0.0 < truth.start_time < truth.sim_time
    total = sum(o.duration for o in outcomes)
    assert total == pytest.approx(truth.sim_time)
    assert total < machine.robot.task.time_limit_s - 0.5
    for o in outcomes:
        assert 0.3 <= o.duration <= 2.0


def test_the_reordered_machine_needs_one_program_press(reordered):
    with DeviceWorld(reordered) as world:
        for action in ('press:power', 'press:program', 'press:start'):
            assert world.run(action).success
        truth = world.truth()
    assert truth.running and truth.running_mode == 'quick' and truth.presses == 3


def test_presses_register_only_through_contact(machine):
    with DeviceWorld(machine) as world:
        home_tip = world.fingertip()
        for action in ('wait', 'observe', 'wait'):
            result = world.run(action)
            assert result.success
            assert world.truth().presses == 0
            assert max(world.peak_travel().values()) < 1e-4
        assert math.dist(home_tip, world.fingertip()) > 0.3   # the arm really moved
        world.run('press:program')
        travel = world.peak_travel()
        # the button's joint went in past the switch point; the others stayed out
        assert travel['program'] > SWITCH_ON * BUTTON_TRAVEL
        assert travel['power'] < 1e-4 and travel['start'] < 1e-4
        assert world.button_travel()['program'] < 1e-3       # the spring pushed it out again
        truth = world.truth()
        assert truth.presses == 1 and not truth.powered      # off: program is ignored


def test_observe_clears_the_arm_and_wait_only_passes_time(machine):
    with DeviceWorld(machine) as world:
        world.run('press:power')
        before = world.sim_time
        result = world.run('wait')
        assert result.duration == pytest.approx(machine.world.motion.wait_s)
        assert world.sim_time == pytest.approx(before + machine.world.motion.wait_s)
        result = world.run('observe')
        assert result.success and 0.2 < result.duration < 2.0
        joints = np.array(world.arm_joint_positions())
        clear = np.array(machine.world.arm.clear_joints)
        assert np.max(np.abs(joints - clear)) < 0.01


def test_a_world_that_always_misses_registers_nothing(machine):
    scenario = _misses(machine, 1.0)
    attempts = scenario.world.misses.max_attempts
    with DeviceWorld(scenario) as world:
        result = world.run('press:power')
        truth = world.truth()
        travel = world.peak_travel()
    assert not result.success and result.attempts == attempts
    assert result.outcome == f'power did not go in ({attempts} attempts)'
    assert truth.presses == 0 and truth.missed_presses == attempts and not truth.powered
    assert max(travel.values()) < 1e-4      # the finger landed beside the button


def test_retries_overcome_occasional_misses(machine):
    scenario = _misses(machine, 0.3)
    with DeviceWorld(scenario, seed=5) as world:
        results = [world.run(a) for a in OPEN_LOOP]
        truth = world.truth()
    assert all(r.success for r in results), results
    assert truth.missed_presses > 0
    assert sum(r.attempts for r in results) == 4 + truth.missed_presses
    assert any(r.attempts > 1 and f'({r.attempts} attempts)' in r.outcome for r in results)
    assert truth.running_mode == 'quick' and truth.presses == 4


def test_same_seed_same_outcomes_and_coexisting_worlds(machine):
    scenario = _misses(machine, 0.3)
    sequence = ('press:power', 'press:program', 'wait', 'observe', 'press:start')
    with DeviceWorld(scenario, seed=9) as a, DeviceWorld(scenario, seed=9) as b:
        runs_a, runs_b = [], []
        for action in sequence:        # interleaved: the two clients do not interfere
            runs_a.append(a.run(action))
            runs_b.append(b.run(action))
        assert runs_a == runs_b
        assert a.truth() == b.truth() and a.truth().running
        assert a.sim_time_ns == b.sim_time_ns
        a.reset(9)
        again = [a.run(action) for action in sequence]
        assert again == runs_a
        assert a.truth().sim_time == b.truth().sim_time


def test_reset_switches_off_and_returns_home(machine):
    with DeviceWorld(machine) as world:
        home = world.arm_joint_positions()
        world.run('press:power')
        assert world.truth().powered
        world.reset(4)
        truth = world.truth()
        assert not truth.powered and truth.presses == 0 and truth.sim_time == 0.0
        assert world.seed == 4
        assert np.allclose(world.arm_joint_positions(), home)


def test_timings(machine):
    """Sim seconds per action and wall milliseconds (printed with -s)."""
    with DeviceWorld(machine) as world:
        wall = time.perf_counter()
        press = world.run('press:power')
        press_ms = (time.perf_counter() - wall) * 1e3
        observe = world.run('observe')
        wait = world.run('wait')
        world.render()
        wall = time.perf_counter()
        for _ in range(5):
            world.render()
        render_ms = (time.perf_counter() - wall) / 5 * 1e3
        reactive_world_total = sum(world.run(a).duration for a in REACTIVE[1:])
    with DeviceWorld(machine) as world:
        reactive = sum(world.run(a).duration for a in REACTIVE)
        assert world.truth().running_mode == 'quick'
    with DeviceWorld(machine) as world:
        open_loop = sum(world.run(a).duration for a in OPEN_LOOP)
    limit = machine.robot.task.time_limit_s
    print(f'\npress {press.duration:.2f} s sim / {press_ms:.0f} ms wall, observe '
          f'{observe.duration:.2f} s, wait {wait.duration:.2f} s, render {render_ms:.1f} ms; '
          f'reactive {reactive:.2f} s, open loop {open_loop:.2f} s, limit {limit} s')
    assert 0.3 <= press.duration <= 2.0
    assert 0.2 <= observe.duration <= 2.0
    assert reactive_world_total > 0
    assert open_loop < limit - 0.8 < limit + 0.8 < reactive


def test_the_benchmark_presses_a_button_the_device_file_names(tmp_path):
    """A device whose buttons are named otherwise is timed too: the benchmark reads its buttons
    from the file (it once pressed 'power' whatever the device had)."""
    from tli_sim.device import resolve_device
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2] / 'scripts'))
    from bench_sim import device_benchmark as benchmark
    text = resolve_device('washing_machine').read_text()
    path = tmp_path / 'renamed.yaml'
    for old, new in (('name: power', 'name: mains'), ('power: power', 'power: mains'),
                     ('press:power', 'press:mains')):
        text = text.replace(old, new)
    path.write_text(text)
    figures = benchmark(str(path))
    assert figures['button'] == 'press:mains' and figures['press_sim_s'] > 0
    with pytest.raises(ValueError, match='unknown button'):
        benchmark(str(path), button='power')


def test_a_hold_keeps_the_button_in_and_takes_effect_when_it_lets_go():
    """long_hold_s offers hold:<button>: on a machine whose start must be held 1 s, a press
    starts nothing and a hold starts the program, on its release, where the robot feels it."""
    machine = _misses(load_device_scenario('washing_machine_hold'), 0.0)
    assert 'hold:start' in machine.actions() and 'hold:start' not in load_device_scenario(
        'washing_machine').actions()
    with DeviceWorld(machine, 0) as world:
        for action in ('press:power', 'press:program', 'press:program', 'press:start', 'wait'):
            world.run(action)
        assert not world.truth().running
        held = world.run('hold:start')
        assert held.success and held.outcome.startswith('held 1.20 s start')
        truth = world.truth()
        assert truth.running and truth.running_mode == 'quick'
        assert abs(held.felt_at - truth.start_time) < 0.05   # the finger lets go a little first
        assert held.duration > machine.world.motion.long_hold_s
