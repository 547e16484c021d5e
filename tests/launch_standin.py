"""A stand-in for the part of the launch / launch_ros API our launch files use (the same
names and signatures), and `expand`, which walks a launch description as `ros2 launch` would:
arguments with their defaults or given values, OpaqueFunctions called, included files loaded,
namespaces pushed. `launch` and `launch_ros` are no wheels, so tests use this to run the
installed launch files (tests/bringup/test_launch_files.py, tests/graph/test_robot_flow.py).
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import pathlib
import sys
import types

from ament_index_python.packages import get_package_share_directory

LAUNCH = pathlib.Path(get_package_share_directory('tli_bringup')) / 'launch'


# --- a stand-in for the launch API the files use ----------------------------------------------

@dataclasses.dataclass
class LaunchConfiguration:
    name: str

    def perform(self, context) -> str:
        return context.launch_configurations[self.name]


@dataclasses.dataclass
class DeclareLaunchArgument:
    name: str
    default_value: str = ''
    description: str = ''


@dataclasses.dataclass
class OpaqueFunction:
    function: object


@dataclasses.dataclass
class GroupAction:
    actions: list


@dataclasses.dataclass
class PushRosNamespace:
    namespace: str


@dataclasses.dataclass
class PythonLaunchDescriptionSource:
    path: str


@dataclasses.dataclass
class IncludeLaunchDescription:
    source: PythonLaunchDescriptionSource
    launch_arguments: object = ()


class LaunchDescription:
    def __init__(self, entities=()):
        self.entities = list(entities)


class Node:
    def __init__(self, *, package, executable, name=None, namespace=None, parameters=(),
                 remappings=(), arguments=(), output='log', **rest):
        assert not rest, f'Node() got unknown arguments {sorted(rest)}'
        self.package, self.executable, self.name = package, executable, name
        self.parameters, self.remappings = list(parameters), list(remappings)
        self.namespace = namespace


@contextlib.contextmanager
def fake_launch():
    modules = {
        'launch': {'LaunchDescription': LaunchDescription},
        'launch.actions': {'DeclareLaunchArgument': DeclareLaunchArgument,
                           'OpaqueFunction': OpaqueFunction, 'GroupAction': GroupAction,
                           'IncludeLaunchDescription': IncludeLaunchDescription},
        'launch.substitutions': {'LaunchConfiguration': LaunchConfiguration},
        'launch.launch_description_sources': {
            'PythonLaunchDescriptionSource': PythonLaunchDescriptionSource},
        'launch_ros': {}, 'launch_ros.actions': {'Node': Node,
                                                 'PushRosNamespace': PushRosNamespace},
    }
    saved = {name: sys.modules.get(name) for name in modules}
    for name, content in modules.items():
        module = types.ModuleType(name)
        module.__dict__.update(content)
        sys.modules[name] = module
    try:
        yield
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


def load(path: pathlib.Path):
    spec = importlib.util.spec_from_file_location(f'launch_file_{path.stem}', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def expand(description, given: dict[str, str], namespace: str = '') -> list[tuple[str, Node]]:
    """(namespace, Node) of everything the description starts."""
    context = types.SimpleNamespace(launch_configurations={})
    declared = [e for e in description.entities if isinstance(e, DeclareLaunchArgument)]
    unknown = set(given) - {d.name for d in declared}
    assert not unknown, f'arguments {unknown} are not declared'
    for d in declared:
        context.launch_configurations[d.name] = given.get(d.name, d.default_value)
    out: list[tuple[str, Node]] = []

    def walk(entities, ns):
        for entity in entities:
            if isinstance(entity, OpaqueFunction):
                walk(entity.function(context), ns)
            elif isinstance(entity, GroupAction):
                inner = ns
                for action in entity.actions:
                    if isinstance(action, PushRosNamespace):
                        inner = '/'.join(p for p in (inner, action.namespace.strip('/')) if p)
                walk([a for a in entity.actions if not isinstance(a, PushRosNamespace)], inner)
            elif isinstance(entity, IncludeLaunchDescription):
                arguments = {k: v.perform(context) if isinstance(v, LaunchConfiguration) else v
                             for k, v in entity.launch_arguments}
                out.extend(expand(load(pathlib.Path(entity.source.path)), arguments, ns))
            elif isinstance(entity, Node):
                out.append((ns, entity))
            elif not isinstance(entity, DeclareLaunchArgument):
                raise AssertionError(f'unexpected launch entity {entity!r}')

    walk(description.entities, namespace)
    return out
