"""Device scenarios (a washing machine the robot operates) and the device's logic (no pybullet).

A device scenario file describes the world the robot works in (camera, arm, motion and the
chance that a press misses), the device (its body, buttons on the front panel, the lamp legend
of its display and its hidden behaviour), what the robot is given (the task and the initial,
reactive routine) and how it is evaluated. DeviceModel is the machine's logic: it only ever
sees button edges (press_down / release) with their sim times, and answers what the display
shows and what the true state is.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
import math
import os
from pathlib import Path
from typing import Any

import yaml

from tli_common.routines import JUDGE, parse_routine, Routine, RoutineError
from tli_sim.scenario import (_join, _kind, _Reader, available_files, CameraSpec, data_dirs,
                              read_text, resolve_file, ScenarioError)

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]

PRESS_PREFIX = 'press:'
HOLD_PREFIX = 'hold:'
WAIT = 'wait'
OBSERVE = 'observe'
BUTTON_GAP = 0.005   # [m] least clearance between two buttons' rims
BEZEL = 0.035        # [m] the raised bezel around a button reaches this far beyond its rim
LAMP_GAP = 0.002     # [m] least clearance between neighbouring lamps

__all__ = ['ScenarioError']   # re-exported: device files fail with the scenario loader's error


# ---------------------------------------------------------------------------------------------
# Specs


@dataclass(frozen=True)
class DeviceArmSpec:
    """The robot arm in front of the device, loaded from pybullet_data."""

    urdf: str                        # relative to pybullet_data, e.g. kuka_iiwa/model.urdf
    base_position: Vec3              # [m], world frame
    base_yaw: float                  # [deg]
    home_joints: tuple[float, ...]   # pose after reset [rad]
    clear_joints: tuple[float, ...]  # pose that leaves the display visible to the camera [rad]


@dataclass(frozen=True)
class DevicePhysicsSpec:
    time_step: float   # [s]
    gravity: float     # [m/s^2], pointing down


@dataclass(frozen=True)
class MotionSpec:
    """How the arm moves and presses."""

    max_joint_speed: float     # [rad/s] per joint
    approach_distance: float   # [m] in front of a button's surface before and after a push
    press_depth: float         # [m] the push goes this far beyond the button's surface
    hold_s: float              # [s] the pushed-in pose is held this long
    settle_tolerance: float    # [rad] a move ends when every joint is this close to its target
    wait_s: float              # [s] duration of 'wait'
    long_hold_s: float = 0.0   # [s] > 0: hold:<button> actions keep a button pushed in this long

    @property
    def holds(self) -> bool:
        """Whether the arm offers hold:<button> actions."""
        return self.long_hold_s > 0


@dataclass(frozen=True)
class MissSpec:
    probability: float   # world: chance that one press attempt misses the button [0..1]
    max_attempts: int    # robot: attempts of its press primitive before it gives up


@dataclass(frozen=True)
class DeviceWorldSpec:
    camera: CameraSpec
    arm: DeviceArmSpec
    physics: DevicePhysicsSpec
    motion: MotionSpec
    misses: MissSpec


@dataclass(frozen=True)
class BodySpec:
    """The device's body: a static box whose -x face (facing the arm) is the front panel."""

    half_extents: Vec3   # [m]
    position: Vec3       # centre [m], world frame
    rgb: Vec3            # [0..1]


@dataclass(frozen=True)
class ButtonSpec:
    name: str
    position: Vec2   # [right, up] from the panel centre, seen from the front [m]
    radius: float    # [m]


@dataclass(frozen=True)
class DisplaySpec:
    """The lamps and the legend printed beside them, row by row, each row left to right."""

    rows: tuple[tuple[str, ...], ...]
    centre: Vec2 = (0.0, 0.12)        # [right, up] of the lamp block's centre [m]
    pitch: Vec2 = (0.05, 0.04)        # lamp spacing within a row, and between rows [m]
    lamp_size: Vec2 = (0.028, 0.018)  # width, height of a lamp [m]

    @property
    def labels(self) -> tuple[str, ...]:
        """Every lamp's label, row-major."""
        return tuple(label for row in self.rows for label in row)

    @property
    def row_sizes(self) -> tuple[int, ...]:
        return tuple(len(row) for row in self.rows)

    def lamp_positions(self) -> dict[str, Vec2]:
        """[right, up] of each lamp's centre on the panel; rows centred on centre."""
        out: dict[str, Vec2] = {}
        top = self.centre[1] + 0.5 * (len(self.rows) - 1) * self.pitch[1]
        for r, row in enumerate(self.rows):
            for i, label in enumerate(row):
                out[label] = (self.centre[0] + (i - 0.5 * (len(row) - 1)) * self.pitch[0],
                              top - r * self.pitch[1])
        return out


@dataclass(frozen=True)
class BehaviourSpec:
    """The machine's hidden logic (only the simulator and the evaluator read it)."""

    power: str                 # button that toggles power
    select: str                # button that advances the selected mode
    confirm: str               # button that starts the selected mode
    modes: tuple[str, ...]     # order select cycles through (wraps); lamp labels
    default_mode: str          # selected after power-on (the first of power_on_modes)
    running_lamp: str          # lamp lit while running
    boot_time_s: float = 0.0        # presses within this time after power-on are ignored
    display_latency_s: float = 0.0  # lamps show the state as it was this long ago
    confirm_hold_s: float = 0.0     # > 0: confirm must be held this long (checked on release)
    confirm_presses: int = 1        # confirm presses in a row (no other button between) to start
    dropped_presses: float = 0.0    # chance that a registered press does nothing (a worn contact)
    lock: str = ''                  # a child lock's button: select and confirm do nothing after
    #                                 power-on until it is pressed (again: locked); '' no lock
    power_on_modes: tuple[str, ...] = ()  # > 1: the mode after power-on is drawn from these


@dataclass(frozen=True)
class DeviceSpec:
    body: BodySpec
    buttons: tuple[ButtonSpec, ...]
    display: DisplaySpec
    behaviour: BehaviourSpec

    @property
    def button_names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.buttons)

    def button(self, name: str) -> ButtonSpec:
        for spec in self.buttons:
            if spec.name == name:
                return spec
        raise ValueError(f'unknown button {name!r}; the device has {list(self.button_names)}')


@dataclass(frozen=True)
class TaskSpec:
    """What the robot is asked to do."""

    target: str                     # the mode to run
    done_labels: tuple[str, ...]    # lamps that must all be lit at the end
    time_limit_s: float             # [s] sim time


@dataclass(frozen=True)
class RobotSpec:
    """What the robot is given (passed to thinking as parameters)."""

    task: TaskSpec
    initial_routine: Routine


@dataclass(frozen=True)
class DeviceEvaluationSpec:
    test_tasks: int


@dataclass(frozen=True)
class DeviceScenario:
    """A complete, validated device scenario file."""

    name: str
    description: str
    seed: int
    world: DeviceWorldSpec
    device: DeviceSpec
    robot: RobotSpec
    evaluation: DeviceEvaluationSpec
    path: str = field(default='', compare=False)

    def actions(self) -> tuple[str, ...]:
        """Every action the device world runs: press:<button> per button (and hold:<button>
        when the arm has a long hold, world.motion.long_hold_s), wait, observe."""
        return device_actions(self.device.button_names, self.world.motion.holds)


def device_actions(buttons: tuple[str, ...], hold: bool = False) -> tuple[str, ...]:
    holds = tuple(f'{HOLD_PREFIX}{b}' for b in buttons) if hold else ()
    return tuple(f'{PRESS_PREFIX}{b}' for b in buttons) + holds + (WAIT, OBSERVE)


# ---------------------------------------------------------------------------------------------
# Loading


def device_dirs() -> list[Path]:
    """Where bare device names are looked up: the installed share dir, then the source dir."""
    return data_dirs('devices')


def available_devices() -> list[str]:
    """Names of every device scenario file found in device_dirs()."""
    return available_files('devices')


def resolve_device(path_or_name: str | os.PathLike) -> Path:
    """A path or a bare name (e.g. 'washing_machine') -> an existing file path."""
    return resolve_file(path_or_name, 'devices', 'device scenario')


def load_device_scenario(path_or_name: str | os.PathLike) -> DeviceScenario:
    """Load and validate a device scenario file (a path, or a bare name)."""
    path = resolve_device(path_or_name)
    return parse_device_scenario(read_text(path), str(path))


def parse_device_scenario(text: str, source: str = '<string>') -> DeviceScenario:
    """Validate YAML text; source names the file in error messages."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f'{source}: malformed YAML: {exc}') from exc
    return replace(_DeviceReader(source).scenario(data), path=source)


class _DeviceReader(_Reader):
    """The scenario reader's primitives, with the sections of a device scenario."""

    def scenario(self, data: Any) -> DeviceScenario:
        if data is None:
            raise self.fail('', 'the file is empty')
        top = self.mapping(data, '', ('name', 'world', 'device', 'robot', 'evaluation'),
                           ('description', 'seed'))
        description = top.get('description', '')
        if not isinstance(description, str):
            raise self.fail('description', f'expected a string, got {_kind(description)}')
        world = self.device_world(top['world'], 'world')
        device = self.device(top['device'], 'device')
        return DeviceScenario(
            name=self.string(top['name'], 'name'),
            description=description,
            seed=self.integer(top.get('seed', 0), 'seed', minimum=0),
            world=world, device=device,
            robot=self.robot(top['robot'], 'robot', device, world.motion.holds),
            evaluation=self.device_evaluation(top['evaluation'], 'evaluation'))

    # -- world --------------------------------------------------------------------------------

    def device_world(self, value: Any, path: str) -> DeviceWorldSpec:
        m = self.mapping(value, path, ('camera', 'arm', 'physics', 'motion', 'misses'))
        return DeviceWorldSpec(
            camera=self.camera(m['camera'], _join(path, 'camera')),
            arm=self.device_arm(m['arm'], _join(path, 'arm')),
            physics=self.device_physics(m['physics'], _join(path, 'physics')),
            motion=self.motion(m['motion'], _join(path, 'motion')),
            misses=self.misses(m['misses'], _join(path, 'misses')))

    def joints(self, value: Any, path: str) -> tuple[float, ...]:
        if not isinstance(value, list) or not value:
            raise self.fail(path, f'expected a non-empty list of angles, got {_kind(value)}')
        return tuple(self.number(j, f'{path}[{i}]') for i, j in enumerate(value))

    def device_arm(self, value: Any, path: str) -> DeviceArmSpec:
        m = self.mapping(value, path, ('urdf', 'base_position', 'home_joints', 'clear_joints'),
                         ('base_yaw',))
        home = self.joints(m['home_joints'], _join(path, 'home_joints'))
        clear = self.joints(m['clear_joints'], _join(path, 'clear_joints'))
        if len(clear) != len(home):
            raise self.fail(_join(path, 'clear_joints'), f'has {len(clear)} angles, '
                            f'home_joints {len(home)}')
        return DeviceArmSpec(
            urdf=self.string(m['urdf'], _join(path, 'urdf')),
            base_position=self.vector(m['base_position'], _join(path, 'base_position'), 3),
            base_yaw=self.number(m.get('base_yaw', 0.0), _join(path, 'base_yaw')),
            home_joints=home, clear_joints=clear)

    def device_physics(self, value: Any, path: str) -> DevicePhysicsSpec:
        m = self.mapping(value, path, ('time_step',), ('gravity',))
        return DevicePhysicsSpec(
            time_step=self.number(m['time_step'], _join(path, 'time_step'), positive=True,
                                  maximum=0.02),
            gravity=self.number(m.get('gravity', 9.81), _join(path, 'gravity'), minimum=0.0))

    def motion(self, value: Any, path: str) -> MotionSpec:
        keys = ('max_joint_speed', 'approach_distance', 'press_depth', 'hold_s',
                'settle_tolerance', 'wait_s')
        m = self.mapping(value, path, keys, ('long_hold_s',))
        return MotionSpec(
            max_joint_speed=self.number(m['max_joint_speed'], _join(path, 'max_joint_speed'),
                                        positive=True, maximum=10.0),
            approach_distance=self.number(m['approach_distance'],
                                          _join(path, 'approach_distance'), positive=True,
                                          maximum=0.3),
            press_depth=self.number(m['press_depth'], _join(path, 'press_depth'),
                                    positive=True, maximum=0.05),
            hold_s=self.number(m['hold_s'], _join(path, 'hold_s'), minimum=0.0, maximum=5.0),
            settle_tolerance=self.number(m['settle_tolerance'], _join(path, 'settle_tolerance'),
                                         positive=True, maximum=0.1),
            wait_s=self.number(m['wait_s'], _join(path, 'wait_s'), positive=True,
                               maximum=60.0),
            long_hold_s=self.number(m.get('long_hold_s', 0.0), _join(path, 'long_hold_s'),
                                    minimum=0.0, maximum=10.0))

    def misses(self, value: Any, path: str) -> MissSpec:
        m = self.mapping(value, path, ('probability', 'max_attempts'))
        return MissSpec(
            probability=self.number(m['probability'], _join(path, 'probability'), minimum=0.0,
                                    maximum=1.0),
            max_attempts=self.integer(m['max_attempts'], _join(path, 'max_attempts'),
                                      minimum=1))

    # -- device -------------------------------------------------------------------------------

    def device(self, value: Any, path: str) -> DeviceSpec:
        m = self.mapping(value, path, ('body', 'buttons', 'display', 'behaviour'))
        body = self.body(m['body'], _join(path, 'body'))
        buttons = self.buttons(m['buttons'], _join(path, 'buttons'), body)
        display = self.display(m['display'], _join(path, 'display'), body, buttons)
        behaviour = self.behaviour(m['behaviour'], _join(path, 'behaviour'), buttons, display)
        return DeviceSpec(body=body, buttons=buttons, display=display, behaviour=behaviour)

    def body(self, value: Any, path: str) -> BodySpec:
        m = self.mapping(value, path, ('half_extents', 'position'), ('rgb',))
        return BodySpec(
            half_extents=self.vector(m['half_extents'], _join(path, 'half_extents'), 3,
                                     positive=True),
            position=self.vector(m['position'], _join(path, 'position'), 3),
            rgb=self.vector(m.get('rgb', [0.9, 0.9, 0.88]), _join(path, 'rgb'), 3,
                            minimum=0.0, maximum=1.0))

    def on_panel(self, centre: Vec2, half: Vec2, body: BodySpec, path: str) -> None:
        _, hy, hz = body.half_extents
        if abs(centre[0]) + half[0] > hy or abs(centre[1]) + half[1] > hz:
            raise self.fail(path, f'{list(centre)} (half size {list(half)}) leaves the front '
                            f'panel (half width {hy} m, half height {hz} m)')

    def buttons(self, value: Any, path: str, body: BodySpec) -> tuple[ButtonSpec, ...]:
        if not isinstance(value, list) or not value:
            raise self.fail(path, f'expected a non-empty list of buttons, got {_kind(value)}')
        out = []
        for i, item in enumerate(value):
            p = f'{path}[{i}]'
            m = self.mapping(item, p, ('name', 'position', 'radius'))
            name = self.string(m['name'], _join(p, 'name'))
            if ':' in name or name in (WAIT, OBSERVE, JUDGE):
                raise self.fail(_join(p, 'name'), f'{name!r} cannot name a button')
            radius = self.number(m['radius'], _join(p, 'radius'), positive=True, maximum=0.1)
            position = self.vector(m['position'], _join(p, 'position'), 2)
            self.on_panel(position, (radius + BEZEL, radius + BEZEL), body,
                          _join(p, 'position') + ' (with its bezel)')
            out.append(ButtonSpec(name=name, position=position, radius=radius))
        names = [b.name for b in out]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise self.fail(path, f'duplicate button names {duplicates}')
        for i, a in enumerate(out):
            for b in out[i + 1:]:
                if math.dist(a.position, b.position) < a.radius + b.radius + BUTTON_GAP:
                    raise self.fail(path, f'buttons {a.name!r} and {b.name!r} overlap')
        return tuple(out)

    def display(self, value: Any, path: str, body: BodySpec,
                buttons: tuple[ButtonSpec, ...]) -> DisplaySpec:
        m = self.mapping(value, path, ('rows',), ('centre', 'pitch', 'lamp_size'))
        rows_path = _join(path, 'rows')
        rows = m['rows']
        if not isinstance(rows, list) or not rows:
            raise self.fail(rows_path, f'expected a non-empty list of rows, got {_kind(rows)}')
        parsed = tuple(self.names(r, f'{rows_path}[{i}]') for i, r in enumerate(rows))
        labels = [label for row in parsed for label in row]
        duplicates = sorted({n for n in labels if labels.count(n) > 1})
        if duplicates:
            raise self.fail(rows_path, f'duplicate lamp labels {duplicates}')
        defaults = DisplaySpec(rows=parsed)
        size = self.vector(m.get('lamp_size', list(defaults.lamp_size)),
                           _join(path, 'lamp_size'), 2, positive=True, maximum=0.2)
        pitch = self.vector(m.get('pitch', list(defaults.pitch)), _join(path, 'pitch'), 2,
                            positive=True, maximum=0.5)
        if pitch[0] < size[0] + LAMP_GAP or pitch[1] < size[1] + LAMP_GAP:
            raise self.fail(_join(path, 'pitch'), f'{list(pitch)} lets lamps of size '
                            f'{list(size)} touch')
        display = DisplaySpec(rows=parsed, lamp_size=size, pitch=pitch,
                              centre=self.vector(m.get('centre', list(defaults.centre)),
                                                 _join(path, 'centre'), 2))
        half = (0.5 * size[0], 0.5 * size[1])
        for label, centre in display.lamp_positions().items():
            self.on_panel(centre, half, body, f'{rows_path}: lamp {label!r}')
            for button in buttons:
                reach = button.radius + BEZEL
                if (abs(centre[0] - button.position[0]) < half[0] + reach
                        and abs(centre[1] - button.position[1]) < half[1] + reach):
                    raise self.fail(rows_path, f'lamp {label!r} overlaps button '
                                    f'{button.name!r} or its bezel')
        return display

    def behaviour(self, value: Any, path: str, buttons: tuple[ButtonSpec, ...],
                  display: DisplaySpec) -> BehaviourSpec:
        m = self.mapping(value, path, ('power', 'select', 'confirm', 'modes', 'default_mode',
                                       'running_lamp'),
                         ('boot_time_s', 'display_latency_s', 'confirm_hold_s',
                          'confirm_presses', 'dropped_presses', 'lock'))
        names = [b.name for b in buttons]
        roles = {}
        for key in ('power', 'select', 'confirm', 'lock'):
            if key not in m:
                continue
            button = self.string(m[key], _join(path, key))
            if button not in names:
                raise self.fail(_join(path, key), f'unknown button {button!r}; the buttons are '
                                f'{names}')
            if button in roles.values():
                raise self.fail(_join(path, key), f'button {button!r} already has a role')
            roles[key] = button
        labels = list(display.labels)
        modes = self.names(m['modes'], _join(path, 'modes'))
        for i, mode in enumerate(modes):
            if mode not in labels:
                raise self.fail(f'{_join(path, "modes")}[{i}]', f'mode {mode!r} has no lamp; '
                                f'the legend is {labels}')
        # one mode, or a list to draw from at every power-on (e.g. the program others used)
        choices = (self.names(m['default_mode'], _join(path, 'default_mode'))
                   if isinstance(m['default_mode'], list)
                   else (self.string(m['default_mode'], _join(path, 'default_mode')),))
        for default in choices:
            if default not in modes:
                raise self.fail(_join(path, 'default_mode'), f'{default!r} is not one of the '
                                f'modes {list(modes)}')
        default = choices[0]
        running = self.string(m['running_lamp'], _join(path, 'running_lamp'))
        if running not in labels:
            raise self.fail(_join(path, 'running_lamp'), f'{running!r} has no lamp; the legend '
                            f'is {labels}')
        if running in modes:
            raise self.fail(_join(path, 'running_lamp'), f'{running!r} is also a mode')
        lock = roles.pop('lock', '')
        return BehaviourSpec(
            **roles, modes=modes, default_mode=default, running_lamp=running,
            power_on_modes=tuple(choices) if len(choices) > 1 else (),
            confirm_presses=self.integer(m.get('confirm_presses', 1),
                                         _join(path, 'confirm_presses'), minimum=1),
            # below one half: a machine that drops most presses is broken, not worn
            lock=lock,
            dropped_presses=self.number(m.get('dropped_presses', 0.0),
                                        _join(path, 'dropped_presses'), minimum=0.0,
                                        maximum=0.5),
            **{k: self.number(m.get(k, 0.0), _join(path, k), minimum=0.0, maximum=10.0)
               for k in ('boot_time_s', 'display_latency_s', 'confirm_hold_s')})

    # -- robot and evaluation -----------------------------------------------------------------

    def robot(self, value: Any, path: str, device: DeviceSpec, hold: bool = False) -> RobotSpec:
        m = self.mapping(value, path, ('task', 'initial_routine'))
        task = self.task(m['task'], _join(path, 'task'), device)
        routine_path = _join(path, 'initial_routine')
        try:
            routine = parse_routine('initial', m['initial_routine'])
        except RoutineError as exc:
            raise self.fail(routine_path, str(exc)) from None
        known = set(device_actions(device.button_names, hold)) | {JUDGE}
        for i, step in enumerate(routine.steps):
            if step.action not in known:
                raise self.fail(routine_path, f'step {i} {step.action!r} is not an action of '
                                f'the device; expected one of {sorted(known)}')
        return RobotSpec(task=task, initial_routine=routine)

    def task(self, value: Any, path: str, device: DeviceSpec) -> TaskSpec:
        m = self.mapping(value, path, ('target', 'done_labels', 'time_limit_s'))
        target = self.string(m['target'], _join(path, 'target'))
        modes = list(device.behaviour.modes)
        if target not in modes:
            raise self.fail(_join(path, 'target'), f'{target!r} is not one of the modes '
                            f'{modes}')
        done = self.names(m['done_labels'], _join(path, 'done_labels'))
        labels = list(device.display.labels)
        for i, label in enumerate(done):
            if label not in labels:
                raise self.fail(f'{_join(path, "done_labels")}[{i}]', f'{label!r} has no lamp; '
                                f'the legend is {labels}')
        return TaskSpec(target=target, done_labels=done,
                        time_limit_s=self.number(m['time_limit_s'], _join(path, 'time_limit_s'),
                                                 positive=True))

    def device_evaluation(self, value: Any, path: str) -> DeviceEvaluationSpec:
        m = self.mapping(value, path, ('test_tasks',))
        return DeviceEvaluationSpec(
            test_tasks=self.integer(m['test_tasks'], _join(path, 'test_tasks'), minimum=1))


# ---------------------------------------------------------------------------------------------
# The machine's logic


@dataclass(frozen=True)
class DeviceState:
    """The true state of the machine at one time."""

    powered: bool
    booting: bool
    selected_mode: str    # '' while off
    running: bool
    running_mode: str     # '' unless running
    start_time: float     # [s] sim time the running mode started; nan unless running
    presses: int          # press_down edges registered (every button, ignored ones included)
    ignored: int          # presses that changed nothing (dropped ones included)
    confirms: int = 0     # confirm presses in a row so far, while fewer than confirm_presses
    dropped: int = 0      # presses the machine dropped (dropped_presses)
    unlocked: bool = False  # the child lock released (machines with a lock button)


_OFF = DeviceState(powered=False, booting=False, selected_mode='', running=False,
                   running_mode='', start_time=math.nan, presses=0, ignored=0)


class DeviceModel:
    """The washing machine's logic, driven by button edges with their sim times [s].

    Off, only power works (-> powered with the default mode selected, booting for boot_time_s,
    during which every press is ignored). Powered: select advances the mode (cyclic), confirm
    starts the selected mode, power switches off. Running: only power works (off, cancelled).
    With confirm_hold_s > 0, confirm acts on its release when it was held that long. With
    confirm_presses N > 1, the selected mode starts on the N-th confirm in a row (select or
    power in between starts the count again); the lamps show nothing of the count.
    With a lock button, select and confirm do nothing after power-on until the lock is released
    by a press of it (a second press locks again; power off locks). With dropped_presses p > 0,
    a press of power, select, confirm or the lock does nothing with chance p
    (the button went in, the robot felt it, the machine did not react). The lamps show the
    state as it was display_latency_s ago.
    """

    def __init__(self, behaviour: BehaviourSpec, labels: Sequence[str],
                 buttons: Sequence[str] = (),
                 choose: Callable[[Sequence[str]], str] | None = None,
                 drop: Callable[[float], bool] | None = None) -> None:
        """labels: every lamp; buttons: every button (presses of those without a role are
        registered and ignored); by default the power, select and confirm buttons. choose:
        picks the mode after power-on among behaviour.power_on_modes (default: the first).
        drop(p): whether a press is dropped, asked only when behaviour.dropped_presses p > 0
        (default: never)."""
        self.behaviour = behaviour
        self._choose = choose or (lambda modes: modes[0])
        self._drop = drop or (lambda chance: False)
        self.labels = tuple(labels)
        missing = [x for x in (*behaviour.modes, behaviour.running_lamp)
                   if x not in self.labels]
        if missing:
            raise ValueError(f'lamps {missing} are not in the labels {list(self.labels)}')
        roles = tuple(b for b in (behaviour.power, behaviour.select, behaviour.confirm,
                                  behaviour.lock) if b)
        self.buttons = tuple(buttons) or roles
        absent = [b for b in roles if b not in self.buttons]
        if absent:
            raise ValueError(f'buttons {absent} have a role but are not in {list(self.buttons)}')
        self.reset()

    def reset(self) -> None:
        """Off, no history."""
        # (time, state, end of the boot of that power-on) from the oldest change on
        self._history: list[tuple[float, DeviceState, float]] = [(-math.inf, _OFF, -math.inf)]
        self._down: dict[str, float] = {}
        self._last = 0.0

    # -- events -------------------------------------------------------------------------------

    def press_down(self, button: str, t: float) -> None:
        """A button's switch closed at t; the press registers (it may be ignored)."""
        self._check(button, t)
        if button in self._down:
            raise ValueError(f'{button!r} pressed down twice without a release')
        self._down[button] = t
        _, now, boot = self._history[-1]
        new = replace(now, presses=now.presses + 1)
        b = self.behaviour
        if button == b.confirm and b.confirm_hold_s > 0:
            self._record(t, new, boot)   # acts (or not) on release
            return
        self._record(t, *self._act(button, t, new, boot))

    def release(self, button: str, t: float) -> None:
        """A button's switch opened at t."""
        self._check(button, t)
        if button not in self._down:
            raise ValueError(f'{button!r} released without being pressed down')
        down = self._down.pop(button)
        b = self.behaviour
        if button != b.confirm or b.confirm_hold_s <= 0:
            return
        _, now, boot = self._history[-1]
        if t - down + 1e-9 < b.confirm_hold_s:
            self._record(t, replace(now, ignored=now.ignored + 1), boot)
        else:
            self._record(t, *self._act(button, t, now, boot))

    # -- queries ------------------------------------------------------------------------------

    def state(self, t: float) -> DeviceState:
        """The true state at sim time t (any t: it is looked up in the history)."""
        for stamp, snapshot, boot in reversed(self._history):
            if stamp <= t:
                return replace(snapshot, booting=snapshot.powered and t < boot)
        return _OFF

    def lamps(self, t: float) -> dict[str, bool]:
        """What each lamp shows at t: the state of display_latency_s earlier."""
        shown = self.state(t - self.behaviour.display_latency_s)
        lit = set()
        if shown.powered:
            lit.add(shown.selected_mode)
        if shown.running:
            lit.add(self.behaviour.running_lamp)
        return {label: label in lit for label in self.labels}

    # -- internals ----------------------------------------------------------------------------

    def _check(self, button: str, t: float) -> None:
        if button not in self.buttons:
            raise ValueError(f'unknown button {button!r}; the machine reacts to '
                             f'{list(self.buttons)}')
        if not math.isfinite(t) or t < self._last:
            raise ValueError(f'time goes backwards: {t} after {self._last}')
        self._last = t

    def _act(self, button: str, t: float, now: DeviceState,
             boot: float) -> tuple[DeviceState, float]:
        """The state a registered press leads to, and the end of the current boot."""
        b = self.behaviour
        ignored = replace(now, ignored=now.ignored + 1)
        if button not in (b.power, b.select, b.confirm) and not (b.lock and button == b.lock):
            return ignored, boot
        if b.dropped_presses > 0 and self._drop(b.dropped_presses):
            return replace(ignored, dropped=now.dropped + 1), boot
        if not now.powered:
            if button != b.power:
                return ignored, boot
            mode = self._choose(b.power_on_modes) if b.power_on_modes else b.default_mode
            return replace(now, powered=True, selected_mode=mode), t + b.boot_time_s
        if t < boot:
            return ignored, boot
        if button == b.power:
            return replace(now, powered=False, selected_mode='', running=False,
                           running_mode='', start_time=math.nan, confirms=0,
                           unlocked=False), -math.inf
        if now.running:
            return ignored, boot
        if b.lock and button == b.lock:
            return replace(now, unlocked=not now.unlocked, confirms=0), boot
        if b.lock and not now.unlocked:
            return ignored, boot
        if button == b.select:
            modes = b.modes
            index = (modes.index(now.selected_mode) + 1) % len(modes)
            return replace(now, selected_mode=modes[index], confirms=0), boot
        if now.confirms + 1 < b.confirm_presses:
            return replace(now, confirms=now.confirms + 1), boot
        return replace(now, running=True, running_mode=now.selected_mode, start_time=t,
                       confirms=0), boot

    def _record(self, t: float, state: DeviceState, boot: float) -> None:
        if self._history[-1][0] == t:
            self._history[-1] = (t, state, boot)
        else:
            self._history.append((t, state, boot))
