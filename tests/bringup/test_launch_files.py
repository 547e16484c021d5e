"""The installed launch files and parameter files, as far as this machine can check them.

`launch` / `launch_ros` are no wheels here, so each launch file is executed against a stand-in of
the part of their API it uses (the same names and signatures), and its description is expanded
as `ros2 launch` would: arguments with their defaults or given values, OpaqueFunctions called,
included files loaded, namespaces pushed. Every node it starts must be an installed executable
(lib/<package>/<executable>, what `ros2 run` finds) and every parameter it sets one the node
declares. Each node's parameters file must parse as a ROS parameters file (rcl reads it for a
node in a namespace) and name only declared parameters, and must be what the nodes declare now.
"""

from __future__ import annotations

import pathlib

from ament_index_python.packages import get_package_share_directory
from launch_standin import expand, fake_launch as standin, LAUNCH, load, Node
import pytest
import rclpy
from rclpy.context import Context
import yaml

from tli_bringup import params as node_params
from tli_bringup.graph import executable, node_classes



@pytest.fixture(scope='module')
def fake_launch():
    with standin():
        yield


@pytest.fixture(scope='module')
def declared():
    cache: dict[str, dict] = {}

    def of(name: str) -> dict:
        if name not in cache:
            cache[name] = node_params.declared(name)
        return cache[name]
    return of


def check_nodes(nodes: list[tuple[str, Node]], declared) -> None:
    assert nodes
    names = [(ns, n.name) for ns, n in nodes]
    assert len(set(names)) == len(names), f'two nodes with one name: {names}'
    for _, node in nodes:
        assert executable(node.package, node.executable).exists()
        assert node.name in node_classes(), node.name
        allowed = set(declared(node.name)) | {'use_sim_time'}
        for entry in node.parameters:
            if isinstance(entry, dict):
                assert set(entry) <= allowed, (node.name, set(entry) - allowed)
                assert all(v != [] for v in entry.values()), 'an empty list has no ROS type'
            else:
                assert pathlib.Path(entry).is_file(), entry


@pytest.mark.parametrize('given, expected', [
    ({}, {'memory_node', 'learning_node', 'recognition_node', 'thinking_node',
          'perception_node', 'sim_node'}),
    ({'scenario': 'output_adaptation', 'namespace': 'robot1', 'bag': '/tmp/never_made',
      'seed': '4'}, {'recorder_node', 'sim_node', 'perception_node', 'thinking_node'}),
    ({'live_port': '8765'}, {'live_view', 'thinking_node'}),
])
def test_the_graph_launch_file(fake_launch, declared, given, expected):
    nodes = expand(load(LAUNCH / 'tli.launch.py'), given)
    check_nodes(nodes, declared)
    assert expected <= {n.name for _, n in nodes}
    assert ('live_view' in {n.name for _, n in nodes}) == ('live_port' in given)
    assert {ns for ns, _ in nodes} == {given.get('namespace', '')}
    thinking = next(n for _, n in nodes if n.name == 'thinking_node')
    assert thinking.parameters[0]['seed'] == int(given.get('seed', 0))
    if given.get('namespace'):   # the simulated clock moves with the namespace
        assert all(('/clock', '/robot1/clock') in n.remappings for _, n in nodes)


def test_the_device_launch_file_includes_the_graph_with_a_device(fake_launch, declared):
    nodes = expand(load(LAUNCH / 'device.launch.py'), {'namespace': 'lab'})
    check_nodes(nodes, declared)
    assert {n.name for _, n in nodes} == {'memory_node', 'learning_node', 'thinking_node',
                                          'display_node', 'device_sim_node'}
    assert {ns for ns, _ in nodes} == {'lab'}


def test_the_robot_launch_file_starts_no_simulator(fake_launch, declared, tmp_path):
    user = tmp_path / 'mine.yaml'
    user.write_text('/**/thinking_node:\n  ros__parameters:\n    seed: 5\n')
    nodes = expand(load(LAUNCH / 'robot.launch.py'),
                   {'namespace': 'robot1', 'color_topic': '/cam/color/image_raw',
                    'scale_topic': '/scale/wrench', 'params_file': str(user),
                    'initial_features': '[shape, colour]'})
    check_nodes(nodes, declared)
    assert {n.name for _, n in nodes} == {'perception_node', 'memory_node', 'learning_node',
                                          'recognition_node', 'thinking_node'}
    perception = next(n for _, n in nodes if n.name == 'perception_node')
    assert ('camera/color/image_raw', '/cam/color/image_raw') in perception.remappings
    assert perception.parameters[0]['use_scale'] is True
    assert perception.parameters[0]['episode_source'] == 'service'
    thinking = next(n for _, n in nodes if n.name == 'thinking_node')
    assert thinking.parameters[0]['initial_features'] == ['shape', 'colour']
    assert all(n.parameters[-1] == str(user) for _, n in nodes)


# --- the parameters files ------------------------------------------------------------------------

def _flat(values: dict, prefix: str = '') -> dict:
    """A parameters file's mapping with its groups (verify: {repeats: 5}) as ROS names
    (verify.repeats)."""
    out = {}
    for key, value in values.items():
        if isinstance(value, dict):
            out.update(_flat(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


@pytest.mark.parametrize('package, name', [(p, n) for p, _, n in node_params.NODES])
def test_each_nodes_parameters_file_is_read_by_rcl_in_a_namespace(package, name, declared):
    path = pathlib.Path(get_package_share_directory(package)) / 'config' / f'{name}.yaml'
    content = yaml.safe_load(path.read_text())
    assert list(content) == [f'/**/{name}']
    values = _flat(content[f'/**/{name}']['ros__parameters'])
    assert values and set(values) <= set(declared(name))
    if name == 'recorder_node':
        return    # it opens a bag at once; its two parameters are checked above
    # the live view serves at once: on a free port, given after the file (it wins)
    free = ['-p', 'port:=0'] if name == 'live_view' else []
    context = Context()
    rclpy.init(context=context, args=['--ros-args', '-r', '__ns:=/robot9',
                                      '--params-file', str(path), *free])
    node = None
    try:
        node = node_classes()[name](context=context)
        assert node.get_namespace() == '/robot9'
        for key, value in values.items():
            if free and key == 'port':
                assert node.get_parameter(key).value == 0 and value == 8765
                continue
            assert node.get_parameter(key).value == value or (
                isinstance(value, list) and list(node.get_parameter(key).value) == value), key
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_the_parameters_files_are_what_the_nodes_declare():
    assert node_params.main(['--check']) == 0


SOURCES = pathlib.Path(__file__).resolve().parents[2] / 'src'


@pytest.mark.parametrize('manifest', sorted(SOURCES.glob('*/package.xml')),
                         ids=lambda p: p.parent.name)
def test_every_package_is_a_ros_package(manifest):
    """colcon builds a package whose package.xml does not parse as a plain Python package: it
    installs no ament index hook and `ros2 pkg list` / `ros2 run` do not see it."""
    from catkin_pkg.package import parse_package
    package = parse_package(str(manifest))
    assert package.name == manifest.parent.name
    assert package.get_build_type() in ('ament_python', 'ament_cmake')


def test_ros2_pkg_list_shows_every_package():
    """What `ros2 pkg list` reads: the packages of the ament index on AMENT_PREFIX_PATH."""
    from ament_index_python.packages import get_packages_with_prefixes
    installed = get_packages_with_prefixes()
    assert {p.parent.name for p in SOURCES.glob('*/package.xml')} <= set(installed)
