"""What the launch files in share/tli_bringup/launch share (only they import this module, so
that `launch` / `launch_ros` are needed only where `ros2 launch` runs)."""

from __future__ import annotations

from collections.abc import Callable, Sequence


def description(arguments: Sequence[tuple[str, str, str]], nodes: Callable):
    """A launch description: each (name, default, text) declared, then `nodes(context)`."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, default, text in arguments),
        OpaqueFunction(function=nodes),
    ])


def values(context, arguments: Sequence[tuple[str, str, str]]) -> dict[str, str]:
    """Every declared argument's value in this launch."""
    from launch.substitutions import LaunchConfiguration

    return {name: LaunchConfiguration(name).perform(context) for name, _, _ in arguments}


def in_namespace(namespace: str, nodes: list) -> list:
    """The nodes as one group, pushed into `namespace` ('' : where the launch runs)."""
    from launch.actions import GroupAction
    from launch_ros.actions import PushRosNamespace

    namespace = namespace.strip('/')
    return [GroupAction([PushRosNamespace(namespace), *nodes]) if namespace else
            GroupAction(nodes)]


def true(text: str) -> bool:
    return text.strip().lower() in ('1', 'true', 'yes', 'on')
