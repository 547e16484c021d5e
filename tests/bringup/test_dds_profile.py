"""The shipped Fast DDS profiles: they load, and large frames pass between two processes with
them (the multi-host one over shared memory cut into pieces under the MTU); and which transport
a TLI process gives itself."""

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


def _profile(package: str, name: str) -> pathlib.Path:
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory(package)) / 'dds' / f'{name}.xml'


@pytest.mark.parametrize('package, name', [('tli_common', 'fastdds_large_frames'),
                                           ('tli_bringup', 'fastdds_multi_host')])
def test_the_profile_is_installed_and_carries_a_vga_image(package, name):
    profile = _profile(package, name)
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


def test_a_tli_process_takes_the_large_frames_profile_unless_the_user_chose_one(tmp_path):
    from tli_common import dds
    ours = str(_profile('tli_common', 'fastdds_large_frames'))
    env = {'ROS_DOMAIN_ID': '7'}
    line = dds.use_large_frames(env, cwd=tmp_path)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == ours
    assert line == f'transport: Fast DDS, 32 MB shared-memory segment ({ours})'
    # a child of a TLI process inherits it: still ours, said as ours
    assert dds.use_large_frames(dict(env), cwd=tmp_path) == line
    for own in ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/my.xml'},
                {'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/my.xml'},
                {'FASTDDS_BUILTIN_TRANSPORTS': 'LARGE_DATA'},
                {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}):
        env = dict(own)
        assert dds.use_large_frames(env, cwd=tmp_path).startswith('transport: yours (')
        assert env == own                                  # left as the user set it
    (tmp_path / 'DEFAULT_FASTRTPS_PROFILES.xml').write_text('<profiles/>')
    env = {}
    assert 'DEFAULT_FASTRTPS_PROFILES.xml' in dds.use_large_frames(env, cwd=tmp_path)
    assert env == {}
