"""Scenario files of the simulated world: YAML format, strict loader and frozen dataclasses."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
import math
import os
from pathlib import Path
from typing import Any

import yaml

SHAPES = ('sphere', 'cylinder', 'capsule', 'box')
# Dimension keys each shape needs (cylinder/capsule 'length' runs along the body's z axis).
SHAPE_DIMENSIONS = {
    'sphere': ('radius',),
    'cylinder': ('radius', 'length'),
    'capsule': ('radius', 'length'),
    'box': ('half_extents',),
}
PATTERNS = ('none', 'stripes', 'checker', 'noise')

Range = tuple[float, float]
Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file and the key path."""


@dataclass(frozen=True)
class CameraSpec:
    """Pinhole camera looking at the scale (OpenGL view, TinyRenderer)."""

    width: int            # [px]
    height: int           # [px]
    fov: float            # vertical field of view [deg]
    eye: Vec3             # camera position [m], world frame
    target: Vec3          # point looked at [m], world frame
    up: Vec3              # world direction shown as 'up' in the image
    near: float           # near clipping plane [m]
    far: float            # far clipping plane [m]


@dataclass(frozen=True)
class BoxSpec:
    """A static box body: the table (standing on the floor) or the scale (lying on the table)."""

    half_extents: Vec3    # [m]
    position: Vec2        # centre x, y [m], world frame
    rgb: Vec3             # colour [0..1]


@dataclass(frozen=True)
class ArmSpec:
    """The robot arm beside the table, loaded from pybullet_data."""

    urdf: str                       # path relative to pybullet_data, e.g. kuka_iiwa/model.urdf
    base_position: Vec3             # [m], world frame
    base_yaw: float                 # [deg]
    home_joints: tuple[float, ...]  # home angle of each movable joint [rad]; empty: all zero


@dataclass(frozen=True)
class PhysicsSpec:
    """Simulation stepping and contact parameters."""

    time_step: float          # [s]
    settle_steps: int         # steps simulated after dropping an object
    observe_steps: int        # steps simulated before a re-observation (so time advances)
    drop_height: float        # gap between the object's lowest point and the scale top [m]
    gravity: float            # [m/s^2], pointing down
    lateral_friction: float   # [1]
    rolling_friction: float   # [m]
    spinning_friction: float  # [m]


@dataclass(frozen=True)
class NoiseSpec:
    """Zero-mean Gaussian sensor noise."""

    depth_std: float    # [m]
    colour_std: float   # [0-255 intensity levels]
    force_std: float    # [N]


ANOMALY_KINDS = ('colour_cast', 'occlusion', 'partial_view', 'motion_blur')


@dataclass(frozen=True)
class AnomalySpec:
    """Transient sensor anomalies of an episode's first frame set (none by default). Each kind
    is on when its range is given; an anomalous episode draws one of the kinds that are on."""

    probability: float      # per episode, that its first frame set has an anomaly [0..1]
    colour_gain: Range | None = None   # colour_cast: per-channel gain of the colour image [1]
    occlusion: Range | None = None     # share of the object's image box a near plate covers
    partial_view: Range | None = None  # share of the object's image box outside the image
    motion_blur: Range | None = None   # distance the object travels during the exposure [m]

    @property
    def kinds(self) -> tuple[str, ...]:
        """The kinds that are on, in ANOMALY_KINDS order."""
        ranges = (self.colour_gain, self.occlusion, self.partial_view, self.motion_blur)
        return tuple(k for k, r in zip(ANOMALY_KINDS, ranges) if r is not None)

    @property
    def drawn_kinds(self) -> tuple[str, ...]:
        """The kinds the world really draws: none when its probability is 0."""
        return self.kinds if self.probability > 0.0 else ()


NO_ANOMALIES = AnomalySpec(probability=0.0, colour_gain=(1.0, 1.0))


@dataclass(frozen=True)
class WorldSpec:
    """Everything static in the world."""

    camera: CameraSpec
    table: BoxSpec
    scale: BoxSpec
    arm: ArmSpec
    physics: PhysicsSpec
    noise: NoiseSpec
    anomalies: AnomalySpec = NO_ANOMALIES


@dataclass(frozen=True)
class PerceptionSpec:
    """Feature names handed to perception (offered) and thinking (X_0) by the bringup."""

    offered_features: tuple[str, ...]
    initial_features: tuple[str, ...]


@dataclass(frozen=True)
class OrientationSpec:
    """One way an object may lie on the scale."""

    name: str
    probability: float
    rpy: Vec3   # roll, pitch, yaw applied before the placement yaw [deg]


@dataclass(frozen=True)
class ColourSpec:
    """Mean colour and per-channel Gaussian jitter."""

    rgb: Vec3       # [0..1]
    jitter: float   # standard deviation per channel [0..1]


@dataclass(frozen=True)
class DriftSpec:
    """A slow change of an object's look: from `after` presented episodes on (to `until`, -1:
    for ever), every further episode moves the mean colour by `colour` and scales every
    dimension by another `size` (relative; the mass with the volume)."""

    after: int = 0
    until: int = -1
    colour: Vec3 = (0.0, 0.0, 0.0)   # per episode [0..1 per channel]
    size: float = 0.0                # relative change of the dimensions per episode

    def episodes(self, presented: int) -> int:
        """How many episodes of drift have accumulated once `presented` were presented."""
        end = presented if self.until < 0 else min(presented, self.until)
        return max(0, end - self.after)


NO_DRIFT = DriftSpec()


@dataclass(frozen=True)
class TextureSpec:
    """A generated grey pattern that modulates the colour."""

    pattern: str        # one of PATTERNS
    contrast: Range     # modulation depth [0..1]
    frequency: Range    # cycles (checker cells, noise cells) per texture side [1]


@dataclass(frozen=True)
class PlacementSpec:
    """Where on the scale the object is dropped."""

    x: Range    # offset from the scale centre [m]
    y: Range    # offset from the scale centre [m]
    yaw: Range  # [deg]


@dataclass(frozen=True)
class ObjectSpec:
    """One kind of object the world can present, with the ranges its instances are drawn from."""

    name: str
    category: str
    shape: str
    dimensions: Mapping[str, Range | tuple[Range, Range, Range]]
    orientations: tuple[OrientationSpec, ...]
    mass: Range         # [kg]
    colour: ColourSpec
    texture: TextureSpec
    placement: PlacementSpec
    appears_after: int = 0   # random draws offer it once this many episodes were presented
    disappears_after: int = -1   # ... and no more once this many were (-1: never)
    weight: float = 1.0      # relative probability of a random draw among the objects offered
    labelled: bool = True    # the teacher knows it (LabelFeedback on request); False: never
    drift: DriftSpec = NO_DRIFT

    def offered(self, presented: int) -> bool:
        """Whether a random draw offers it once `presented` episodes were presented."""
        return self.appears_after <= presented and (self.disappears_after < 0
                                                     or presented < self.disappears_after)


@dataclass(frozen=True)
class ProtocolSpec:
    """Episode counts of the experiment protocol."""

    train_per_round: int
    test_per_round: int
    evidence_batch: int
    rounds: int


@dataclass(frozen=True)
class EvaluationSpec:
    """Ground truth for the evaluator only."""

    useful_features: tuple[str, ...]
    new_categories: tuple[str, ...] = ()   # appear only later and are never named by a teacher
    distractors: tuple[str, ...] = ()      # object names that are noise, not a category


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario file."""

    name: str
    description: str
    seed: int
    world: WorldSpec
    perception: PerceptionSpec
    objects: tuple[ObjectSpec, ...]
    protocol: ProtocolSpec
    evaluation: EvaluationSpec
    path: str = field(default='', compare=False)

    @property
    def object_names(self) -> list[str]:
        return [o.name for o in self.objects]

    @property
    def categories(self) -> list[str]:
        return sorted({o.category for o in self.objects})

    def object(self, name: str) -> ObjectSpec:
        """The object called name; raises ValueError listing the known names."""
        for spec in self.objects:
            if spec.name == name:
                return spec
        raise ValueError(f'scenario {self.name!r} has no object {name!r}; '
                         f'it has {self.object_names}')


# ---------------------------------------------------------------------------------------------
# Loading


def data_dirs(folder: str) -> list[Path]:
    """Where bare names of files in `folder` (scenarios, devices) are looked up: the installed
    share dir, then the source dir."""
    dirs = []
    try:
        from ament_index_python.packages import (PackageNotFoundError,
                                                 get_package_share_directory)
        try:
            dirs.append(Path(get_package_share_directory('tli_sim')) / folder)
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    dirs.append(Path(__file__).resolve().parents[1] / folder)
    return dirs


def available_files(folder: str) -> list[str]:
    """Names of every YAML file found in data_dirs(folder)."""
    names = set()
    for directory in data_dirs(folder):
        if directory.is_dir():
            names.update(p.stem for p in directory.glob('*.yaml'))
    return sorted(names)


def _is_file(path: Path) -> bool:
    """Path.is_file, False for a name the file system refuses (too long, a NUL byte)."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def shown(text: str, limit: int = 120) -> str:
    """A name as error messages show it: at most `limit` characters."""
    return text if len(text) <= limit else f'{text[:limit]}... ({len(text)} characters)'


def resolve_file(path_or_name: str | os.PathLike, folder: str, what: str) -> Path:
    """A path, or a bare name looked up in data_dirs(folder), -> an existing file path.

    what names the kind of file in error messages ('scenario', 'device scenario').
    """
    text = os.fspath(path_or_name)
    if not text:
        raise ScenarioError(f'empty {what} name')
    if '\x00' in text:
        raise ScenarioError(f'{shown(repr(text))}: a {what} name has no NUL character')
    is_path = (isinstance(path_or_name, os.PathLike) or os.sep in text or '/' in text
               or text.endswith(('.yaml', '.yml')))
    if is_path:
        path = Path(text).expanduser()
        if _is_file(path):
            return path
        if os.sep in text or '/' in text:
            raise ScenarioError(f'{shown(text)}: {what} file does not exist')
        text = path.stem  # 'name.yaml' that is not in the working directory: look the name up
    searched = data_dirs(folder)
    for directory in searched:
        candidate = directory / f'{text}.yaml'
        if _is_file(candidate):
            return candidate
    raise ScenarioError(f'{shown(text)}: no {what} of that name in '
                        f'{[str(d) for d in searched]}; available: {available_files(folder)}')


def read_text(path: Path) -> str:
    try:
        return path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ScenarioError(f'{path}: cannot read: {exc}') from exc


def scenario_dirs() -> list[Path]:
    """Where bare scenario names are looked up: the installed share dir, then the source dir."""
    return data_dirs('scenarios')


def available_scenarios() -> list[str]:
    """Names of every scenario file found in scenario_dirs()."""
    return available_files('scenarios')


def resolve_scenario(path_or_name: str | os.PathLike) -> Path:
    """Turn a path or a bare name (e.g. 'feature_adaptation') into an existing file path."""
    return resolve_file(path_or_name, 'scenarios', 'scenario')


def load_scenario(path_or_name: str | os.PathLike) -> Scenario:
    """Load and validate a scenario file (a path, or a bare name found by resolve_scenario)."""
    path = resolve_scenario(path_or_name)
    return parse_scenario(read_text(path), str(path))


def parse_scenario(text: str, source: str = '<string>') -> Scenario:
    """Validate YAML text; source names the file in error messages."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f'{source}: malformed YAML: {exc}') from exc
    return replace(_Reader(source).scenario(data), path=source)


class _Reader:
    """Typed, path-aware access to the parsed YAML; every problem becomes a ScenarioError."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, problem: str) -> ScenarioError:
        return ScenarioError(f'{self.source}: {path}: {problem}' if path
                             else f'{self.source}: {problem}')

    # -- primitives ---------------------------------------------------------------------------

    def mapping(self, value: Any, path: str, required: tuple[str, ...],
                optional: tuple[str, ...] = ()) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(path, f'expected a mapping, got {_kind(value)}')
        for key in value:
            if key not in required and key not in optional:
                raise self.fail(_join(path, str(key)),
                                f'unknown key; expected one of {sorted(required + optional)}')
        for key in required:
            if key not in value:
                raise self.fail(_join(path, key), 'missing required key')
        return value

    def number(self, value: Any, path: str, minimum: float | None = None,
               maximum: float | None = None, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f'expected a number, got {_kind(value)}')
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(path, f'expected a finite number, got {value}')
        if positive and x <= 0:
            raise self.fail(path, f'must be > 0, got {value}')
        if minimum is not None and x < minimum:
            raise self.fail(path, f'must be >= {minimum}, got {value}')
        if maximum is not None and x > maximum:
            raise self.fail(path, f'must be <= {maximum}, got {value}')
        return x

    def integer(self, value: Any, path: str, minimum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(path, f'expected an integer, got {_kind(value)}')
        if minimum is not None and value < minimum:
            raise self.fail(path, f'must be >= {minimum}, got {value}')
        return int(value)

    def boolean(self, value: Any, path: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, f'expected true or false, got {_kind(value)}')
        return value

    def string(self, value: Any, path: str, choices: tuple[str, ...] = ()) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(path, f'expected a non-empty string, got {_kind(value)}')
        if choices and value not in choices:
            raise self.fail(path, f'unknown value {value!r}; expected one of {list(choices)}')
        return value

    def vector(self, value: Any, path: str, size: int, **limits: Any) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(path, f'expected a list of {size} numbers, got {_kind(value)}')
        return tuple(self.number(v, f'{path}[{i}]', **limits) for i, v in enumerate(value))

    def range(self, value: Any, path: str, **limits: Any) -> Range:
        if not isinstance(value, list) or len(value) != 2:
            raise self.fail(path, f'expected [min, max], got {_kind(value)}')
        low = self.number(value[0], f'{path}[0]', **limits)
        high = self.number(value[1], f'{path}[1]', **limits)
        if low > high:
            raise self.fail(path, f'min {value[0]} > max {value[1]}')
        return (low, high)

    def names(self, value: Any, path: str, allow_empty: bool = False) -> tuple[str, ...]:
        if not isinstance(value, list):
            raise self.fail(path, f'expected a list of names, got {_kind(value)}')
        if not value and not allow_empty:
            raise self.fail(path, 'must not be empty')
        out = tuple(self.string(v, f'{path}[{i}]') for i, v in enumerate(value))
        duplicates = sorted({n for n in out if out.count(n) > 1})
        if duplicates:
            raise self.fail(path, f'duplicate names {duplicates}')
        return out

    # -- sections -----------------------------------------------------------------------------

    def scenario(self, data: Any) -> Scenario:
        if data is None:
            raise self.fail('', 'the file is empty')
        top = self.mapping(data, '', ('name', 'world', 'perception', 'objects', 'protocol',
                                      'evaluation'), ('description', 'seed'))
        description = top.get('description', '')
        if not isinstance(description, str):
            raise self.fail('description', f'expected a string, got {_kind(description)}')
        world = self.world(top['world'], 'world')
        perception = self.perception(top['perception'], 'perception')
        objects = self.objects(top['objects'], 'objects', world.scale)
        evaluation = self.evaluation(top['evaluation'], 'evaluation', perception, objects)
        return Scenario(
            name=self.string(top['name'], 'name'),
            description=description,
            seed=self.integer(top.get('seed', 0), 'seed', minimum=0),
            world=world, perception=perception, objects=objects,
            protocol=self.protocol(top['protocol'], 'protocol'),
            evaluation=evaluation)

    def world(self, value: Any, path: str) -> WorldSpec:
        m = self.mapping(value, path, ('camera', 'table', 'scale', 'arm', 'physics', 'noise'),
                         ('anomalies',))
        anomalies = m.get('anomalies')
        return WorldSpec(
            camera=self.camera(m['camera'], _join(path, 'camera')),
            table=self.box(m['table'], _join(path, 'table')),
            scale=self.box(m['scale'], _join(path, 'scale')),
            arm=self.arm(m['arm'], _join(path, 'arm')),
            physics=self.physics(m['physics'], _join(path, 'physics')),
            noise=self.noise(m['noise'], _join(path, 'noise')),
            anomalies=(NO_ANOMALIES if anomalies is None
                       else self.anomalies(anomalies, _join(path, 'anomalies'))))

    def camera(self, value: Any, path: str) -> CameraSpec:
        m = self.mapping(value, path, ('width', 'height', 'fov', 'eye', 'target', 'near', 'far'),
                         ('up',))
        near = self.number(m['near'], _join(path, 'near'), positive=True)
        far = self.number(m['far'], _join(path, 'far'), positive=True)
        if near >= far:
            raise self.fail(_join(path, 'near'), f'near {near} must be < far {far}')
        eye = self.vector(m['eye'], _join(path, 'eye'), 3)
        target = self.vector(m['target'], _join(path, 'target'), 3)
        up = self.vector(m.get('up', [0.0, 1.0, 0.0]), _join(path, 'up'), 3)
        view = [t - e for t, e in zip(target, eye)]
        if math.dist(eye, target) == 0.0:
            raise self.fail(_join(path, 'target'), 'must differ from eye')
        cross = (view[1] * up[2] - view[2] * up[1], view[2] * up[0] - view[0] * up[2],
                 view[0] * up[1] - view[1] * up[0])
        if math.hypot(*cross) < 1e-9:
            raise self.fail(_join(path, 'up'), 'must not be parallel to the viewing direction')
        return CameraSpec(
            width=self.integer(m['width'], _join(path, 'width'), minimum=8),
            height=self.integer(m['height'], _join(path, 'height'), minimum=8),
            fov=self.number(m['fov'], _join(path, 'fov'), positive=True, maximum=170.0),
            eye=eye, target=target, up=up, near=near, far=far)

    def box(self, value: Any, path: str) -> BoxSpec:
        m = self.mapping(value, path, ('half_extents', 'position'), ('rgb',))
        return BoxSpec(
            half_extents=self.vector(m['half_extents'], _join(path, 'half_extents'), 3,
                                     positive=True),
            position=self.vector(m['position'], _join(path, 'position'), 2),
            rgb=self.vector(m.get('rgb', [0.5, 0.5, 0.5]), _join(path, 'rgb'), 3,
                            minimum=0.0, maximum=1.0))

    def arm(self, value: Any, path: str) -> ArmSpec:
        m = self.mapping(value, path, ('urdf', 'base_position'), ('base_yaw', 'home_joints'))
        joints = m.get('home_joints', [])
        if not isinstance(joints, list):
            raise self.fail(_join(path, 'home_joints'), f'expected a list, got {_kind(joints)}')
        return ArmSpec(
            urdf=self.string(m['urdf'], _join(path, 'urdf')),
            base_position=self.vector(m['base_position'], _join(path, 'base_position'), 3),
            base_yaw=self.number(m.get('base_yaw', 0.0), _join(path, 'base_yaw')),
            home_joints=tuple(self.number(j, f'{_join(path, "home_joints")}[{i}]')
                              for i, j in enumerate(joints)))

    def physics(self, value: Any, path: str) -> PhysicsSpec:
        m = self.mapping(value, path, ('time_step', 'settle_steps'),
                         ('observe_steps', 'drop_height', 'gravity', 'lateral_friction',
                          'rolling_friction', 'spinning_friction'))
        return PhysicsSpec(
            time_step=self.number(m['time_step'], _join(path, 'time_step'), positive=True,
                                  maximum=0.1),
            settle_steps=self.integer(m['settle_steps'], _join(path, 'settle_steps'), minimum=1),
            observe_steps=self.integer(m.get('observe_steps', 12),
                                       _join(path, 'observe_steps'), minimum=1),
            drop_height=self.number(m.get('drop_height', 0.005), _join(path, 'drop_height'),
                                    minimum=0.0),
            gravity=self.number(m.get('gravity', 9.81), _join(path, 'gravity'), minimum=0.0),
            lateral_friction=self.number(m.get('lateral_friction', 1.0),
                                         _join(path, 'lateral_friction'), minimum=0.0),
            rolling_friction=self.number(m.get('rolling_friction', 0.002),
                                         _join(path, 'rolling_friction'), minimum=0.0),
            spinning_friction=self.number(m.get('spinning_friction', 0.002),
                                          _join(path, 'spinning_friction'), minimum=0.0))

    def noise(self, value: Any, path: str) -> NoiseSpec:
        m = self.mapping(value, path, ('depth_std', 'colour_std', 'force_std'))
        return NoiseSpec(
            depth_std=self.number(m['depth_std'], _join(path, 'depth_std'), minimum=0.0),
            colour_std=self.number(m['colour_std'], _join(path, 'colour_std'), minimum=0.0),
            force_std=self.number(m['force_std'], _join(path, 'force_std'), minimum=0.0))

    def anomalies(self, value: Any, path: str) -> AnomalySpec:
        m = self.mapping(value, path, ('probability',),
                         ('colour_gain', 'occlusion', 'partial_view', 'motion_blur'))
        if not {'colour_gain', 'occlusion', 'partial_view', 'motion_blur'} & set(m):
            raise self.fail(path, 'names no anomaly kind: give colour_gain, occlusion, '
                            'partial_view or motion_blur')

        def share(key: str) -> Range | None:
            return (self.range(m[key], _join(path, key), minimum=0.05, maximum=0.95)
                    if key in m else None)
        return AnomalySpec(
            probability=self.number(m['probability'], _join(path, 'probability'), minimum=0.0,
                                    maximum=1.0),
            colour_gain=(self.range(m['colour_gain'], _join(path, 'colour_gain'), minimum=0.0)
                         if 'colour_gain' in m else None),
            occlusion=share('occlusion'), partial_view=share('partial_view'),
            motion_blur=(self.range(m['motion_blur'], _join(path, 'motion_blur'), minimum=0.0,
                                    maximum=0.5) if 'motion_blur' in m else None))

    def perception(self, value: Any, path: str) -> PerceptionSpec:
        m = self.mapping(value, path, ('offered_features', 'initial_features'))
        offered = self.names(m['offered_features'], _join(path, 'offered_features'))
        initial = self.names(m['initial_features'], _join(path, 'initial_features'))
        unknown = [f for f in initial if f not in offered]
        if unknown:
            raise self.fail(_join(path, 'initial_features'),
                            f'{unknown} not in offered_features {list(offered)}')
        return PerceptionSpec(offered_features=offered, initial_features=initial)

    def objects(self, value: Any, path: str, scale: BoxSpec) -> tuple[ObjectSpec, ...]:
        if not isinstance(value, list):
            raise self.fail(path, f'expected a list of objects, got {_kind(value)}')
        if not value:
            raise self.fail(path, 'must list at least one object')
        objects = tuple(self.object(v, f'{path}[{i}]', scale) for i, v in enumerate(value))
        names = [o.name for o in objects]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise self.fail(path, f'duplicate object names {duplicates}')
        if all(o.appears_after > 0 for o in objects):
            raise self.fail(path, 'no object has appears_after 0: a random draw would have '
                            'nothing to present at the start of a session')
        # what is offered changes only where an object appears or disappears: after the start
        # (checked above), nothing can be missing but where one disappears
        for presented in sorted({o.disappears_after for o in objects
                                 if o.disappears_after >= 0}):
            if not any(o.offered(presented) for o in objects):
                raise self.fail(path, f'no object is offered once {presented} episodes were '
                                'presented (every one has disappeared or not appeared yet)')
        return objects

    def _disappears(self, m: Mapping[str, Any], path: str, appears: int) -> int:
        if 'disappears_after' not in m:
            return -1
        key = _join(path, 'disappears_after')
        value = self.integer(m['disappears_after'], key, minimum=1)
        if value <= appears:
            raise self.fail(key, f'must be greater than appears_after ({appears}): the object '
                            'would never be offered')
        return value

    def object(self, value: Any, path: str, scale: BoxSpec) -> ObjectSpec:
        m = self.mapping(value, path, ('name', 'category', 'shape', 'dimensions', 'mass',
                                       'colour', 'placement'),
                         ('orientations', 'texture', 'appears_after', 'disappears_after',
                          'weight', 'labelled', 'drift'))
        shape = self.string(m['shape'], _join(path, 'shape'), SHAPES)
        appears = self.integer(m.get('appears_after', 0), _join(path, 'appears_after'),
                               minimum=0)
        return ObjectSpec(
            name=self.string(m['name'], _join(path, 'name')),
            category=self.string(m['category'], _join(path, 'category')),
            shape=shape,
            dimensions=self.dimensions(m['dimensions'], _join(path, 'dimensions'), shape),
            orientations=self.orientations(m.get('orientations'), _join(path, 'orientations')),
            mass=self.range(m['mass'], _join(path, 'mass'), positive=True),
            colour=self.colour(m['colour'], _join(path, 'colour')),
            texture=self.texture(m.get('texture'), _join(path, 'texture')),
            placement=self.placement(m['placement'], _join(path, 'placement'), scale),
            appears_after=appears,
            disappears_after=self._disappears(m, path, appears),
            weight=self.number(m.get('weight', 1.0), _join(path, 'weight'), positive=True),
            labelled=self.boolean(m.get('labelled', True), _join(path, 'labelled')),
            drift=self.drift(m.get('drift'), _join(path, 'drift')))

    def drift(self, value: Any, path: str) -> DriftSpec:
        if value is None:
            return NO_DRIFT
        m = self.mapping(value, path, ('after',), ('until', 'colour', 'size'))
        after = self.integer(m['after'], _join(path, 'after'), minimum=0)
        until = -1
        if 'until' in m:
            until = self.integer(m['until'], _join(path, 'until'), minimum=1)
            if until <= after:
                raise self.fail(_join(path, 'until'), f'must be greater than after ({after}): '
                                'the object would never drift')
        colour = (self.vector(m['colour'], _join(path, 'colour'), 3, minimum=-0.1, maximum=0.1)
                  if 'colour' in m else (0.0, 0.0, 0.0))
        size = (self.number(m['size'], _join(path, 'size'), minimum=-0.05, maximum=0.05)
                if 'size' in m else 0.0)
        if not any(colour) and size == 0.0:
            raise self.fail(path, 'names no change: give colour (per episode) or size '
                            '(relative, per episode), not zero')
        return DriftSpec(after, until, colour, size)

    def dimensions(self, value: Any, path: str, shape: str) -> dict[str, Any]:
        keys = SHAPE_DIMENSIONS[shape]
        m = self.mapping(value, path, keys)
        out: dict[str, Any] = {}
        for key in keys:
            if key == 'half_extents':
                ranges = m[key]
                if not isinstance(ranges, list) or len(ranges) != 3:
                    raise self.fail(_join(path, key),
                                    f'expected three [min, max] ranges, got {_kind(ranges)}')
                out[key] = tuple(self.range(r, f'{_join(path, key)}[{i}]', positive=True)
                                 for i, r in enumerate(ranges))
            else:
                out[key] = self.range(m[key], _join(path, key), positive=True)
        return out

    def orientations(self, value: Any, path: str) -> tuple[OrientationSpec, ...]:
        if value is None:
            return (OrientationSpec('default', 1.0, (0.0, 0.0, 0.0)),)
        if not isinstance(value, list) or not value:
            raise self.fail(path, f'expected a non-empty list, got {_kind(value)}')
        out = []
        for i, item in enumerate(value):
            p = f'{path}[{i}]'
            m = self.mapping(item, p, ('name', 'probability'), ('rpy',))
            out.append(OrientationSpec(
                name=self.string(m['name'], _join(p, 'name')),
                probability=self.number(m['probability'], _join(p, 'probability'),
                                        positive=True, maximum=1.0),
                rpy=self.vector(m.get('rpy', [0.0, 0.0, 0.0]), _join(p, 'rpy'), 3)))
        total = sum(o.probability for o in out)
        if abs(total - 1.0) > 1e-6:
            raise self.fail(path, f'probabilities sum to {total:g}, expected 1')
        return tuple(out)

    def colour(self, value: Any, path: str) -> ColourSpec:
        m = self.mapping(value, path, ('rgb',), ('jitter',))
        return ColourSpec(
            rgb=self.vector(m['rgb'], _join(path, 'rgb'), 3, minimum=0.0, maximum=1.0),
            jitter=self.number(m.get('jitter', 0.0), _join(path, 'jitter'), minimum=0.0))

    def texture(self, value: Any, path: str) -> TextureSpec:
        if value is None:
            return TextureSpec('none', (0.0, 0.0), (1.0, 1.0))
        m = self.mapping(value, path, ('pattern',), ('contrast', 'frequency'))
        return TextureSpec(
            pattern=self.string(m['pattern'], _join(path, 'pattern'), PATTERNS),
            contrast=self.range(m.get('contrast', [0.0, 0.0]), _join(path, 'contrast'),
                                minimum=0.0, maximum=1.0),
            frequency=self.range(m.get('frequency', [1.0, 1.0]), _join(path, 'frequency'),
                                 minimum=1.0, maximum=32.0))

    def placement(self, value: Any, path: str, scale: BoxSpec) -> PlacementSpec:
        m = self.mapping(value, path, ('x', 'y'), ('yaw',))
        x = self.range(m['x'], _join(path, 'x'))
        y = self.range(m['y'], _join(path, 'y'))
        for axis, (low, high), half in (('x', x, scale.half_extents[0]),
                                        ('y', y, scale.half_extents[1])):
            if max(abs(low), abs(high)) > half:
                raise self.fail(_join(path, axis), f'[{low}, {high}] leaves the scale '
                                f'(half extent {half} m)')
        return PlacementSpec(x=x, y=y, yaw=self.range(m.get('yaw', [0.0, 0.0]),
                                                      _join(path, 'yaw')))

    def protocol(self, value: Any, path: str) -> ProtocolSpec:
        m = self.mapping(value, path, ('train_per_round', 'test_per_round', 'evidence_batch',
                                       'rounds'))
        return ProtocolSpec(**{k: self.integer(m[k], _join(path, k), minimum=1)
                               for k in ('train_per_round', 'test_per_round', 'evidence_batch',
                                         'rounds')})

    def evaluation(self, value: Any, path: str, perception: PerceptionSpec,
                   objects: tuple[ObjectSpec, ...]) -> EvaluationSpec:
        m = self.mapping(value, path, ('useful_features',), ('new_categories', 'distractors'))
        useful = self.names(m['useful_features'], _join(path, 'useful_features'),
                            allow_empty=True)
        unknown = [f for f in useful if f not in perception.offered_features]
        if unknown:
            raise self.fail(_join(path, 'useful_features'),
                            f'{unknown} not in perception.offered_features')
        new_path, distractor_path = _join(path, 'new_categories'), _join(path, 'distractors')
        new = self.names(m.get('new_categories', []), new_path, allow_empty=True)
        categories = sorted({o.category for o in objects})
        for i, category in enumerate(new):
            if category not in categories:
                raise self.fail(f'{new_path}[{i}]', f'unknown category {category!r}; the '
                                f'objects have {categories}')
            named = [o.name for o in objects if o.category == category and o.labelled]
            if named:
                raise self.fail(f'{new_path}[{i}]', f'category {category!r} is never named by '
                                f'the teacher, but objects {named} have labelled true')
        distractors = self.names(m.get('distractors', []), distractor_path, allow_empty=True)
        names = [o.name for o in objects]
        for i, name in enumerate(distractors):
            if name not in names:
                raise self.fail(f'{distractor_path}[{i}]', f'unknown object {name!r}; the '
                                f'objects are {names}')
            category = objects[names.index(name)].category
            if category in new:
                raise self.fail(f'{distractor_path}[{i}]', f'object {name!r} is noise, but its '
                                f'category {category!r} is listed in new_categories')
        return EvaluationSpec(useful_features=useful, new_categories=new,
                              distractors=distractors)


def _join(path: str, key: str) -> str:
    return f'{path}.{key}' if path else key


def _kind(value: Any) -> str:
    if value is None:
        return 'nothing'
    if isinstance(value, (list, dict)):
        return f'{type(value).__name__} {value!r}'[:80]
    return f'{type(value).__name__} {value!r}'
