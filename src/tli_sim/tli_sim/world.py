"""The simulated world (pybullet, no ROS): table, scale, arm, top-down camera and one object."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
import math
import shutil
import tempfile
from typing import Any

import numpy as np
from PIL import Image
import pybullet as p
import pybullet_data

from tli_sim.scenario import ObjectSpec, Scenario

Vec3 = tuple[float, float, float]

TEXTURE_SIZE = 128       # [px] side of a generated texture
# pybullet's box mesh maps a quarter of the texture's width and height onto each face, so box
# textures repeat four times as often; other shapes wrap the texture once around.
UV_REPEAT = {'box': 4}
TEXTURE_VARIANTS = 4     # distinct random layouts per noise/stripes setting (bounds texture count)
CONTRAST_STEP = 0.05     # textures are generated at this contrast resolution
# Soft, mostly ambient light: shading then says little about shape, so that the colour and
# texture a perception node measures depend on the object's surface rather than its geometry.
LIGHT = {'lightDirection': (0.4, 0.3, 1.0), 'lightAmbientCoeff': 0.8, 'lightDiffuseCoeff': 0.2,
         'lightSpecularCoeff': 0.0}
# Anomalies of an episode's first render (scenario world.anomalies):
COLOUR_CAST = 'colour_cast'     # a per-channel gain on the colour image (white balance)
OCCLUSION = 'occlusion'         # a plate between the camera and the object covers part of it
PARTIAL_VIEW = 'partial_view'   # the camera looks off to one side: the object is cut at a border
MOTION_BLUR = 'motion_blur'     # the object moves during the exposure (colour and depth smeared)
BLUR_SAMPLES = 7                # renders averaged along the motion
OCCLUDER_HALF_EXTENTS = (0.03, 0.03, 0.002)   # [m] the plate (visual only, parked out of view)
OCCLUDER_DISTANCE = 0.4         # the plate's place between the object's top (0) and the eye (1)
OCCLUDER_RGB = (0.32, 0.32, 0.34)
PARKED = (0.0, 0.0, -50.0)      # [m] where the plate waits, far below the table
NO_ANOMALY = 'none'             # place_object(anomaly=NO_ANOMALY): a normal first frame set


@dataclass(frozen=True)
class ObjectInstance:
    """The sampled parameters of one presented object."""

    shape: str
    dimensions: Mapping[str, Any]   # radius/length [m] or half_extents (x, y, z) [m]
    orientation: str                # name of the sampled orientation choice
    rpy: Vec3                       # orientation before the placement yaw [deg]
    mass: float                     # [kg]
    rgb: Vec3                       # [0..1]
    texture_pattern: str
    texture_contrast: float         # [0..1]
    texture_frequency: int          # cycles around the body, or per box face
    texture_variant: int
    x: float                        # drop position, offset from the scale centre [m]
    y: float                        # [m]
    yaw: float                      # [deg]


@dataclass(frozen=True)
class EpisodeTruth:
    """Ground truth of an episode; only the evaluator may see it."""

    episode_id: str
    object_name: str
    category: str
    instance: ObjectInstance
    rest_position: Vec3                             # settled base position [m], world frame
    rest_orientation: tuple[float, float, float, float]  # settled quaternion (x, y, z, w)
    sim_time: float                                 # after settling [s]
    revisit_of: str = ''                            # episode whose object this one presents again
    anomaly: str = ''                               # anomaly of the first frame ('' none)
    colour_gain: Vec3 = (1.0, 1.0, 1.0)             # per-channel gain of a colour_cast
    anomaly_amount: float = 0.0                     # occlusion / partial_view: share of the
    #                                                 object's image box; motion_blur: travel [m]
    anomaly_direction: float = 0.0                  # [rad] side of the cut, of the plate, of
    #                                                 the motion


@dataclass(frozen=True)
class CameraFrame:
    """Pose of the camera's optical frame (x right, y down, z forward) in the world frame."""

    position: Vec3
    orientation: tuple[float, float, float, float]  # quaternion (x, y, z, w)


DRIFT_SCALE = (0.25, 4.0)   # a size drift stops at these factors of the drawn dimensions


def sample_instance(spec: ObjectSpec, rng: np.random.Generator,
                    presented: int = 0) -> ObjectInstance:
    """Draw one instance of an object from its scenario ranges, drifted as far as `presented`
    episodes take its drift (the same draws from `rng` with and without a drift)."""
    drifted = spec.drift.episodes(presented)
    scale = float(np.clip((1.0 + spec.drift.size) ** drifted, *DRIFT_SCALE))
    dims: dict[str, Any] = {}
    for key, value in spec.dimensions.items():
        if key == 'half_extents':
            dims[key] = tuple(scale * float(rng.uniform(*r)) for r in value)
        else:
            dims[key] = scale * float(rng.uniform(*value))
    probabilities = np.array([o.probability for o in spec.orientations])
    orientation = spec.orientations[int(rng.choice(len(probabilities),
                                                   p=probabilities / probabilities.sum()))]
    jitter = rng.normal(0.0, spec.colour.jitter, 3) if spec.colour.jitter > 0 else 0.0
    mean = np.asarray(spec.colour.rgb, dtype=float)
    if drifted:
        mean = np.clip(mean + drifted * np.asarray(spec.drift.colour, dtype=float), 0.0, 1.0)
    rgb = np.clip(mean + jitter, 0.0, 1.0)
    tex = spec.texture
    contrast = round(float(rng.uniform(*tex.contrast)) / CONTRAST_STEP) * CONTRAST_STEP
    frequency = int(round(float(rng.uniform(*tex.frequency))))
    return ObjectInstance(
        shape=spec.shape, dimensions=dims, orientation=orientation.name,
        rpy=orientation.rpy, mass=scale ** 3 * float(rng.uniform(*spec.mass)),
        rgb=tuple(float(c) for c in rgb),
        texture_pattern=tex.pattern, texture_contrast=round(contrast, 4),
        texture_frequency=max(1, frequency), texture_variant=int(rng.integers(TEXTURE_VARIANTS)),
        x=float(rng.uniform(*spec.placement.x)), y=float(rng.uniform(*spec.placement.y)),
        yaw=float(rng.uniform(*spec.placement.yaw)))


def redraw_pose(instance: ObjectInstance, spec: ObjectSpec,
                rng: np.random.Generator) -> ObjectInstance:
    """The same instance (dimensions, mass, colour, texture) lying anew: orientation, x, y, yaw."""
    probabilities = np.array([o.probability for o in spec.orientations])
    orientation = spec.orientations[int(rng.choice(len(probabilities),
                                                   p=probabilities / probabilities.sum()))]
    return replace(instance, orientation=orientation.name, rpy=orientation.rpy,
                   x=float(rng.uniform(*spec.placement.x)),
                   y=float(rng.uniform(*spec.placement.y)),
                   yaw=float(rng.uniform(*spec.placement.yaw)))


def draw_object(objects: tuple[ObjectSpec, ...], presented: int,
                rng: np.random.Generator) -> ObjectSpec:
    """Draw an object at random among those offered once presented episodes were presented.

    An object is offered when appears_after <= presented < disappears_after (if it has one),
    with probability proportional to its weight. Equal weights draw with rng.integers (the draw
    of the scenarios without weights); ValueError if nothing is offered.
    """
    offered = [o for o in objects if o.offered(presented)]
    if not offered:
        raise ValueError(f'no object is offered after {presented} episodes')
    weights = np.array([o.weight for o in offered])
    if np.all(weights == weights[0]):
        return offered[int(rng.integers(len(offered)))]
    return offered[int(rng.choice(len(offered), p=weights / weights.sum()))]


def make_texture(pattern: str, contrast: float, frequency: int, variant: int,
                 repeat: int = 1, size: int = TEXTURE_SIZE) -> np.ndarray:
    """A grey RGB uint8 texture: 255 where unmodulated, down to 255 * (1 - contrast).

    frequency cycles (stripes, checker cells, noise cells) span 1/repeat of the texture side.
    """
    u = (np.arange(size) + 0.5) / size
    frequency *= repeat
    rng = np.random.default_rng([variant, frequency, 7])
    if pattern == 'none' or contrast <= 0.0:
        level = np.zeros((size, size))
    elif pattern == 'stripes':
        phase = rng.uniform(0.0, 1.0)
        level = np.broadcast_to((np.floor(u * frequency + phase) % 2)[None, :], (size, size))
    elif pattern == 'checker':
        cells = np.floor(u * frequency)
        level = (cells[:, None] + cells[None, :]) % 2
    elif pattern == 'noise':
        grid = rng.uniform(0.0, 1.0, (frequency, frequency))
        index = np.minimum((u * frequency).astype(int), frequency - 1)
        level = grid[np.ix_(index, index)]
    else:
        raise ValueError(f'unknown texture pattern {pattern!r}')
    grey = np.rint(255.0 * (1.0 - contrast * level)).astype(np.uint8)
    return np.repeat(grey[:, :, None], 3, axis=2)


def metric_depth(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """OpenGL depth buffer values [0..1] -> distance along the optical axis [m]."""
    d = np.asarray(buffer, dtype=np.float64)
    return (far * near / (far - (far - near) * d)).astype(np.float32)


def optical_frame(eye: Vec3, target: Vec3, up: Vec3) -> CameraFrame:
    """The optical frame of a camera at eye looking at target with 'up' shown upwards."""
    z = np.subtract(target, eye).astype(float)
    z /= np.linalg.norm(z)
    y = -(np.asarray(up, dtype=float) - np.dot(up, z) * z)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    return CameraFrame(position=tuple(float(v) for v in eye),
                       orientation=_matrix_to_quaternion(np.column_stack([x, y, z])))


def _matrix_to_quaternion(m: np.ndarray) -> tuple[float, float, float, float]:
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s
    return tuple(float(v) + 0.0 for v in q)  # + 0.0 turns -0.0 into 0.0


class PhysicsWorld:
    """What a pybullet world owns and counts: its DIRECT clients (the attributes named in
    PHYSICS_CLIENTS), a folder of generated files, and simulated time in whole time steps
    (self._steps of self._dt_ns). A context manager; close() is idempotent."""

    PHYSICS_CLIENTS: tuple[str, ...] = ('_client',)

    def close(self) -> None:
        """Disconnect the physics clients and delete the generated files (idempotent)."""
        for attr in self.PHYSICS_CLIENTS:
            client = getattr(self, attr, -1)
            if client >= 0:
                try:
                    p.disconnect(physicsClientId=client)
                except p.error:
                    pass
                setattr(self, attr, -1)
        shutil.rmtree(self._tmpdir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def sim_time_ns(self) -> int:
        return self._steps * self._dt_ns

    @property
    def time_step_ns(self) -> int:
        return self._dt_ns

    @property
    def sim_time(self) -> float:
        """Simulated time since the last reset [s]."""
        return self.sim_time_ns / 1e9


class World(PhysicsWorld):
    """One pybullet DIRECT client holding the scenario's world; several may coexist."""

    def __init__(self, scenario: Scenario, seed: int | None = None) -> None:
        self.scenario = scenario
        self._client = p.connect(p.DIRECT)
        if self._client < 0:
            raise RuntimeError('cannot start a pybullet DIRECT client')
        self._tmpdir = tempfile.mkdtemp(prefix='tli_sim_')
        self._truths: dict[str, EpisodeTruth] = {}
        cam = scenario.world.camera
        self._view = p.computeViewMatrix(cam.eye, cam.target, cam.up)
        self._projection = p.computeProjectionMatrixFOV(cam.fov, cam.width / cam.height,
                                                        cam.near, cam.far)
        self.camera_frame = optical_frame(cam.eye, cam.target, cam.up)
        self._dt_ns = int(round(scenario.world.physics.time_step * 1e9))
        try:
            self.reset(scenario.seed if seed is None else seed)
        except BaseException:
            self.close()
            raise

    # -- lifecycle ----------------------------------------------------------------------------

    def reset(self, seed: int) -> None:
        """Rebuild the empty world; it then behaves exactly as a new World(scenario, seed)."""
        if seed < 0:
            raise ValueError(f'seed must be >= 0, got {seed}')
        c = self._client
        spec = self.scenario.world
        p.resetSimulation(physicsClientId=c)
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        p.setTimeStep(spec.physics.time_step, physicsClientId=c)
        p.setGravity(0.0, 0.0, -spec.physics.gravity, physicsClientId=c)
        floor = p.loadURDF('plane.urdf', physicsClientId=c)
        # The table hides the floor from the camera, but TinyRenderer would still rasterise it
        # under the whole image, a large share of a frame's time; alpha 0 makes the renderer
        # skip it.
        p.changeVisualShape(floor, -1, rgbaColor=(1.0, 1.0, 1.0, 0.0), physicsClientId=c)
        table = spec.table
        self._table = self._static_box(table.half_extents,
                                       (*table.position, table.half_extents[2]), table.rgb)
        self.table_top = 2.0 * table.half_extents[2]
        scale = spec.scale
        self._scale = self._static_box(
            scale.half_extents, (*scale.position, self.table_top + scale.half_extents[2]),
            scale.rgb)
        self.scale_top = self.table_top + 2.0 * scale.half_extents[2]
        physics = spec.physics
        p.changeDynamics(self._scale, -1, lateralFriction=physics.lateral_friction,
                         rollingFriction=physics.rolling_friction,
                         spinningFriction=physics.spinning_friction, physicsClientId=c)
        arm = spec.arm
        try:
            self._arm = p.loadURDF(
                arm.urdf, arm.base_position,
                p.getQuaternionFromEuler((0.0, 0.0, math.radians(arm.base_yaw))),
                useFixedBase=True, physicsClientId=c)
        except p.error as exc:
            raise ValueError(f'cannot load the arm {arm.urdf!r} from pybullet_data '
                             f'({pybullet_data.getDataPath()}): {exc}') from None
        self._arm_joints = [j for j in range(p.getNumJoints(self._arm, physicsClientId=c))
                            if p.getJointInfo(self._arm, j, physicsClientId=c)[2]
                            in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)]
        if arm.home_joints and len(arm.home_joints) != len(self._arm_joints):
            raise ValueError(f'{arm.urdf} has {len(self._arm_joints)} movable joints but '
                             f'home_joints lists {len(arm.home_joints)}')
        self._home = list(arm.home_joints) or [0.0] * len(self._arm_joints)
        self._arm_colours = [(shape[1], shape[7]) for shape in
                             p.getVisualShapeData(self._arm, physicsClientId=c)]
        self._arm_hidden = False
        self._textures: dict[tuple, tuple[int, float]] = {}
        self._object: int | None = None
        self.home()
        self._steps = 0
        self._seq = 0
        self._base = 0          # episodes before the last reseed (the draws count from there)
        self.seed = int(seed)
        self.session = int(np.random.SeedSequence([self.seed, 0x7715]).generate_state(1)[0])
        self.episode_id = ''
        self._noise_rng = np.random.default_rng([self.seed, 0, 1])
        self._pending: EpisodeTruth | None = None   # an anomaly for the next render
        self._occluder: int | None = None           # the occlusion plate, made when first used

    def reseed(self, seed: int) -> None:
        """Restart the random draws from `seed` and keep the scene's history (episode count,
        every episode's object): what is presented next no longer depends on what was presented
        before. New episodes get ids of a new session."""
        if seed < 0:
            raise ValueError(f'seed must be >= 0, got {seed}')
        self.seed = int(seed)
        self._base = self._seq
        self.session = int(np.random.SeedSequence([self.seed, 0x7715, self._seq])
                           .generate_state(1)[0])
        self._noise_rng = np.random.default_rng([self.seed, 0, 1])

    # -- time ---------------------------------------------------------------------------------

    def step(self, steps: int = 1) -> float:
        """Advance the physics by steps time steps; returns the new sim_time [s]."""
        for _ in range(steps):
            p.stepSimulation(physicsClientId=self._client)
        self._steps += steps
        return self.sim_time

    # -- episodes -----------------------------------------------------------------------------

    @property
    def anomaly_kinds(self) -> tuple[str, ...]:
        """The anomalies this world draws (none when its probability is 0)."""
        return self.scenario.world.anomalies.drawn_kinds

    def place_object(self, name: str | None = None, revisit: str | None = None,
                     anomaly: str | None = None) -> EpisodeTruth:
        """Remove the previous object, drop a sampled one on the scale and let it settle.

        name selects the object (ValueError if the scenario has none of that name); None or ''
        draws one at random among the objects whose appears_after is at most the number of
        episodes presented in this session, weighted by their weight. revisit (an episode id of
        this World; ValueError if unknown) presents that episode's object instance again with a
        new drop pose; a name given with it must be that object's. anomaly (for an evaluator
        that wants a harder test): None draws as the world does, NO_ANOMALY presents a normal
        first frame set, a kind the world's anomalies give a range for (ValueError for any
        other) that anomaly, its amount drawn as usual. Raises before anything changes.
        """
        if anomaly not in (None, NO_ANOMALY) and anomaly not in self.anomaly_kinds:
            raise ValueError(f"anomaly {anomaly!r} is none of this world's kinds "
                             f'{list(self.anomaly_kinds)} (nor {NO_ANOMALY!r})')
        spec = self.scenario.object(name) if name else None
        previous = self.truth(revisit) if revisit else None
        if previous is not None:
            if spec is not None and spec.name != previous.object_name:
                raise ValueError(f'episode {revisit!r} presented {previous.object_name!r}, '
                                 f'not {spec.name!r}')
            spec = self.scenario.object(previous.object_name)
        self._seq += 1
        rng = np.random.default_rng([self.seed, self._seq - self._base, 0])
        if previous is not None:
            instance = redraw_pose(previous.instance, spec, rng)
        else:
            if spec is None:
                try:
                    spec = draw_object(self.scenario.objects, self._seq - 1, rng)
                except ValueError:
                    self._seq -= 1
                    raise
            instance = sample_instance(spec, rng, self._seq - 1)
        anomaly, gain, amount, direction = self._draw_anomaly(anomaly)
        self._remove_object()
        self._object = self._build(instance)
        self.step(self.scenario.world.physics.settle_steps)
        self.episode_id = f'{self.session:08x}-{self._seq:05d}'
        self._noise_rng = np.random.default_rng([self.seed, self._seq, 1])
        position, orientation = p.getBasePositionAndOrientation(self._object,
                                                                physicsClientId=self._client)
        truth = EpisodeTruth(
            episode_id=self.episode_id, object_name=spec.name, category=spec.category,
            instance=instance, rest_position=tuple(position),
            rest_orientation=tuple(orientation), sim_time=self.sim_time,
            revisit_of=revisit or '', anomaly=anomaly, colour_gain=gain,
            anomaly_amount=amount, anomaly_direction=direction)
        self._truths[self.episode_id] = truth
        self._pending = truth if anomaly else None
        return truth

    def clear(self) -> None:
        """Remove the object (the scale is empty until the next placement)."""
        self._remove_object()
        self.episode_id = ''
        self._pending = None

    def label(self, episode_id: str) -> str:
        """The teacher's label of an episode: its category, or '' when its object is unlabelled.

        ValueError if the episode is unknown.
        """
        truth = self.truth(episode_id)
        return truth.category if self.scenario.object(truth.object_name).labelled else ''

    def truth(self, episode_id: str) -> EpisodeTruth:
        """Ground truth of an episode of this World (any session); ValueError if unknown."""
        try:
            return self._truths[episode_id]
        except KeyError:
            raise ValueError(f'unknown episode {episode_id!r}') from None

    def home(self) -> None:
        """Put the arm in its home configuration and hold it there."""
        for joint, angle in zip(self._arm_joints, self._home):
            p.resetJointState(self._arm, joint, angle, 0.0, physicsClientId=self._client)
        p.setJointMotorControlArray(self._arm, self._arm_joints, p.POSITION_CONTROL,
                                    targetPositions=self._home, physicsClientId=self._client)
        self._hide_arm_if_unseen()

    def _hide_arm_if_unseen(self) -> None:
        """TinyRenderer rasterises the arm even where nothing of it reaches the image (about a
        third of a frame's time at home, outside the view). When the arm is nowhere in the
        camera image of the empty scene, it is drawn transparent, which the renderer skips:
        an object on the scale only adds nearer surfaces, so every image stays bit for bit
        what it was. Any move of the arm shows it again."""
        if self._object is not None:
            return
        self._show_arm(True)
        seen = self._buffers()
        self._show_arm(False)
        self._arm_hidden = all(np.array_equal(a, b) for a, b in zip(self._buffers(), seen))
        if not self._arm_hidden:
            self._show_arm(True)

    def _show_arm(self, visible: bool) -> None:
        for link, rgba in self._arm_colours:
            p.changeVisualShape(self._arm, link, rgbaColor=rgba if visible
                                else (*rgba[:3], 0.0), physicsClientId=self._client)

    def _buffers(self, view=None) -> tuple[np.ndarray, np.ndarray]:
        """TinyRenderer's noise-free RGBA (H x W x 4 uint8) and OpenGL depth buffer (H x W),
        from the camera's view or another `view` matrix."""
        cam = self.scenario.world.camera
        _, _, rgba, depth, _ = p.getCameraImage(
            cam.width, cam.height, self._view if view is None else view, self._projection,
            shadow=0,
            renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self._client, **LIGHT)
        return (np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4),
                np.asarray(depth).reshape(cam.height, cam.width))

    def arm_joint_positions(self) -> list[float]:
        return [p.getJointState(self._arm, j, physicsClientId=self._client)[0]
                for j in self._arm_joints]

    def set_arm_joint_positions(self, angles: list[float]) -> None:
        """Move the arm joints instantly (used to leave the home configuration)."""
        for joint, angle in zip(self._arm_joints, angles):
            p.resetJointState(self._arm, joint, angle, 0.0, physicsClientId=self._client)
        if self._arm_hidden:
            self._show_arm(True)
            self._arm_hidden = False

    # -- sensors ------------------------------------------------------------------------------

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """Colour (H x W x 3 uint8) and metric depth (H x W float32 [m]) with sensor noise.

        The first render after a placement with an anomaly shows it (before the noise): a
        colour_cast multiplies each colour channel by the episode's gain; an occlusion puts a
        plate between the camera and the object; a partial_view turns the camera so that the
        object is cut at a border; a motion_blur averages renders along the object's motion.
        Later renders are normal.
        """
        cam = self.scenario.world.camera
        noise = self.scenario.world.noise
        pending, self._pending = self._pending, None
        kind = pending.anomaly if pending is not None else ''
        if kind == MOTION_BLUR:
            rgb, depth = self._blurred(pending.anomaly_amount, pending.anomaly_direction)
        else:
            if kind == PARTIAL_VIEW:
                rgba, buffer = self._buffers(self._turned_view(pending.anomaly_amount,
                                                               pending.anomaly_direction))
            elif kind == OCCLUSION:
                rgba, buffer = self._occluded(pending.anomaly_amount,
                                              pending.anomaly_direction)
            else:
                rgba, buffer = self._buffers()
            rgb = rgba[:, :, :3]
            depth = metric_depth(buffer, cam.near, cam.far)
        if kind == COLOUR_CAST:
            rgb = rgb * np.asarray(pending.colour_gain)
        if noise.colour_std > 0:
            noisy = rgb + self._noise_rng.normal(0.0, noise.colour_std, rgb.shape)
            rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        elif rgb.dtype != np.uint8:
            rgb = np.clip(np.rint(rgb), 0, 255).astype(np.uint8)
        else:
            rgb = rgb.copy()
        if noise.depth_std > 0:
            depth = (depth + self._noise_rng.normal(0.0, noise.depth_std, depth.shape)
                     ).astype(np.float32)
        return rgb, depth

    def camera_intrinsics(self) -> tuple[int, int, float, float, float, float]:
        """(width, height, fx, fy, cx, cy) in pixels of the pinhole model of render()."""
        cam = self.scenario.world.camera
        fy = 0.5 * cam.height / math.tan(math.radians(cam.fov) / 2.0)
        # Square pixels. TinyRenderer samples each pixel at its integer corner, counting rows
        # from the bottom before flipping the image, so the optical axis passes through column
        # width / 2 and row height / 2 - 1 (measured on the scale's edges, see tests/sim).
        return (cam.width, cam.height, fy, fy, cam.width / 2.0, cam.height / 2.0 - 1.0)

    def scale_force(self) -> float:
        """Load the scale measures [N]: normal forces of the object's contacts with it, + noise."""
        force = 0.0
        if self._object is not None:
            contacts = p.getContactPoints(bodyA=self._object, bodyB=self._scale,
                                          physicsClientId=self._client)
            force = float(sum(c[9] for c in contacts))
        std = self.scenario.world.noise.force_std
        return force + float(self._noise_rng.normal(0.0, std)) if std > 0 else force

    # -- internals ----------------------------------------------------------------------------

    def _draw_anomaly(self, forced: str | None = None) -> tuple[str, Vec3, float, float]:
        """(kind, colour gain, amount, direction) of the anomaly of the episode being placed,
        from its own generator (seed, seq, 2); the kind is drawn only when several are on, so
        a world with colour casts alone draws what it always did. `forced`: see place_object
        (a forced kind draws its amount from the same generator, after the same two draws)."""
        spec = self.scenario.world.anomalies
        none = ('', (1.0, 1.0, 1.0), 0.0, 0.0)
        if forced == NO_ANOMALY or (forced is None and spec.probability <= 0.0):
            return none
        rng = np.random.default_rng([self.seed, self._seq, 2])
        happens = rng.random() < spec.probability
        kinds = spec.kinds
        kind = kinds[int(rng.integers(len(kinds)))] if len(kinds) > 1 else kinds[0]
        if forced is not None:
            kind = forced
        elif not happens:
            return none
        if kind == COLOUR_CAST:
            return kind, tuple(float(g) for g in rng.uniform(*spec.colour_gain, 3)), 0.0, 0.0
        amount = float(rng.uniform(*getattr(spec, kind)))
        return kind, (1.0, 1.0, 1.0), amount, float(rng.uniform(0.0, 2.0 * math.pi))

    # -- anomalous renders (an image box: the extent of some world points in an image) -------

    def _object_points(self) -> np.ndarray:
        """World points (N x 3) of the object's surface seen in the camera's own image."""
        cam = self.scenario.world.camera
        _, _, _, buffer, seg = p.getCameraImage(
            cam.width, cam.height, self._view, self._projection, shadow=0,
            renderer=p.ER_TINY_RENDERER, physicsClientId=self._client, **LIGHT)
        seg = np.asarray(seg).reshape(cam.height, cam.width)
        rows, cols = np.nonzero((seg & ((1 << 24) - 1)) == self._object)
        if not len(rows):
            return np.zeros((0, 3))
        buffer = np.asarray(buffer).reshape(cam.height, cam.width)[rows, cols]
        ndc = np.stack([(cols + 0.5) / cam.width * 2.0 - 1.0,
                        1.0 - (rows + 0.5) / cam.height * 2.0, 2.0 * buffer - 1.0,
                        np.ones(len(rows))], axis=1)
        world = ndc @ np.linalg.inv(self._matrix(self._view)).T
        return world[:, :3] / world[:, 3:4]

    def _matrix(self, view) -> np.ndarray:
        """Projection x view as a 4 x 4 array (pybullet's are column-major lists)."""
        return (np.asarray(self._projection).reshape(4, 4).T
                @ np.asarray(view).reshape(4, 4).T)

    def _image_box(self, points: np.ndarray, view=None) -> tuple[float, float, float, float]:
        """(u0, u1, v0, v1) [px] of world points in the image of `view` (the camera's own by
        default)."""
        cam = self.scenario.world.camera
        clip = np.c_[points, np.ones(len(points))] @ self._matrix(
            self._view if view is None else view).T
        ndc = clip[:, :2] / clip[:, 3:4]
        u = (ndc[:, 0] + 1.0) * 0.5 * cam.width
        v = (1.0 - ndc[:, 1]) * 0.5 * cam.height
        return float(u.min()), float(u.max()), float(v.min()), float(v.max())

    def _turned_view(self, share: float, direction: float):
        """A view matrix from the camera's eye, looking off to one side (the border nearest
        `direction` in the image), so that `share` of the object's image box is outside; None
        when the object is not in the image."""
        cam = self.scenario.world.camera
        points = self._object_points()
        if not len(points):
            return None
        side = int(((direction + math.pi / 4) % (2.0 * math.pi)) // (math.pi / 2))
        width, height = cam.width, cam.height

        def outside(offset: np.ndarray) -> float:
            u0, u1, v0, v1 = self._image_box(points, view_at(offset))
            cut = (u1 - width, v1 - height, -u0, -v0)[side]   # right, bottom, left, top
            return max(0.0, min(1.0, cut / max((u1 - u0, v1 - v0)[side % 2], 1e-9)))

        def view_at(offset: np.ndarray):
            return p.computeViewMatrix(cam.eye, tuple(np.asarray(cam.target) + offset),
                                       cam.up)
        # the horizontal direction of the target that moves the box furthest to that border
        best, axis = -math.inf, np.zeros(3)
        for candidate in (np.array(a, dtype=float) for a in
                          ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0))):
            u0, u1, v0, v1 = self._image_box(points, view_at(candidate * 0.01))
            moved = ((u0 + u1) / 2, (v0 + v1) / 2, -(u0 + u1) / 2, -(v0 + v1) / 2)[side]
            if moved > best:
                best, axis = moved, candidate
        low, high = 0.0, 0.05
        while outside(axis * high) < share and high < 5.0:
            low, high = high, high * 2.0
        for _ in range(30):
            mid = (low + high) / 2.0
            if outside(axis * mid) < share:
                low = mid
            else:
                high = mid
        return view_at(axis * high)

    def _occluded(self, share: float, direction: float) -> tuple[np.ndarray, np.ndarray]:
        """Buffers with a plate between the eye and the object, moved from the object's centre
        towards `direction` (world x-y) until it covers `share` of the object's image box."""
        c = self._client
        hx, hy, hz = OCCLUDER_HALF_EXTENTS
        if self._occluder is None:
            visual = p.createVisualShape(p.GEOM_BOX, halfExtents=OCCLUDER_HALF_EXTENTS,
                                         rgbaColor=(*OCCLUDER_RGB, 1.0), physicsClientId=c)
            self._occluder = p.createMultiBody(0.0, -1, visual, PARKED, physicsClientId=c)
        points = self._object_points()
        if not len(points):
            return self._buffers()
        box = self._image_box(points)
        area = max((box[1] - box[0]) * (box[3] - box[2]), 1e-9)
        # the plate at OCCLUDER_DISTANCE of the way from the object's top to the eye
        eye = np.asarray(self.scenario.world.camera.eye)
        top = points[np.argmax(points[:, 2])]
        centre = top + OCCLUDER_DISTANCE * (eye - top)
        away = np.array([math.cos(direction), math.sin(direction), 0.0])
        corners = np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)])

        def covered(distance: float) -> float:
            plate = self._image_box(corners + centre + away * distance)
            du = min(box[1], plate[1]) - max(box[0], plate[0])
            dv = min(box[3], plate[3]) - max(box[2], plate[2])
            return max(0.0, du) * max(0.0, dv) / area
        low, high = 0.0, 4.0 * max(hx, hy) + float(np.ptp(points[:, :2], axis=0).max())
        for _ in range(30):
            mid = (low + high) / 2.0
            if covered(mid) > share:
                low = mid
            else:
                high = mid
        p.resetBasePositionAndOrientation(self._occluder, tuple(centre + away * low),
                                          (0.0, 0.0, 0.0, 1.0), physicsClientId=c)
        try:
            return self._buffers()
        finally:
            p.resetBasePositionAndOrientation(self._occluder, PARKED, (0.0, 0.0, 0.0, 1.0),
                                              physicsClientId=c)

    def _blurred(self, travel: float, direction: float) -> tuple[np.ndarray, np.ndarray]:
        """Colour (float) and metric depth averaged over BLUR_SAMPLES renders with the object
        moved along `direction` (world x-y), `travel` metres in all, centred on its pose."""
        c = self._client
        cam = self.scenario.world.camera
        position, orientation = p.getBasePositionAndOrientation(self._object,
                                                                physicsClientId=c)
        along = np.array([math.cos(direction), math.sin(direction), 0.0])
        rgb = np.zeros((cam.height, cam.width, 3))
        depth = np.zeros((cam.height, cam.width))
        try:
            for k in range(BLUR_SAMPLES):
                offset = (k / (BLUR_SAMPLES - 1) - 0.5) * travel
                p.resetBasePositionAndOrientation(
                    self._object, tuple(np.asarray(position) + along * offset), orientation,
                    physicsClientId=c)
                rgba, buffer = self._buffers()
                rgb += rgba[:, :, :3]
                depth += metric_depth(buffer, cam.near, cam.far)
        finally:
            p.resetBasePositionAndOrientation(self._object, position, orientation,
                                              physicsClientId=c)
        return rgb / BLUR_SAMPLES, (depth / BLUR_SAMPLES).astype(np.float32)

    def _static_box(self, half_extents: Vec3, position: Vec3, rgb: Vec3) -> int:
        c = self._client
        collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=half_extents,
                                           physicsClientId=c)
        visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half_extents,
                                     rgbaColor=(*rgb, 1.0), physicsClientId=c)
        return p.createMultiBody(0.0, collision, visual, position, physicsClientId=c)

    def _remove_object(self) -> None:
        if self._object is not None:
            # The collision shape stays registered: pybullet refuses to remove it even then.
            p.removeBody(self._object, physicsClientId=self._client)
            self._object = None

    def _build(self, inst: ObjectInstance) -> int:
        c = self._client
        dims = inst.dimensions
        if inst.shape == 'sphere':
            geometry, col, vis = p.GEOM_SPHERE, {'radius': dims['radius']}, {
                'radius': dims['radius']}
        elif inst.shape in ('cylinder', 'capsule'):
            geometry = p.GEOM_CYLINDER if inst.shape == 'cylinder' else p.GEOM_CAPSULE
            col = {'radius': dims['radius'], 'height': dims['length']}
            vis = {'radius': dims['radius'], 'length': dims['length']}
        else:
            geometry, col, vis = p.GEOM_BOX, {'halfExtents': dims['half_extents']}, {
                'halfExtents': dims['half_extents']}
        collision = p.createCollisionShape(geometry, physicsClientId=c, **col)
        visual = p.createVisualShape(geometry, rgbaColor=(*inst.rgb, 1.0), physicsClientId=c,
                                     **vis)
        lying = p.getQuaternionFromEuler([math.radians(a) for a in inst.rpy])
        turn = p.getQuaternionFromEuler((0.0, 0.0, math.radians(inst.yaw)))
        _, orientation = p.multiplyTransforms((0, 0, 0), turn, (0, 0, 0), lying)
        sx, sy = self.scenario.world.scale.position
        start = (sx + inst.x, sy + inst.y, self.scale_top + 0.5)
        body = p.createMultiBody(inst.mass, collision, visual, start, orientation,
                                 physicsClientId=c)
        lowest = p.getAABB(body, physicsClientId=c)[0][2]
        drop = self.scale_top + self.scenario.world.physics.drop_height - lowest
        p.resetBasePositionAndOrientation(body, (start[0], start[1], start[2] + drop),
                                          orientation, physicsClientId=c)
        physics = self.scenario.world.physics
        p.changeDynamics(body, -1, lateralFriction=physics.lateral_friction,
                         rollingFriction=physics.rolling_friction,
                         spinningFriction=physics.spinning_friction, physicsClientId=c)
        if inst.texture_pattern != 'none' and inst.texture_contrast > 0:
            texture, mean_level = self._texture(inst)
            # The texture multiplies the colour; brightening the colour by the texture's mean
            # keeps the surface's mean colour at inst.rgb, so that texture does not leak into
            # colour (a colour above 1 - contrast / 2 saturates and keeps a little of it).
            rgba = (*np.clip(np.asarray(inst.rgb) / mean_level, 0.0, 1.0), 1.0)
            p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=rgba,
                                physicsClientId=c)
        return body

    def _texture(self, inst: ObjectInstance) -> tuple[int, float]:
        key = (inst.texture_pattern, inst.texture_contrast, inst.texture_frequency,
               inst.texture_variant, UV_REPEAT.get(inst.shape, 1))
        if key not in self._textures:
            path = (f'{self._tmpdir}/{key[0]}_{int(round(key[1] * 100)):03d}_{key[2]:02d}_'
                    f'{key[3]}_{key[4]}.png')
            image = make_texture(*key)
            Image.fromarray(image).save(path)
            self._textures[key] = (p.loadTexture(path, physicsClientId=self._client),
                                   float(image[:, :, 0].mean()) / 255.0)
        return self._textures[key]
