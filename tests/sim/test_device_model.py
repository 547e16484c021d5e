"""Device scenarios and the washing machine's logic (no pybullet)."""

import math
import pathlib

import pytest
import yaml

from tli_common.routines import DECIDE, SENSE
from tli_sim.device import (available_devices, BehaviourSpec, DeviceModel, load_device_scenario,
                            parse_device_scenario)
from tli_sim.scenario import ScenarioError

DEVICE_DIR = pathlib.Path(__file__).resolve().parents[2] / 'src' / 'tli_sim' / 'devices'
LABELS = ('standard', 'heavy', 'quick', 'rinse', 'spin', 'running')
MODES = ('standard', 'heavy', 'quick', 'rinse', 'spin')


def _behaviour(**changes) -> BehaviourSpec:
    spec = dict(power='power', select='program', confirm='start', modes=MODES,
                default_mode='standard', running_lamp='running', boot_time_s=0.2,
                display_latency_s=0.3, confirm_hold_s=0.0)
    spec.update(changes)
    return BehaviourSpec(**spec)


def _press(model: DeviceModel, button: str, t: float, hold: float = 0.1) -> None:
    model.press_down(button, t)
    model.release(button, t + hold)


def _lit(model: DeviceModel, t: float) -> set[str]:
    return {label for label, on in model.lamps(t).items() if on}


# -- the machine's logic ----------------------------------------------------------------------


def test_power_on_selects_the_default_mode_and_lights_its_lamp_later():
    model = DeviceModel(_behaviour(default_mode='heavy'), LABELS)
    assert not model.state(0.0).powered and _lit(model, 5.0) == set()
    _press(model, 'power', 1.0)
    state = model.state(1.0)
    assert state.powered and state.booting and state.selected_mode == 'heavy'
    assert not state.running and math.isnan(state.start_time)
    assert not model.state(1.25).booting
    # display latency 0.3 s: dark until 1.3, then the selected mode's lamp
    assert _lit(model, 1.29) == set()
    assert _lit(model, 1.31) == {'heavy'}


def test_select_cycles_through_the_modes_and_wraps():
    model = DeviceModel(_behaviour(), LABELS)
    _press(model, 'power', 0.0)
    seen = []
    for i in range(len(MODES) + 1):
        _press(model, 'program', 1.0 + i)
        seen.append(model.state(1.05 + i).selected_mode)
    assert seen == ['heavy', 'quick', 'rinse', 'spin', 'standard', 'heavy']
    assert _lit(model, 10.0) == {'heavy'}
    assert model.state(10.0).presses == 7 and model.state(10.0).ignored == 0


def test_presses_while_booting_or_off_are_ignored():
    model = DeviceModel(_behaviour(boot_time_s=0.5), LABELS)
    _press(model, 'program', 0.0)      # off: ignored
    _press(model, 'start', 0.2)        # off: ignored
    _press(model, 'power', 1.0)
    _press(model, 'program', 1.2)      # booting: ignored
    _press(model, 'power', 1.4)        # booting: even power is ignored
    state = model.state(1.45)
    assert state.powered and state.booting and state.selected_mode == 'standard'
    _press(model, 'program', 1.6)      # boot over
    state = model.state(2.0)
    assert state.selected_mode == 'heavy' and not state.booting
    assert (state.presses, state.ignored) == (6, 4)


def test_lamps_show_the_state_of_display_latency_earlier():
    model = DeviceModel(_behaviour(display_latency_s=0.5), LABELS)
    _press(model, 'power', 0.0)
    _press(model, 'program', 1.0)
    assert model.state(1.0).selected_mode == 'heavy'
    assert _lit(model, 1.2) == {'standard'}
    assert _lit(model, 1.5) == {'heavy'}
    # any time may be asked: the history answers
    assert _lit(model, 0.6) == {'standard'} and _lit(model, 0.2) == set()


def test_confirm_starts_the_selected_mode_and_running_ignores_select():
    model = DeviceModel(_behaviour(), LABELS)
    _press(model, 'power', 0.0)
    _press(model, 'program', 0.5)
    _press(model, 'program', 1.0)
    _press(model, 'start', 1.5)
    state = model.state(1.6)
    assert state.running and state.running_mode == 'quick' and state.start_time == 1.5
    assert _lit(model, 2.0) == {'quick', 'running'}
    _press(model, 'program', 2.5)      # running: ignored
    _press(model, 'start', 3.0)        # running: ignored
    state = model.state(3.5)
    assert state.running_mode == 'quick' and state.selected_mode == 'quick'
    assert state.ignored == 2


def test_power_cancels_a_running_mode_and_clears_the_selection():
    model = DeviceModel(_behaviour(), LABELS)
    _press(model, 'power', 0.0)
    _press(model, 'start', 0.5)
    assert model.state(0.7).running_mode == 'standard'
    _press(model, 'power', 1.0)
    state = model.state(1.2)
    assert not state.powered and not state.running and state.selected_mode == ''
    assert state.running_mode == '' and math.isnan(state.start_time)
    assert _lit(model, 2.0) == set()
    _press(model, 'power', 3.0)        # on again: the default mode, not the old one
    _press(model, 'program', 3.5)
    assert model.state(3.6).selected_mode == 'heavy'


def test_confirm_hold_is_checked_on_release():
    model = DeviceModel(_behaviour(confirm_hold_s=0.5), LABELS)
    _press(model, 'power', 0.0)
    model.press_down('start', 1.0)
    assert not model.state(1.2).running           # nothing happens on press_down
    model.release('start', 1.2)                   # held 0.2 s < 0.5 s: ignored
    assert not model.state(1.3).running and model.state(1.3).ignored == 1
    model.press_down('start', 2.0)
    model.release('start', 2.6)                   # held long enough
    state = model.state(2.7)
    assert state.running and state.start_time == 2.6 and state.presses == 3


def test_a_machine_that_wants_its_confirmation_pressed_twice():
    """confirm_presses 2: the first start press changes nothing the lamps show, the second
    starts the selected mode; a select press in between starts the count again."""
    model = DeviceModel(_behaviour(confirm_presses=2), LABELS)
    _press(model, 'power', 0.0)
    _press(model, 'start', 1.0)
    assert not model.state(1.5).running and _lit(model, 2.0) == {'standard'}
    _press(model, 'program', 2.0)                 # the count starts again
    _press(model, 'start', 3.0)
    assert not model.state(3.5).running
    _press(model, 'start', 4.0)
    state = model.state(4.5)
    assert state.running and state.running_mode == 'heavy' and state.start_time == 4.0
    assert state.ignored == 0 and state.presses == 5
    # power off forgets a half-done confirmation
    again = DeviceModel(_behaviour(confirm_presses=2), LABELS)
    _press(again, 'power', 0.0)
    _press(again, 'start', 1.0)
    _press(again, 'power', 2.0)
    _press(again, 'power', 3.0)
    _press(again, 'start', 4.0)
    assert not again.state(4.5).running


def test_a_child_lock_holds_select_and_confirm_until_released():
    """lock: after power-on select and confirm do nothing until the lock button is pressed; a
    second press locks again, and power off locks it."""
    model = DeviceModel(_behaviour(lock='lock'), LABELS)
    assert 'lock' in model.buttons
    _press(model, 'power', 0.0)
    _press(model, 'program', 1.0)
    _press(model, 'start', 2.0)
    state = model.state(2.5)
    assert state.selected_mode == 'standard' and not state.running and state.ignored == 2
    _press(model, 'lock', 3.0)
    _press(model, 'program', 4.0)
    assert _lit(model, 4.5) == {'heavy'}
    _press(model, 'lock', 5.0)                # locked again
    _press(model, 'program', 6.0)
    assert model.state(6.5).selected_mode == 'heavy'
    _press(model, 'lock', 7.0)
    _press(model, 'start', 8.0)
    assert model.state(8.5).running
    _press(model, 'power', 9.0)               # off locks it
    _press(model, 'power', 10.0)
    _press(model, 'program', 11.0)
    assert model.state(11.5).selected_mode == 'standard' and not model.state(11.5).unlocked


def test_a_worn_machine_drops_presses_that_went_in():
    """dropped_presses: a press of a button with a role does nothing with that chance (asked
    of the world's draw); it is registered, counted as dropped and changes no lamp."""
    draws = iter([False, True, False, False, True, False])   # the 2nd and 5th press drop
    model = DeviceModel(_behaviour(dropped_presses=0.1), LABELS, drop=lambda p: next(draws))
    _press(model, 'power', 0.0)
    _press(model, 'program', 1.0)          # dropped: still standard
    assert model.state(1.5).selected_mode == 'standard'
    _press(model, 'program', 2.0)
    _press(model, 'program', 3.0)
    assert _lit(model, 3.5) == {'quick'}
    _press(model, 'start', 4.0)            # dropped: not running
    assert not model.state(4.5).running
    _press(model, 'start', 5.0)
    state = model.state(5.5)
    assert state.running and state.running_mode == 'quick'
    assert (state.presses, state.dropped, state.ignored) == (6, 2, 2)
    # without the key the draw is never asked for
    never = DeviceModel(_behaviour(), LABELS, drop=lambda p: pytest.fail('asked'))
    _press(never, 'power', 0.0)
    assert never.state(0.5).powered


def test_unknown_buttons_bad_edges_and_time_going_backwards_are_value_errors():
    model = DeviceModel(_behaviour(), LABELS)
    with pytest.raises(ValueError, match='unknown button'):
        model.press_down('turbo', 0.0)
    model.press_down('power', 1.0)
    with pytest.raises(ValueError, match='twice'):
        model.press_down('power', 1.1)
    with pytest.raises(ValueError, match='backwards'):
        model.release('power', 0.5)
    model.release('power', 1.2)
    with pytest.raises(ValueError, match='without being pressed'):
        model.release('power', 1.3)
    with pytest.raises(ValueError, match='not in the labels'):
        DeviceModel(_behaviour(), ('standard', 'running'))
    with pytest.raises(ValueError, match='have a role'):
        DeviceModel(_behaviour(), LABELS, ('power', 'program'))


def test_a_button_without_a_role_is_registered_and_ignored():
    model = DeviceModel(_behaviour(), LABELS, ('power', 'program', 'start', 'eco'))
    _press(model, 'power', 0.0)
    _press(model, 'eco', 1.0)
    state = model.state(1.5)
    assert (state.presses, state.ignored) == (2, 1) and state.selected_mode == 'standard'


def test_reset_switches_off_and_forgets():
    model = DeviceModel(_behaviour(), LABELS)
    _press(model, 'power', 5.0)
    model.reset()
    assert model.state(10.0).presses == 0 and not model.state(10.0).powered
    _press(model, 'power', 0.0)        # time starts again
    assert model.state(0.1).powered


# -- the scenario files -----------------------------------------------------------------------


def _base(name: str = 'washing_machine') -> dict:
    return yaml.safe_load((DEVICE_DIR / f'{name}.yaml').read_text())


def test_the_shipped_devices_load_by_name_and_by_path():
    assert {'washing_machine', 'washing_machine_reordered'} <= set(available_devices())
    for name in ('washing_machine', 'washing_machine_reordered'):
        by_name = load_device_scenario(name)
        assert by_name == load_device_scenario(DEVICE_DIR / f'{name}.yaml')
        assert by_name.name == name
        assert by_name.actions() == ('press:power', 'press:program', 'press:start', 'wait',
                                     'observe') or name.endswith('reordered')
        routine = by_name.robot.initial_routine
        assert routine.reactive and routine.acting_actions[0] == 'press:power'
        assert [s.kind for s in routine.steps[1:5]] == ['act', SENSE, SENSE, DECIDE]
        assert routine.steps[1].loop == 0 and routine.steps[1].loop_max == 8
        task = by_name.robot.task
        assert (task.target, task.done_labels) == ('quick', ('quick', 'running'))


def test_the_reordered_machine_differs_in_behaviour_but_not_in_task():
    first = load_device_scenario('washing_machine')
    second = load_device_scenario('washing_machine_reordered')
    b1, b2 = first.device.behaviour, second.device.behaviour
    assert b1.modes.index('quick') - b1.modes.index(b1.default_mode) == 2
    assert b2.modes.index('quick') - b2.modes.index(b2.default_mode) == 1
    assert b1.modes != b2.modes and set(b1.modes) == set(b2.modes)
    assert first.device.display.rows != second.device.display.rows
    assert first.robot.initial_routine == second.robot.initial_routine
    assert first.robot.task.target == second.robot.task.target
    assert set(first.device.button_names) == set(second.device.button_names)


def _error(data: dict, tmp_path) -> str:
    path = tmp_path / 'broken.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError) as info:
        load_device_scenario(path)
    assert str(path) in str(info.value)
    return str(info.value)


def test_bad_files_name_the_file_and_the_key(tmp_path):
    data = _base()
    data['world']['motion']['speed'] = 1.0
    assert 'world.motion.speed: unknown key' in _error(data, tmp_path)

    data = _base()
    data['world']['misses']['probability'] = 1.5
    assert 'world.misses.probability: must be <= 1.0' in _error(data, tmp_path)

    data = _base()
    data['device']['behaviour']['modes'].append('eco')
    assert "device.behaviour.modes[5]: mode 'eco' has no lamp" in _error(data, tmp_path)

    # (behaviour key, bad value, expected text)
    for key, bad, expected in (
            ('select', 'turbo', "device.behaviour.select: unknown button 'turbo'"),
            ('default_mode', 'running', 'device.behaviour.default_mode'),
            ('running_lamp', 'quick', "device.behaviour.running_lamp: 'quick' is also a mode"),
            *[('confirm_presses', v, 'device.behaviour.confirm_presses')
              for v in (0, 1.5, 'twice')],
            ('lock', 'child', "device.behaviour.lock: unknown button 'child'"),
            ('lock', 'start', "device.behaviour.lock: button 'start' already has a role"),
            *[('dropped_presses', v, 'device.behaviour.dropped_presses')
              for v in (-0.1, 0.6, 'often')]):
        data = _base()
        data['device']['behaviour'][key] = bad
        assert expected in _error(data, tmp_path), (key, bad)

    data = _base()
    data['world']['motion']['long_hold_s'] = -1.0
    assert 'world.motion.long_hold_s: must be >= 0' in _error(data, tmp_path)

    data = _base()        # hold actions exist only when the arm can hold
    data['robot']['initial_routine'][-4] = 'hold:start'
    assert "step 5 'hold:start' is not an action of the device" in _error(data, tmp_path)

    data = _base()
    data['device']['buttons'][1]['name'] = 'power'
    assert "device.buttons: duplicate button names ['power']" in _error(data, tmp_path)

    data = _base()
    data['device']['buttons'][0]['position'] = [0.3, 0.0]
    assert 'device.buttons[0].position' in _error(data, tmp_path)

    data = _base()
    data['device']['display']['rows'][1].append('quick')
    assert 'duplicate lamp labels' in _error(data, tmp_path)

    data = _base()
    data['robot']['task']['target'] = 'eco'
    assert 'robot.task.target' in _error(data, tmp_path)

    data = _base()
    data['robot']['initial_routine'].append('press:turbo')
    assert "robot.initial_routine: step 9 'press:turbo' is not an action" in \
        _error(data, tmp_path)

    data = _base()
    data['robot']['initial_routine'][1] = {'loop': ['press:program'], 'max': 3}
    assert 'no judge step' in _error(data, tmp_path)

    data = _base()
    data['world']['arm']['clear_joints'] = [0.0, 1.0]
    assert 'world.arm.clear_joints' in _error(data, tmp_path)

    data = _base()
    data['evaluation']['test_tasks'] = 'five'
    assert 'evaluation.test_tasks: expected an integer' in _error(data, tmp_path)


def test_malformed_and_missing_files():
    with pytest.raises(ScenarioError, match='malformed YAML'):
        parse_device_scenario('name: [', 'x.yaml')
    with pytest.raises(ScenarioError, match='empty'):
        parse_device_scenario('', 'x.yaml')
    with pytest.raises(ScenarioError, match='missing required key'):
        parse_device_scenario('name: a\n', 'x.yaml')
    with pytest.raises(ScenarioError, match='no device scenario of that name'):
        load_device_scenario('no_such_machine')


def test_a_machine_may_power_on_with_one_of_several_modes(tmp_path):
    behaviour = _behaviour(power_on_modes=('standard', 'heavy'))
    picks = iter(['heavy', 'standard'])
    model = DeviceModel(behaviour, LABELS, choose=lambda modes: next(picks))
    _press(model, 'power', 1.0)
    assert model.state(2.0).selected_mode == 'heavy'
    _press(model, 'power', 3.0)
    _press(model, 'power', 4.0)
    assert model.state(5.0).selected_mode == 'standard'
    shared = load_device_scenario('washing_machine_shared').device.behaviour
    assert shared.power_on_modes == ('standard', 'heavy') and shared.default_mode == 'standard'
    data = _base()
    data['device']['behaviour']['default_mode'] = ['standard', 'tumble']
    assert 'default_mode' in _error(data, tmp_path) and 'tumble' in _error(data, tmp_path)
