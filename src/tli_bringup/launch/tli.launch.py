"""The whole TLI graph for a scenario, optionally in a namespace (what `tli_graph` starts).

    ros2 launch tli_bringup tli.launch.py scenario:=feature_adaptation seed:=3 namespace:=robot1
    ros2 launch tli_bringup tli.launch.py scenario:=washing_machine          # a device world
    ros2 launch tli_bringup tli.launch.py bag:=/tmp/tli_bag record_sensors:=true
    ros2 launch tli_bringup tli.launch.py live_port:=8765          # watch it in Foxglove

The scenario is read only to configure the world and perception, exactly as `tli_graph` does
(`tli_bringup.graph_config.node_parameters`: one implementation); the nodes never read it.
``params_file`` (optional) is given to every node after those parameters, so its values win.
"""

from launch_ros.actions import Node

from tli_bringup.launching import description, in_namespace, true, values

ARGUMENTS = (
    ('scenario', 'feature_adaptation', 'scenario name (share/tli_sim) or file'),
    ('seed', '0', 'seed of every node'),
    ('strategy', 'proposed', 'thinking strategy: proposed, no_improvement, memory_only, fixed, '
                             'random (device worlds: also rl)'),
    ('namespace', '', 'namespace of every node, e.g. robot1 (its /clock moves with it)'),
    ('bag', '', 'record the events to this new bag directory (empty: no recorder)'),
    ('record_sensors', 'false', 'the recorder also records the camera and the scale'),
    ('live_port', '-1', 'serve the run to Foxglove (live_view) on this port (-1: no live view)'),
    ('autonomous', 'false', 'thinking starts cycles by itself as labelled evidence arrives'),
    ('params_file', '', 'a parameters file for every node, applied last (optional)'),
)


def _nodes(context, *args, **kwargs):
    from tli_bringup.graph_config import ALL_NODES, GraphConfig, node_parameters, node_remaps

    value = values(context, ARGUMENTS)
    config = GraphConfig(scenario=value['scenario'], seed=int(value['seed']),
                         strategy=value['strategy'], bag=value['bag'],
                         record_sensors=true(value['record_sensors']),
                         thinking_overrides={'autonomous': true(value['autonomous'])},
                         live_port=int(value['live_port']))
    params = node_parameters(config)
    remaps = node_remaps(config)
    namespace = value['namespace'].strip('/')
    clock = [('/clock', f'/{namespace}/clock')] if namespace else []
    extra = [value['params_file']] if value['params_file'] else []
    nodes = []
    for package, executable, name in ALL_NODES:
        if name not in params:
            continue
        given = {k: v for k, v in params[name].items() if v != []}   # [] has no ROS type
        nodes.append(Node(package=package, executable=executable, name=name, output='screen',
                          parameters=[given, *extra],
                          remappings=clock + list(remaps.get(name, {}).items())))
    return in_namespace(namespace, nodes)


def generate_launch_description():
    return description(ARGUMENTS, _nodes)
