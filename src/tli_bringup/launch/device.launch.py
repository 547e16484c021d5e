"""The device graph (experiment 3's washing machine by default): tli.launch.py with a device
scenario, the same arguments.

    ros2 launch tli_bringup device.launch.py
    ros2 launch tli_bringup device.launch.py scenario:=washing_machine_shared namespace:=robot1
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration

PASSED = ('seed', 'strategy', 'namespace', 'bag', 'params_file')


def generate_launch_description():
    graph = os.path.join(get_package_share_directory('tli_bringup'), 'launch', 'tli.launch.py')
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='washing_machine',
                              description='device scenario name (share/tli_sim/devices) or file'),
        *(DeclareLaunchArgument(name, default_value=default, description='see tli.launch.py')
          for name, default in (('seed', '0'), ('strategy', 'proposed'), ('namespace', ''),
                                ('bag', ''), ('params_file', ''))),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(graph),
            launch_arguments={name: LaunchConfiguration(name)
                              for name in ('scenario',) + PASSED}.items()),
    ])
