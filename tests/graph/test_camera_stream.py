"""A user's camera beside perception_node, each in its own process, as on a robot.

The camera is scripts/camera_stream.py run from a plain environment (no TLI variable; the
shell's ROS domain), publishing 640x480 rgb8 + 32FC1 depth + camera info with the sensor-data
QoS under /robot1/camera; perception_node is the installed executable, as `ros2 run
tli_perception perception_node --ros-args -r __ns:=/robot1` starts it. With the one line
docs/cameras.md adds to a driver's launch, every frame set the camera published (its own list
of stamps) becomes an observation; without it, Fast DDS's default segment loses most sets and
perception says in one warning which setting the camera needs.
"""

import os
import pathlib
import signal
import subprocess
import sys

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from tli_bringup.graph import executable
from tli_common import qos, topics
from tli_common.dds import profile_path, USER_SETTINGS
from tli_msgs.msg import Observation

ROOT = pathlib.Path(__file__).resolve().parents[2]
CAMERA = ROOT / 'scripts' / 'camera_stream.py'
RATE, SECONDS = 10.0, 4.0       # 40 sets: a rate this machine keeps beside the other tests


FAST_DDS_ONLY = pytest.mark.skipif(
    os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp',
    reason="the camera-side setting is Fast DDS's")


def plain_environment() -> dict[str, str]:
    return {k: v for k, v in os.environ.items()
            if k not in USER_SETTINGS and not k.startswith('TLI_')}


def run(tmp_path, camera_env):
    """Stream from the camera to perception; (stamps published, episode ids observed,
    perception's log)."""
    log_path = tmp_path / 'perception.log'
    stamps = tmp_path / 'stamps.txt'
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('camera_test_listener', namespace='/robot1', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    observed = []
    node.create_subscription(Observation, topics.OBSERVATIONS,
                             lambda m: observed.append(m.episode_id), qos.EVENT_QOS)
    with open(log_path, 'w') as log:
        perception = subprocess.Popen(
            [str(executable('tli_perception', 'perception_node')), '--ros-args',
             '-r', '__ns:=/robot1', '-p', 'episode_source:=every', '-p', 'use_scale:=false',
             '-p', 'max_lag:=0.0', '-p', 'report_period:=1.0'],
            env=plain_environment(), stdout=log,
            stderr=subprocess.STDOUT)
    try:
        deadline_ok = _spin_until(executor, lambda: node.count_publishers(
            topics.OBSERVATIONS) > 0 and node.count_subscribers(
            '/robot1/' + topics.COLOR_IMAGE) > 0, 60.0)
        assert deadline_ok, log_path.read_text()
        _spin_until(executor, lambda: False, 1.0)
        camera = subprocess.run(
            [sys.executable, str(CAMERA), '--namespace', 'robot1', '--size', '640x480',
             '--rate', str(RATE), '--seconds', str(SECONDS), '--stamps', str(stamps),
             '--wait-for-subscribers', '1'],
            env=camera_env, capture_output=True, text=True, timeout=120)
        assert camera.returncode == 0, camera.stderr
        published = [int(v) for v in stamps.read_text().split()]
        _spin_until(executor, lambda: len(observed) >= len(published), 30.0)
        _spin_until(executor, lambda: False, 1.5)    # a report period
    finally:
        perception.send_signal(signal.SIGINT)
        perception.wait(30)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return published, observed, log_path.read_text()


def _spin_until(executor, condition, timeout):
    import time
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.05)
    return condition()


@FAST_DDS_ONLY
def test_with_the_docs_line_no_frame_set_is_lost(tmp_path):
    camera_env = dict(plain_environment(), FASTRTPS_DEFAULT_PROFILES_FILE=str(profile_path()))
    published, observed, log = run(tmp_path, camera_env)
    assert len(published) == int(RATE * SECONDS)
    missing = sorted(set(published) - {int(e.removeprefix('stamp-')) for e in observed})
    assert not missing, f'{len(missing)} of {len(published)} sets never observed:\n{log}'
    assert len(observed) == len(published)
    assert 'lost before perception' not in log and 'lost on the way' not in log, log
    assert 'transport: Fast DDS, 32 MB shared-memory segment' in log, log


@FAST_DDS_ONLY
def test_a_camera_on_fast_dds_defaults_loses_sets_and_perception_names_the_setting(tmp_path):
    published, observed, log = run(tmp_path, plain_environment())
    assert len(observed) < len(published)
    hints = [line for line in log.splitlines() if 'lost on the way to perception' in line]
    assert len(hints) == 1, log
    assert f'FASTRTPS_DEFAULT_PROFILES_FILE={profile_path()}' in hints[0]
    assert 'frame set(s) lost before perception' in log, log
