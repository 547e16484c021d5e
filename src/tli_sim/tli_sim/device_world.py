"""The device world (pybullet, no ROS): a washing machine, an arm with a finger and a camera.

The machine is one multibody: its static body is the base, each button a link on a prismatic
joint along the panel normal, held out by a weak position motor (the spring) and pushed in only
by contact with the arm's fingertip. After every physics step each button's joint position is
read; crossing SWITCH_ON of its travel inwards is a press_down edge of the DeviceModel, falling
back below SWITCH_OFF a release. Nothing else drives the model. The lamps are small boxes on
the panel recoloured from DeviceModel.lamps(t) after every batch of steps.

The arm is never teleported while operating: its joints follow interpolated position targets
(at most max_joint_speed) and the world is stepped until they converge. Misses belong to the
world: an attempt that misses aims the finger beside the button, where the panel blocks it.
The robot's press primitive notices from its own fingertip contact that the button did not go
in and tries again, up to misses.max_attempts times.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import re
import tempfile

import numpy as np
import pybullet as p
import pybullet_data

from tli_sim.device import (BEZEL, DeviceModel, DeviceScenario, HOLD_PREFIX, OBSERVE,
                            PRESS_PREFIX, WAIT)
from tli_sim.world import CameraFrame, LIGHT, metric_depth, optical_frame, PhysicsWorld

Vec3 = tuple[float, float, float]

# Buttons
# Each button sits in a square hole of a raised bezel whose face is level with the released
# button: a finger that misses the button lands on the bezel and is blocked at once, while one
# on the button pushes it in (press_depth < BUTTON_TRAVEL: the finger never needs the stop).
BUTTON_PROTRUSION = 0.016   # [m] a released button (and its bezel) stands this far out
BUTTON_TRAVEL = 0.014       # [m] a button goes this far in, to its stop
BUTTON_LENGTH = 0.04        # [m] of the cylinder, the rest of it inside the body
HOLE_CLEARANCE = 0.003      # [m] between a button's rim and its bezel's hole
SWITCH_ON = 0.6             # fraction of the travel at which the switch closes (press_down)
SWITCH_OFF = 0.3            # ... and below which it opens again (release)
BUTTON_MASS = 0.02          # [kg]
SPRING_FORCE = 4.0          # [N] force limit of the motor that holds a button out
BUTTON_RGB = (0.72, 0.76, 0.82)   # light, unsaturated: neither a dark nor a bright lamp
# Lamps
LAMP_DEPTH = 0.003          # [m] lamps stand this far out of the panel
LAMP_DARK = (0.16, 0.16, 0.16)
LAMP_LIT = (0.1, 0.95, 0.2)       # a lit mode lamp (green)
LAMP_RUNNING = (1.0, 0.6, 0.0)    # the lit running lamp (amber)
# Finger: a thin rod on the arm's flange along the tool axis; its link frame is at the tip.
FLANGE = 0.045              # [m] from the last joint's frame to the flange
FINGER_LENGTH = 0.08        # [m]
FINGER_RADIUS = 0.006       # [m]
FINGER_RGB = (0.85, 0.85, 0.85)
# Motion
ARM_FORCE = 300.0           # [N m] per joint motor
POSITION_GAIN = 0.3
PUSH_SPEED = 0.15           # [m/s] of the fingertip along the panel normal
IK_TOLERANCE = 0.001        # [m] IK is refined until the fingertip is this close
IK_ROUNDS = 20
SETTLE_TIMEOUT = 1.0        # [s] a move gives up converging after this long
STALL_SPEED = 0.01          # [rad/s] a push that moves no joint faster than this has stalled
# [m] a missing attempt aims this far beside the button's centre: on the bezel (BEZEL wide)
MISS_OFFSET_BEYOND_RIM = 0.02
TOOL_ORIENTATION = p.getQuaternionFromEuler((0.0, math.pi / 2.0, 0.0))  # tool z -> world +x


@dataclass(frozen=True)
class StepOutcome:
    """The result of one action."""

    success: bool
    outcome: str
    attempts: int
    duration: float   # [s] sim time
    felt_at: float | None = None   # [s] sim time the fingertip felt the button go in (presses)


@dataclass(frozen=True)
class DeviceDescription:
    """What anyone may know of the device: its name, buttons, actions and display legend."""

    name: str
    buttons: tuple[str, ...]
    actions: tuple[str, ...]
    indicator_labels: tuple[str, ...]   # row-major
    indicator_rows: tuple[int, ...]     # lamps per row


@dataclass(frozen=True)
class DeviceTruth:
    """The machine's true state; only the evaluator may see it."""

    powered: bool
    selected_mode: str
    running: bool
    running_mode: str
    start_time: float    # [s]; nan unless running
    sim_time: float      # [s]
    presses: int         # presses the machine registered (through contact)
    missed_presses: int  # press attempts the world made miss
    dropped_presses: int = 0  # presses that went in and did nothing (behaviour.dropped_presses)


def finger_urdf(urdf_path: str, directory: str) -> str:
    """A copy of the arm's URDF with a finger link fixed on its last link; returns its path."""
    with open(urdf_path, encoding='utf-8') as handle:
        text = handle.read()
    base = urdf_path.rsplit('/', 1)[0]
    text = text.replace('filename="meshes/', f'filename="{base}/meshes/')
    last = _last_link(text)
    r, g, b = FINGER_RGB
    finger = f"""
  <joint name="tli_finger_joint" type="fixed">
    <parent link="{last}"/>
    <child link="tli_finger"/>
    <origin rpy="0 0 0" xyz="0 0 {FLANGE + FINGER_LENGTH}"/>
  </joint>
  <link name="tli_finger">
    <inertial>
      <origin rpy="0 0 0" xyz="0 0 {-FINGER_LENGTH / 2}"/>
      <mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-6"/>
    </inertial>
    <visual>
      <origin rpy="0 0 0" xyz="0 0 {-FINGER_LENGTH / 2}"/>
      <geometry><cylinder length="{FINGER_LENGTH}" radius="{FINGER_RADIUS}"/></geometry>
      <material name="tli_finger"><color rgba="{r} {g} {b} 1"/></material>
    </visual>
    <collision>
      <origin rpy="0 0 0" xyz="0 0 {-(FINGER_LENGTH + FINGER_RADIUS) / 2}"/>
      <geometry><cylinder length="{FINGER_LENGTH - FINGER_RADIUS}" radius="{FINGER_RADIUS}"/>
      </geometry>
    </collision>
    <collision>
      <origin rpy="0 0 0" xyz="0 0 {-FINGER_RADIUS}"/>
      <geometry><sphere radius="{FINGER_RADIUS}"/></geometry>
    </collision>
  </link>
</robot>"""
    text = text[:text.rindex('</robot>')] + finger + text[text.rindex('</robot>') + 8:]
    path = f'{directory}/arm_with_finger.urdf'
    with open(path, 'w', encoding='utf-8') as handle:
        handle.write(text)
    return path


def device_urdf(name: str, half_extents: Vec3, rgb: Vec3,
                buttons: list[tuple[str, float, Vec3]]) -> str:
    """URDF text of the machine: a box base (its -x face the panel) with a bezel around each
    button, and one prismatic button link per button.

    buttons: (name, radius, link origin relative to the box centre); each moves along +x (into
    the panel) from 0 (out, level with its bezel) to BUTTON_TRAVEL (at its stop).
    """
    def xyz(v) -> str:
        return ' '.join(f'{float(x):.6g}' for x in v)

    size = xyz(2.0 * h for h in half_extents)
    # Cylinders lie along z: turn them onto the axis (the panel normal is world x).
    rpy = '0 1.5707963267949 0'
    parts = [f"""<?xml version="1.0"?>
<robot name="{name}">
  <material name="body"><color rgba="{xyz(rgb)} 1"/></material>
  <material name="button"><color rgba="{xyz(BUTTON_RGB)} 1"/></material>
  <link name="body">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual><geometry><box size="{size}"/></geometry><material name="body"/></visual>
    <collision><geometry><box size="{size}"/></geometry></collision>"""]
    front = -half_extents[0]
    for _, radius, origin in buttons:
        inner, outer = radius + HOLE_CLEARANCE, radius + BEZEL
        x = front - 0.5 * BUTTON_PROTRUSION
        # four bars around a square hole: above, below, right and left of it
        for dy, dz, sy, sz in ((0.0, 0.5 * (inner + outer), 2 * outer, outer - inner),
                               (0.0, -0.5 * (inner + outer), 2 * outer, outer - inner),
                               (0.5 * (inner + outer), 0.0, outer - inner, 2 * inner),
                               (-0.5 * (inner + outer), 0.0, outer - inner, 2 * inner)):
            box = f'<box size="{BUTTON_PROTRUSION:.6g} {sy:.6g} {sz:.6g}"/>'
            at = f'<origin rpy="0 0 0" xyz="{xyz((x, origin[1] + dy, origin[2] + dz))}"/>'
            parts.append(f"""
    <visual>{at}<geometry>{box}</geometry><material name="body"/></visual>
    <collision>{at}<geometry>{box}</geometry></collision>""")
    parts.append('\n  </link>')
    inertia = 'ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"'
    for index, (button, radius, origin) in enumerate(buttons):
        geometry = f'<cylinder radius="{radius:.6g}" length="{BUTTON_LENGTH:.6g}"/>'
        parts.append(f"""
  <joint name="button_{index}" type="prismatic">
    <parent link="body"/><child link="{button}"/>
    <origin rpy="0 0 0" xyz="{xyz(origin)}"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="{BUTTON_TRAVEL:.6g}" effort="100" velocity="1"/>
  </joint>
  <link name="{button}">
    <inertial><mass value="{BUTTON_MASS}"/><inertia {inertia}/></inertial>
    <visual><origin rpy="{rpy}" xyz="0 0 0"/><geometry>{geometry}</geometry>
      <material name="button"/></visual>
    <collision><origin rpy="{rpy}" xyz="0 0 0"/><geometry>{geometry}</geometry></collision>
  </link>""")
    parts.append('\n</robot>\n')
    return ''.join(parts)


def _last_link(urdf: str) -> str:
    """The link no joint has as parent (the chain's end)."""
    links = re.findall(r'<link\s+name="([^"]+)"', urdf)
    parents = set(re.findall(r'<parent\s+link="([^"]+)"', urdf))
    ends = [link for link in links if link not in parents]
    if len(ends) != 1:
        raise ValueError(f'the arm is not a single chain: end links {ends}')
    return ends[0]


class DeviceWorld(PhysicsWorld):
    """One pybullet DIRECT client holding the device scenario's world; several may coexist."""

    PHYSICS_CLIENTS = ('_client', '_shadow')

    def __init__(self, scenario: DeviceScenario, seed: int | None = None) -> None:
        self.scenario = scenario
        self._client = p.connect(p.DIRECT)
        if self._client < 0:
            raise RuntimeError('cannot start a pybullet DIRECT client')
        self._shadow = p.connect(p.DIRECT)   # kinematics only: IK is refined there
        self._tmpdir = tempfile.mkdtemp(prefix='tli_device_')
        device = scenario.device
        self.model = DeviceModel(device.behaviour, device.display.labels, device.button_names,
                                 choose=self._power_on_mode, drop=self._dropped)
        cam = scenario.world.camera
        self._view = p.computeViewMatrix(cam.eye, cam.target, cam.up)
        self._projection = p.computeProjectionMatrixFOV(cam.fov, cam.width / cam.height,
                                                        cam.near, cam.far)
        self.camera_frame: CameraFrame = optical_frame(cam.eye, cam.target, cam.up)
        self._dt = scenario.world.physics.time_step
        self._dt_ns = int(round(self._dt * 1e9))
        self._actions = scenario.actions()
        depth = scenario.world.motion.press_depth
        if not SWITCH_ON * BUTTON_TRAVEL < depth < BUTTON_TRAVEL:
            raise ValueError(f'motion.press_depth {depth} m must lie between the switch point '
                             f'{SWITCH_ON * BUTTON_TRAVEL:.4f} m and the stop {BUTTON_TRAVEL} m')
        try:
            urdf = f'{pybullet_data.getDataPath()}/{scenario.world.arm.urdf}'
            try:
                self._urdf = finger_urdf(urdf, self._tmpdir)
            except OSError as exc:
                raise ValueError(f'cannot read the arm {scenario.world.arm.urdf!r} from '
                                 f'pybullet_data: {exc}') from None
            self._ik_arm = self._load_arm(self._shadow)
            self.reset(scenario.seed if seed is None else seed)
        except BaseException:
            self.close()
            raise

    # -- lifecycle ----------------------------------------------------------------------------

    def reset(self, seed: int) -> None:
        """Device off, arm at home, sim time 0, counters cleared; as a new DeviceWorld(seed)."""
        if seed < 0:
            raise ValueError(f'seed must be >= 0, got {seed}')
        c = self._client
        spec = self.scenario.world
        p.resetSimulation(physicsClientId=c)
        p.setTimeStep(self._dt, physicsClientId=c)
        p.setGravity(0.0, 0.0, -spec.physics.gravity, physicsClientId=c)
        self._build_device()
        self._arm = self._load_arm(c)
        self._joints = self._movable(self._arm, c)
        self._finger = p.getNumJoints(self._arm, physicsClientId=c) - 1
        arm = spec.arm
        for name, pose in (('home_joints', arm.home_joints), ('clear_joints', arm.clear_joints)):
            if len(pose) != len(self._joints):
                raise ValueError(f'{arm.urdf} has {len(self._joints)} movable joints but '
                                 f'{name} lists {len(pose)}')
        for joint, angle in zip(self._joints, arm.home_joints):
            p.resetJointState(self._arm, joint, angle, 0.0, physicsClientId=c)
        self._target = list(arm.home_joints)
        self._drive(self._target)
        self.model.reset()
        self._steps = 0
        self._switch = {name: False for name in self._buttons}
        self._peak = {name: 0.0 for name in self._buttons}
        self._lamp_colour: dict[str, tuple] = {}
        self._missed = 0
        self.seed = int(seed)
        self._rng = np.random.default_rng([self.seed, 0xD3])
        self._power_rng = np.random.default_rng([self.seed, 0xB0])   # the power-on mode
        self._drop_rng = np.random.default_rng([self.seed, 0xD9])    # dropped presses
        self._update_lamps()

    # -- time ---------------------------------------------------------------------------------

    def step(self, steps: int = 1) -> float:
        """Advance the physics (buttons register through their switches); new sim_time [s]."""
        c = self._client
        for _ in range(steps):
            p.stepSimulation(physicsClientId=c)
            self._steps += 1
            self._read_switches()
        self._update_lamps()
        return self.sim_time

    # -- what anyone may know -----------------------------------------------------------------

    def actions(self) -> tuple[str, ...]:
        """'press:<button>' for each button, then 'wait' and 'observe'."""
        return self._actions

    def description(self) -> DeviceDescription:
        display = self.scenario.device.display
        return DeviceDescription(
            name=self.scenario.name, buttons=self.scenario.device.button_names,
            actions=self._actions, indicator_labels=display.labels,
            indicator_rows=display.row_sizes)

    def _power_on_mode(self, modes) -> str:
        return modes[int(self._power_rng.integers(len(modes)))]

    def _dropped(self, chance: float) -> bool:
        return bool(self._drop_rng.random() < chance)

    # -- acting -------------------------------------------------------------------------------

    def run(self, action: str) -> StepOutcome:
        """Carry out one action of actions(); ValueError for anything else."""
        if action not in self._actions:
            raise ValueError(f'unknown action {action!r}; the device world offers '
                             f'{list(self._actions)}')
        start = self.sim_time_ns
        self._peak = {name: 0.0 for name in self._buttons}
        self._felt_at: float | None = None
        if action == WAIT:
            self.step(max(1, int(round(self.scenario.world.motion.wait_s / self._dt))))
            success, outcome, attempts = True, 'waited', 1
        elif action == OBSERVE:
            reached = self._move(list(self.scenario.world.arm.clear_joints))
            success, attempts = reached, 1
            outcome = 'display clear' if reached else 'arm did not reach the clear pose'
        elif action.startswith(HOLD_PREFIX):
            success, outcome, attempts = self._press(
                action[len(HOLD_PREFIX):], self.scenario.world.motion.long_hold_s)
        else:
            success, outcome, attempts = self._press(action[len(PRESS_PREFIX):])
        return StepOutcome(success=success, outcome=outcome, attempts=attempts,
                           duration=(self.sim_time_ns - start) / 1e9, felt_at=self._felt_at)

    # -- sensors ------------------------------------------------------------------------------

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """Colour (H x W x 3 uint8) and metric depth (H x W float32 [m]) of the fixed camera."""
        cam = self.scenario.world.camera
        _, _, rgba, buffer, _ = p.getCameraImage(
            cam.width, cam.height, self._view, self._projection, shadow=0,
            renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self._client, **LIGHT)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)[:, :, :3]
        depth = metric_depth(np.asarray(buffer).reshape(cam.height, cam.width),
                             cam.near, cam.far)
        return rgb.copy(), depth

    def camera_intrinsics(self) -> tuple[int, int, float, float, float, float]:
        """(width, height, fx, fy, cx, cy) in pixels of the pinhole model of render()."""
        cam = self.scenario.world.camera
        fy = 0.5 * cam.height / math.tan(math.radians(cam.fov) / 2.0)
        return (cam.width, cam.height, fy, fy, cam.width / 2.0, cam.height / 2.0 - 1.0)

    # -- truth (evaluator only) ---------------------------------------------------------------

    def truth(self) -> DeviceTruth:
        state = self.model.state(self.sim_time)
        return DeviceTruth(
            powered=state.powered, selected_mode=state.selected_mode, running=state.running,
            running_mode=state.running_mode, start_time=state.start_time,
            sim_time=self.sim_time, presses=state.presses, missed_presses=self._missed,
            dropped_presses=state.dropped)

    def button_travel(self) -> dict[str, float]:
        """How far each button is pushed in now [m] (0 released, BUTTON_TRAVEL at its stop)."""
        return {name: self._button_position(link) for name, link in self._buttons.items()}

    def peak_travel(self) -> dict[str, float]:
        """The deepest each button went during the last run() [m]."""
        return dict(self._peak)

    def arm_joint_positions(self) -> list[float]:
        return [s[0] for s in p.getJointStates(self._arm, self._joints,
                                               physicsClientId=self._client)]

    def fingertip(self) -> Vec3:
        """Position of the fingertip [m], world frame (from the arm's kinematics)."""
        state = p.getLinkState(self._arm, self._finger, computeForwardKinematics=True,
                               physicsClientId=self._client)
        return tuple(state[4])

    # -- the press primitive ------------------------------------------------------------------

    def _press(self, button: str, hold_s: float | None = None) -> tuple[bool, str, int]:
        """Press (hold_s: keep it pushed in that long instead of motion.hold_s), with the
        robot's retries after a miss."""
        misses = self.scenario.world.misses
        verb = 'pressed' if hold_s is None else f'held {hold_s:.2f} s'
        for attempt in range(1, misses.max_attempts + 1):
            miss = bool(self._rng.random() < misses.probability)
            angle = float(self._rng.uniform(0.0, 2.0 * math.pi))
            if miss:
                self._missed += 1
            radius = self.scenario.device.button(button).radius + MISS_OFFSET_BEYOND_RIM
            offset = (radius * math.cos(angle), radius * math.sin(angle)) if miss else (0.0, 0.0)
            if self._press_attempt(button, offset, hold_s):
                plural = 'attempt' if attempt == 1 else 'attempts'
                return True, f'{verb} {button} ({attempt} {plural})', attempt
        return False, f'{button} did not go in ({misses.max_attempts} attempts)', \
            misses.max_attempts

    def _press_attempt(self, button: str, offset: tuple[float, float],
                       hold_s: float | None = None) -> bool:
        """Approach, push along the panel normal, hold, retract; True if the finger felt the
        button go in (contact with it and the fingertip beyond the switch point)."""
        motion = self.scenario.world.motion
        surface = self._button_surface[button]
        right, up = self._panel_right, np.array([0.0, 0.0, 1.0])
        aim = surface + offset[0] * right + offset[1] * up
        normal = self._panel_normal   # into the panel
        approach = aim - motion.approach_distance * normal
        pushed = aim + motion.press_depth * normal
        q_approach = self._ik(approach, self.arm_joint_positions())
        q_pushed = self._ik(pushed, q_approach)
        self._move(q_approach)
        link = self._buttons[button]
        felt = {'contact': False, 'depth': -math.inf, 'at': math.nan, 'out': math.nan}

        def depth() -> float:   # of the fingertip beyond the button's surface
            return float(np.dot(np.asarray(self.fingertip()) - surface, normal))

        def sense() -> None:
            if p.getContactPoints(self._arm, self._machine, self._finger, link,
                                  physicsClientId=self._client):
                felt['contact'] = True
            now = depth()
            felt['depth'] = max(felt['depth'], now)
            if (felt['contact'] and now >= SWITCH_ON * BUTTON_TRAVEL
                    and math.isnan(felt['at'])):
                felt['at'] = self.sim_time   # the robot's own sense of the click

        def sense_release() -> None:
            if depth() < SWITCH_ON * BUTTON_TRAVEL and math.isnan(felt['out']):
                felt['out'] = self.sim_time  # the finger let the switch go

        distance = motion.approach_distance + motion.press_depth
        self._move(q_pushed, min_duration=distance / PUSH_SPEED, settle=False, each=sense)
        self._hold(motion.hold_s if hold_s is None else hold_s, each=sense)
        self._move(q_approach, min_duration=distance / PUSH_SPEED,
                   each=sense_release if hold_s is not None else None)
        pressed = felt['contact'] and felt['depth'] >= SWITCH_ON * BUTTON_TRAVEL
        if pressed and hold_s is not None:   # a hold takes effect when it ends
            self._felt_at = self.sim_time if math.isnan(felt['out']) else felt['out']
        elif pressed:   # felt it go in; at the deepest point if the click came with the contact
            self._felt_at = self.sim_time if math.isnan(felt['at']) else felt['at']
        return pressed

    # -- motion -------------------------------------------------------------------------------

    def _drive(self, target: list[float]) -> None:
        p.setJointMotorControlArray(
            self._arm, self._joints, p.POSITION_CONTROL, targetPositions=target,
            forces=[ARM_FORCE] * len(self._joints),
            positionGains=[POSITION_GAIN] * len(self._joints), physicsClientId=self._client)

    def _move(self, goal: list[float], min_duration: float = 0.0, settle: bool = True,
              each=None) -> bool:
        """Follow a joint-space line to goal at <= max_joint_speed, then let the joints settle
        (settle=False: until they stop moving); True when every joint is within tolerance."""
        motion = self.scenario.world.motion
        start = np.asarray(self._target, dtype=float)
        goal_a = np.asarray(goal, dtype=float)
        span = float(np.max(np.abs(goal_a - start)))
        duration = max(span / motion.max_joint_speed, min_duration)
        steps = max(1, int(math.ceil(duration / self._dt)))
        for k in range(1, steps + 1):
            self._target = list(start + (goal_a - start) * (k / steps))
            self._drive(self._target)
            self._step_once(each)
        limit = int(math.ceil(SETTLE_TIMEOUT / self._dt))
        for _ in range(limit):
            states = p.getJointStates(self._arm, self._joints, physicsClientId=self._client)
            error = max(abs(s[0] - g) for s, g in zip(states, goal))
            if error < motion.settle_tolerance:
                self._update_lamps()
                return True
            if not settle and max(abs(s[1]) for s in states) < STALL_SPEED:
                break
            self._step_once(each)
        self._update_lamps()
        return False

    def _hold(self, seconds: float, each=None) -> None:
        for _ in range(int(round(seconds / self._dt))):
            self._step_once(each)
        self._update_lamps()

    def _step_once(self, each=None) -> None:
        p.stepSimulation(physicsClientId=self._client)
        self._steps += 1
        self._read_switches()
        if each is not None:
            each()

    def _ik(self, position: np.ndarray, seed: list[float]) -> list[float]:
        """Joint angles that put the fingertip at position, pointing into the panel, refined in
        the kinematics-only client (the world's arm does not move)."""
        s, arm = self._shadow, self._ik_arm
        q = list(seed)
        for _ in range(IK_ROUNDS):
            for joint, angle in zip(self._joints, q):
                p.resetJointState(arm, joint, angle, physicsClientId=s)
            tip = p.getLinkState(arm, self._finger, computeForwardKinematics=True,
                                 physicsClientId=s)[4]
            if math.dist(tip, position) < IK_TOLERANCE and _aligned(
                    p.getLinkState(arm, self._finger, physicsClientId=s)[5]):
                break
            q = list(p.calculateInverseKinematics(
                arm, self._finger, list(position), TOOL_ORIENTATION,
                lowerLimits=self._lower, upperLimits=self._upper, jointRanges=self._ranges,
                restPoses=q, maxNumIterations=100, residualThreshold=1e-5,
                physicsClientId=s))[:len(self._joints)]
        return q

    # -- switches and lamps -------------------------------------------------------------------

    def _button_position(self, link: int) -> float:
        return float(p.getJointState(self._machine, link, physicsClientId=self._client)[0])

    def _read_switches(self) -> None:
        t = self.sim_time
        for name, link in self._buttons.items():
            depth = self._button_position(link)
            if depth > self._peak[name]:
                self._peak[name] = depth
            if not self._switch[name] and depth >= SWITCH_ON * BUTTON_TRAVEL:
                self._switch[name] = True
                self.model.press_down(name, t)
            elif self._switch[name] and depth < SWITCH_OFF * BUTTON_TRAVEL:
                self._switch[name] = False
                self.model.release(name, t)

    def _update_lamps(self) -> None:
        running = self.scenario.device.behaviour.running_lamp
        for label, lit in self.model.lamps(self.sim_time).items():
            colour = (LAMP_RUNNING if label == running else LAMP_LIT) if lit else LAMP_DARK
            if self._lamp_colour.get(label) != colour:
                p.changeVisualShape(self._lamps[label], -1, rgbaColor=(*colour, 1.0),
                                    physicsClientId=self._client)
                self._lamp_colour[label] = colour

    # -- building -----------------------------------------------------------------------------

    def _load_arm(self, client: int) -> int:
        arm = self.scenario.world.arm
        try:
            body = p.loadURDF(self._urdf, arm.base_position,
                              p.getQuaternionFromEuler((0.0, 0.0, math.radians(arm.base_yaw))),
                              useFixedBase=True, physicsClientId=client)
        except p.error as exc:
            raise ValueError(f'cannot load the arm {arm.urdf!r} from pybullet_data '
                             f'({pybullet_data.getDataPath()}): {exc}') from None
        if client == self._shadow:
            joints = self._movable(body, client)
            info = [p.getJointInfo(body, j, physicsClientId=client) for j in joints]
            self._lower = [i[8] for i in info]
            self._upper = [i[9] for i in info]
            self._ranges = [u - lo for lo, u in zip(self._lower, self._upper)]
        return body

    @staticmethod
    def _movable(body: int, client: int) -> list[int]:
        return [j for j in range(p.getNumJoints(body, physicsClientId=client))
                if p.getJointInfo(body, j, physicsClientId=client)[2]
                in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)]

    def _build_device(self) -> None:
        """The machine (body + button links) and the lamp bodies; sets the panel geometry."""
        c = self._client
        device = self.scenario.device
        body = device.body
        hx, hy, hz = body.half_extents
        centre = np.asarray(body.position, dtype=float)
        self._panel_normal = np.array([1.0, 0.0, 0.0])    # into the panel
        self._panel_right = np.array([0.0, -1.0, 0.0])    # right, seen from the front
        face = centre - hx * self._panel_normal           # centre of the front panel

        def on_panel(right: float, up: float, out: float) -> np.ndarray:
            return face + right * self._panel_right + up * np.array([0.0, 0.0, 1.0]) \
                - out * self._panel_normal

        # A generated URDF: pybullet enforces the joint limits (the buttons' stops) of loaded
        # bodies reliably, unlike limits set with changeDynamics on a createMultiBody.
        buttons = []
        self._button_surface: dict[str, np.ndarray] = {}
        for button in device.buttons:
            # Link frame at the cylinder's centre; its outer face stands PROTRUSION proud.
            mid = on_panel(*button.position, BUTTON_PROTRUSION - 0.5 * BUTTON_LENGTH) - centre
            buttons.append((button.name, button.radius, tuple(float(v) for v in mid)))
            self._button_surface[button.name] = on_panel(*button.position, BUTTON_PROTRUSION)
        path = f'{self._tmpdir}/device.urdf'
        with open(path, 'w', encoding='utf-8') as handle:
            handle.write(device_urdf(self.scenario.name, body.half_extents, body.rgb, buttons))
        self._machine = p.loadURDF(path, list(centre), useFixedBase=True, physicsClientId=c)
        self._buttons = {b.name: i for i, b in enumerate(device.buttons)}
        for link in self._buttons.values():
            p.setJointMotorControl2(self._machine, link, p.POSITION_CONTROL, targetPosition=0.0,
                                    force=SPRING_FORCE, positionGain=0.2, physicsClientId=c)
        display = device.display
        w, h = display.lamp_size
        half = (0.5 * LAMP_DEPTH, 0.5 * w, 0.5 * h)
        self._lamps: dict[str, int] = {}
        for label, (right, up) in display.lamp_positions().items():
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half,
                                      rgbaColor=(*LAMP_DARK, 1.0), physicsClientId=c)
            self._lamps[label] = p.createMultiBody(
                0.0, -1, vis, list(on_panel(right, up, 0.5 * LAMP_DEPTH)), physicsClientId=c)


def _aligned(orientation) -> bool:
    """The tool axis points along +x within about 1 degree."""
    axis = p.getMatrixFromQuaternion(orientation)[2::3]
    return axis[0] > math.cos(math.radians(1.0))
