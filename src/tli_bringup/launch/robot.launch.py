"""TLI on your robot: perception, memory, learning, recognition and thinking, no simulator.

    ros2 launch tli_bringup robot.launch.py namespace:=robot1 \
        color_topic:=/camera/camera/color/image_raw \
        depth_topic:=/camera/camera/aligned_depth_to_color/image_raw \
        camera_info_topic:=/camera/camera/color/camera_info \
        initial_features:="[shape, size]" episode_source:=service
    ros2 service call /robot1/tli/perception/capture std_srvs/srv/Trigger    # one episode
    ros2 action send_goal /robot1/tli/thinking/adapt tli_msgs/action/Adapt "{max_cycles: 4}"

Your camera driver publishes colour (rgb8 / bgr8), depth (32FC1 in m or 16UC1 in mm, registered
to the colour image) and the colour camera's info; a scale (geometry_msgs/WrenchStamped, force z
in N) is optional (``scale_topic``; without it the weight feature is left out). Labels come on
``tli/feedback/label`` (tli_msgs/LabelFeedback) from whoever teaches the robot.
"""

from launch_ros.actions import Node

from tli_bringup.launching import description, in_namespace, true, values

ARGUMENTS = (
    ('namespace', '', 'namespace of every node, e.g. robot1'),
    ('color_topic', 'camera/color/image_raw', 'your colour image topic'),
    ('depth_topic', 'camera/depth/image_raw', 'your depth image topic (registered to colour)'),
    ('camera_info_topic', 'camera/color/camera_info', 'your colour camera info topic'),
    ('scale_topic', '', 'your scale (WrenchStamped) topic; empty: no scale'),
    ('episode_source', 'service', 'which frame sets become episodes: service (a capture call '
                                  'each), steady (once the scene is still), topic, every'),
    ('sync_slop', '0.01', 'largest stamp difference of colour, depth and info in a set [s]'),
    ('sensor_qos', 'best_effort', 'best_effort (matches any camera) or reliable'),
    ('features', '[shape, size, colour, texture, position, weight]',
     'candidate features perception computes'),
    ('initial_features', '[shape, size]', 'X_0: the inputs thinking starts from'),
    ('strategy', 'proposed', 'thinking strategy'),
    ('evidence_batch', '0', 'episodes thinking asks a world service for per plan (0: none, it '
                            'learns from the episodes memory holds: a robot has no simulator)'),
    ('holdout_batch', '0', 'fresh episodes from a world service to verify on (0: repeated '
                           'splits of what memory holds)'),
    ('seed', '0', 'seed of learning and thinking'),
    ('store', '', "memory's journal file (empty: K_t in RAM only)"),
    ('state_file', '', "thinking's O_t and Phi_t file (empty: not kept)"),
    ('use_sim_time', 'false', 'follow /clock (replaying a bag with --clock)'),
    ('params_file', '', 'a parameters file for every node, applied last (optional)'),
)


def _nodes(context, *args, **kwargs):
    import yaml

    value = values(context, ARGUMENTS)
    sim_time = true(value['use_sim_time'])
    features = [str(f) for f in yaml.safe_load(value['features']) or []]
    initial = [str(f) for f in yaml.safe_load(value['initial_features']) or []]
    scale = value['scale_topic']
    extra = [value['params_file']] if value['params_file'] else []
    common = {'use_sim_time': sim_time}
    perception = {'features': features, 'use_scale': bool(scale),
                  'episode_source': value['episode_source'],
                  'sync_slop': float(value['sync_slop']), 'sensor_qos': value['sensor_qos'],
                  **common}
    camera = [('camera/color/image_raw', value['color_topic']),
              ('camera/depth/image_raw', value['depth_topic']),
              ('camera/color/camera_info', value['camera_info_topic'])]
    if scale:
        camera.append(('scale/wrench', scale))
    memory = dict(common, **({'store': value['store']} if value['store'] else {}))
    thinking = {'strategy': value['strategy'], 'seed': int(value['seed']), **common,
                'evidence_batch': int(value['evidence_batch']),
                'holdout_batch': int(value['holdout_batch']),
                **({'initial_features': initial} if initial else {}),
                **({'state_file': value['state_file']} if value['state_file'] else {})}
    nodes = [
        Node(package='tli_perception', executable='perception_node', name='perception_node',
             output='screen', parameters=[perception, *extra], remappings=camera),
        Node(package='tli_memory', executable='memory_node', name='memory_node',
             output='screen', parameters=[memory, *extra]),
        Node(package='tli_learning', executable='learning_node', name='learning_node',
             output='screen', parameters=[{'seed': int(value['seed']), **common}, *extra]),
        Node(package='tli_learning', executable='recognition_node', name='recognition_node',
             output='screen', parameters=[dict(common), *extra]),
        Node(package='tli_thinking', executable='thinking_node', name='thinking_node',
             output='screen', parameters=[thinking, *extra]),
    ]
    return in_namespace(value['namespace'], nodes)


def generate_launch_description():
    return description(ARGUMENTS, _nodes)
