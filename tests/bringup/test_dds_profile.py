"""The shipped Fast DDS profiles: they load, and large frames pass between two processes with
them (the multi-host one over shared memory cut into pieces under the MTU)."""

import os
import pathlib
import subprocess
import sys
import textwrap

import pytest

PUBLISHER = textwrap.dedent("""
    import time, rclpy
    from sensor_msgs.msg import Image
    from tli_common.qos import SENSOR_QOS
    rclpy.init()
    node = rclpy.create_node('dds_profile_publisher')
    pub = node.create_publisher(Image, '/dds_profile_test/image', SENSOR_QOS)
    frame = Image(width=640, height=480, encoding='rgb8', step=1920, data=bytes(640 * 480 * 3))
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        pub.publish(frame)
        rclpy.spin_once(node, timeout_sec=0.05)
""")

SUBSCRIBER = textwrap.dedent("""
    import time, rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image
    rclpy.init()
    node = rclpy.create_node('dds_profile_subscriber')
    sizes = []
    node.create_subscription(Image, '/dds_profile_test/image', lambda m: sizes.append(len(m.data)),
                             qos_profile_sensor_data)
    deadline = time.monotonic() + 15.0
    while len(sizes) < 5 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(len(sizes), sizes[-1] if sizes else 0)
""")


def _profile(name: str) -> pathlib.Path:
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory('tli_bringup')) / 'dds' / f'{name}.xml'


@pytest.mark.parametrize('name', ['fastdds_local_large_frames', 'fastdds_multi_host'])
def test_the_profile_is_installed_and_carries_a_vga_image(name):
    profile = _profile(name)
    assert profile.is_file(), profile
    if os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        pytest.skip('the profile is for Fast DDS')
    env = dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
    publisher = subprocess.Popen([sys.executable, '-c', PUBLISHER], env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        done = subprocess.run([sys.executable, '-c', SUBSCRIBER], env=env, capture_output=True,
                              text=True, timeout=60)
    finally:
        publisher.kill()
        _, publisher_err = publisher.communicate(timeout=30)
    # Fast DDS reports a profile it cannot parse or use on stderr (and falls back)
    for err in (done.stderr, publisher_err):
        assert 'XMLPARSER' not in err and 'Error' not in err, err
    count, size = (int(v) for v in done.stdout.split())
    assert count >= 5 and size == 640 * 480 * 3, done.stdout
