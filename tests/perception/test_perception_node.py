"""perception_node over real rclpy, and its message -> core conversion."""

import time

from geometry_msgs.msg import PolygonStamped, WrenchStamped
import numpy as np
from perception_scenes import Box, render
import pytest
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from tli_common import qos, topics
from tli_common.conversions import ns_to_stamp, stamp_to_ns
from tli_msgs.msg import Episode, Observation

from tli_perception.features import COMPONENTS, FEATURE_NAMES, PerceptionError, UNITS
from tli_perception.perception_node import (
    depth_from_msg, intrinsics_from_msg, PerceptionNode, rgb_from_msg)

FRAME = 'camera_color_optical_frame'
SCENE = render([Box(0.01, 0.0, 0.10, 0.05, 0.04, (0.8, 0.1, 0.1))], 160, 120)


def header(stamp_ns: int) -> Header:
    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=FRAME)


def rgb_msg(rgb: np.ndarray, stamp_ns: int = 0, encoding: str = 'rgb8') -> Image:
    data = rgb[:, :, ::-1] if encoding == 'bgr8' else rgb
    h, w = rgb.shape[:2]
    return Image(header=header(stamp_ns), height=h, width=w, encoding=encoding, step=w * 3,
                 data=np.ascontiguousarray(data, dtype=np.uint8).tobytes())


def depth_msg(depth: np.ndarray, stamp_ns: int = 0, encoding: str = '32FC1') -> Image:
    h, w = depth.shape
    if encoding == '16UC1':
        array = np.nan_to_num(depth * 1000.0).round().astype('<u2')
    else:
        array = depth.astype('<f4')
    return Image(header=header(stamp_ns), height=h, width=w, encoding=encoding,
                 step=w * array.itemsize, data=array.tobytes())


def info_msg(intr, width: int, height: int, stamp_ns: int = 0) -> CameraInfo:
    return CameraInfo(header=header(stamp_ns), width=width, height=height,
                      k=[intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0])


# Conversion, no ROS graph needed.

def test_rgb_from_msg_handles_bgr_and_row_padding():
    rgb = SCENE.rgb
    np.testing.assert_array_equal(rgb_from_msg(rgb_msg(rgb, encoding='bgr8')), rgb)
    h, w = rgb.shape[:2]
    padded = np.zeros((h, w * 3 + 4), dtype=np.uint8)
    padded[:, :w * 3] = rgb.reshape(h, -1)
    msg = Image(height=h, width=w, encoding='rgb8', step=w * 3 + 4, data=padded.tobytes())
    np.testing.assert_array_equal(rgb_from_msg(msg), rgb)


def test_depth_from_msg_converts_millimetres_and_marks_zero_missing():
    depth = SCENE.depth.copy()
    depth[0, 0] = np.nan
    metres = depth_from_msg(depth_msg(depth, encoding='16UC1'))
    assert np.isnan(metres[0, 0])
    np.testing.assert_allclose(metres[1:], SCENE.depth[1:], atol=0.0006)
    np.testing.assert_allclose(depth_from_msg(depth_msg(SCENE.depth)), SCENE.depth)


def test_depth_from_msg_honours_big_endian():
    array = SCENE.depth.astype('>f4')
    h, w = array.shape
    msg = Image(height=h, width=w, encoding='32FC1', is_bigendian=1, step=w * 4,
                data=array.tobytes())
    np.testing.assert_allclose(depth_from_msg(msg), SCENE.depth)


@pytest.mark.parametrize('make, message', [
    (lambda: rgb_from_msg(rgb_msg(SCENE.rgb, encoding='mono8')), 'not supported'),
    (lambda: depth_from_msg(Image(height=2, width=2, encoding='8UC1', step=2, data=bytes(4))),
     'not supported'),
    (lambda: rgb_from_msg(Image(height=2, width=2, encoding='rgb8', step=6, data=bytes(6))),
     'bytes'),
    (lambda: rgb_from_msg(Image(height=2, width=2, encoding='rgb8', step=3, data=bytes(12))),
     'step'),
    (lambda: rgb_from_msg(Image(encoding='rgb8')), 'empty'),
    (lambda: intrinsics_from_msg(CameraInfo(width=160, height=120), 160, 120), 'focal'),
    (lambda: intrinsics_from_msg(info_msg(SCENE.intrinsics, 320, 240), 160, 120), '320x240'),
])
def test_bad_messages_raise(make, message):
    with pytest.raises(PerceptionError, match=message):
        make()


# Graph tests.

class Robot:
    """Publishes the sensor topics of one robot and collects the observations."""

    def __init__(self, graph) -> None:
        self.graph = graph
        node = graph.node('perception_test_robot')
        self.color = node.create_publisher(Image, topics.COLOR_IMAGE, qos.SENSOR_QOS)
        self.depth = node.create_publisher(Image, topics.DEPTH_IMAGE, qos.SENSOR_QOS)
        self.info = node.create_publisher(CameraInfo, topics.CAMERA_INFO, qos.SENSOR_QOS)
        self.wrench = node.create_publisher(WrenchStamped, topics.SCALE_WRENCH, qos.SENSOR_QOS)
        self.episode = node.create_publisher(Episode, topics.EPISODES, qos.EVENT_QOS)
        self.node = node
        self.observations: list[Observation] = []
        node.create_subscription(Observation, topics.OBSERVATIONS, self.observations.append,
                                 qos.EVENT_QOS)

    def wait_connected(self, publishers) -> None:
        assert self.graph.spin_until(
            lambda: all(p.get_subscription_count() > 0 for p in publishers)
            and self.node.count_publishers(topics.OBSERVATIONS) > 0), 'not connected'

    def publish(self, stamp_ns: int, episode_id: str | None = None, rgb=None, depth=None,
                encoding: str = 'rgb8', depth_encoding: str = '32FC1',
                force_n: float | None = 3.0) -> None:
        rgb = SCENE.rgb if rgb is None else rgb
        depth = SCENE.depth if depth is None else depth
        if episode_id is not None:
            self.episode.publish(Episode(header=header(stamp_ns), episode_id=episode_id))
        self.color.publish(rgb_msg(rgb, stamp_ns, encoding))
        self.depth.publish(depth_msg(depth, stamp_ns, depth_encoding))
        self.info.publish(info_msg(SCENE.intrinsics, rgb.shape[1], rgb.shape[0], stamp_ns))
        if force_n is not None:
            wrench = WrenchStamped(header=header(stamp_ns))
            wrench.wrench.force.z = force_n
            self.wrench.publish(wrench)

    def wait_for(self, count: int, timeout: float = 10.0) -> bool:
        return self.graph.spin_until(lambda: len(self.observations) >= count, timeout)


@pytest.fixture
def robot(ros_graph):
    ros_graph.add(PerceptionNode, episode_source='topic')
    robot = Robot(ros_graph)
    robot.wait_connected([robot.color, robot.depth, robot.info, robot.wrench, robot.episode])
    return robot


def test_one_observation_per_stamp_with_all_features(robot):
    stamp = 1_700_000_000_123_456_789
    robot.publish(stamp, episode_id='episode-7', force_n=4.903325)
    assert robot.wait_for(1)
    robot.graph.spin_for(0.3)
    assert len(robot.observations) == 1
    obs = robot.observations[0]
    assert obs.episode_id == 'episode-7'
    assert stamp_to_ns(obs.header.stamp) == stamp and obs.header.frame_id == FRAME
    features = {f.name: f for f in obs.features}
    assert set(features) == set(FEATURE_NAMES)
    for name, f in features.items():
        assert list(f.components) == list(COMPONENTS[name]) and f.unit == UNITS[name]
        assert len(f.values) == len(f.components)
    assert features['weight'].values[0] == pytest.approx(0.5)
    np.testing.assert_allclose(features['size'].values, [0.10, 0.05, 0.04], rtol=0.1)


def test_each_observation_comes_with_its_object_outline(robot):
    """The outline (display only) has the observation's header and encloses the object's
    pixels: the scene's box (the pixels nearer than its support plane, 0.6 m away)."""
    outlines = []
    robot.node.create_subscription(PolygonStamped, topics.OUTLINES, outlines.append,
                                   qos.EVENT_QOS)
    assert robot.graph.spin_until(lambda: robot.node.count_publishers(topics.OUTLINES) > 0)
    robot.graph.spin_for(0.3)
    robot.publish(1_000_000_123, episode_id='episode-8')
    assert robot.graph.spin_until(lambda: outlines and robot.observations)
    outline, obs = outlines[0], robot.observations[0]
    assert outline.header == obs.header
    hull = np.array([(p.x, p.y) for p in outline.polygon.points])
    assert len(hull) >= 4
    rows, cols = np.nonzero(SCENE.depth < 0.59)
    assert hull[:, 0].min() <= cols.min() and hull[:, 0].max() >= cols.max() + 1
    assert hull[:, 1].min() <= rows.min() and hull[:, 1].max() >= rows.max() + 1
    # no wider than the object: within two pixels of its bounding box
    assert hull[:, 0].min() >= cols.min() - 2 and hull[:, 1].max() <= rows.max() + 3


@pytest.mark.parametrize('bad', ['encoding', 'size'])
def test_malformed_set_is_rejected_and_the_next_one_processed(robot, capfd, bad):
    if bad == 'encoding':
        robot.publish(2_000, episode_id='bad', encoding='mono8')
    else:
        robot.publish(2_000, episode_id='bad', depth=SCENE.depth[:, :-8])
    robot.graph.spin_for(1.0)
    assert robot.observations == []
    robot.publish(3_000, episode_id='good', depth_encoding='16UC1')
    assert robot.wait_for(1)
    assert [o.episode_id for o in robot.observations] == ['good']
    err = capfd.readouterr().err
    warnings = [line for line in err.splitlines() if 'stamp 2000' in line]
    assert warnings and 'rejected' in warnings[0], err


def test_no_object_is_rejected(robot, capfd):
    flat = render([], 160, 120)
    robot.publish(4_000, episode_id='empty', rgb=flat.rgb, depth=flat.depth)
    robot.graph.spin_for(1.0)
    assert robot.observations == []
    assert 'no object found' in capfd.readouterr().err


def test_stamp_id_without_episodes_and_no_scale(ros_graph):
    ros_graph.add(PerceptionNode, episode_source='every', use_scale=False,
                  features=['size', 'colour', 'weight'])
    robot = Robot(ros_graph)
    robot.wait_connected([robot.color, robot.depth, robot.info])
    robot.publish(5_000, force_n=None)
    assert robot.wait_for(1)
    obs = robot.observations[0]
    assert obs.episode_id == 'stamp-5000'
    assert sorted(f.name for f in obs.features) == ['colour', 'size']


def test_missing_scale_reading_times_out_without_weight(ros_graph):
    ros_graph.add(PerceptionNode, episode_source='topic', optional_timeout=0.2)
    robot = Robot(ros_graph)
    robot.wait_connected([robot.color, robot.depth, robot.info, robot.episode])
    robot.publish(6_000, episode_id='no-scale', force_n=None)
    assert robot.wait_for(1, timeout=5.0)
    names = {f.name for f in robot.observations[0].features}
    assert names == set(FEATURE_NAMES) - {'weight'}


@pytest.mark.parametrize('window', [25, 0])
def test_a_white_balance_glitch_of_one_frame_is_corrected_unless_switched_off(ros_graph, window):
    """colour_reference_window: the support's usual colour from the earlier sets; 0: off."""
    ros_graph.add(PerceptionNode, episode_source='every', use_scale=False,
                  features=['colour'], colour_reference_window=window)
    robot = Robot(ros_graph)
    robot.wait_connected([robot.color, robot.depth, robot.info])
    cast = np.clip(SCENE.rgb.astype(float) * [0.7, 1.2, 1.3], 0, 255).astype(np.uint8)
    for k, rgb in enumerate([SCENE.rgb] * 3 + [cast]):
        robot.publish(7_000 + k, rgb=rgb, force_n=None)
        assert robot.wait_for(k + 1)
    usual, glitched = (np.asarray(robot.observations[k].features[0].values) for k in (0, 3))
    if window:
        np.testing.assert_allclose(glitched, usual, atol=0.02)
    else:
        assert np.max(np.abs(glitched - usual)) > 0.05


def test_unknown_feature_parameter_fails_at_start(ros_graph):
    with pytest.raises(ValueError, match='known features'):
        ros_graph.add(PerceptionNode, features=['size', 'smell'])


class Camera(Robot):
    """A camera driver as real robots have: sensor-data QoS (best effort), no scale, no
    Episode topic; colour and depth optionally stamped apart."""

    def __init__(self, graph, qos_profile=qos_profile_sensor_data) -> None:
        self.graph = graph
        node = graph.node('camera_driver')
        self.color = node.create_publisher(Image, topics.COLOR_IMAGE, qos_profile)
        self.depth = node.create_publisher(Image, topics.DEPTH_IMAGE, qos_profile)
        self.info = node.create_publisher(CameraInfo, topics.CAMERA_INFO, qos_profile)
        self.node = node
        self.observations = []
        node.create_subscription(Observation, topics.OBSERVATIONS, self.observations.append,
                                 qos.EVENT_QOS)

    def frame(self, stamp_ns: int, depth_offset_ns: int = 0, depth=None, rgb=None) -> None:
        rgb = SCENE.rgb if rgb is None else rgb
        self.color.publish(rgb_msg(rgb, stamp_ns))
        self.depth.publish(depth_msg(SCENE.depth if depth is None else depth,
                                     stamp_ns + depth_offset_ns))
        self.info.publish(info_msg(SCENE.intrinsics, rgb.shape[1], rgb.shape[0], stamp_ns))


def test_a_best_effort_camera_matches_the_default_and_not_a_reliable_subscription(ros_graph):
    strict = ros_graph.add(PerceptionNode, episode_source='every', use_scale=False,
                           sensor_qos='reliable')
    camera = Camera(ros_graph)
    ros_graph.spin_for(1.0)
    assert camera.color.get_subscription_count() == 0   # reliable does not take best effort
    ros_graph.executor.remove_node(strict)
    ros_graph.nodes.remove(strict)
    strict.destroy_node()
    ros_graph.add(PerceptionNode, episode_source='every', use_scale=False)
    camera.wait_connected([camera.color, camera.depth, camera.info])
    camera.frame(7_000)
    assert camera.wait_for(1)
    assert camera.observations[0].episode_id == 'stamp-7000'


def test_sync_slop_joins_a_depth_image_stamped_apart(ros_graph):
    ros_graph.add(PerceptionNode, episode_source='every', use_scale=False, sync_slop=0.005)
    camera = Camera(ros_graph)
    camera.wait_connected([camera.color, camera.depth, camera.info])
    camera.frame(1_000_000_000, depth_offset_ns=3_000_000)       # 3 ms apart: one set
    assert camera.wait_for(1)
    camera.frame(2_000_000_000, depth_offset_ns=30_000_000)      # 30 ms apart: none
    ros_graph.spin_for(1.0)
    assert [o.episode_id for o in camera.observations] == ['stamp-1000000000']
    assert stamp_to_ns(camera.observations[0].header.stamp) == 1_000_000_000  # colour's


def test_capture_service_takes_the_next_frame_set_only(ros_graph):
    node = ros_graph.add(PerceptionNode, episode_source='service', use_scale=False,
                         capture_timeout=1.0)
    camera = Camera(ros_graph)
    camera.wait_connected([camera.color, camera.depth, camera.info])
    client = camera.node.create_client(Trigger, topics.CAPTURE)
    for k in range(3):                     # streaming, nobody asked: no episode
        camera.frame(10_000 + k)
    ros_graph.spin_for(0.5)
    assert camera.observations == [] and node.skipped == 3
    assert ros_graph.spin_until(client.service_is_ready)
    future = client.call_async(Trigger.Request())
    ros_graph.spin_for(0.3)
    camera.frame(20_000)
    camera.frame(20_001)
    assert ros_graph.spin_until(future.done)
    assert future.result().success and future.result().message == 'stamp-20000'
    ros_graph.spin_for(0.5)
    assert [o.episode_id for o in camera.observations] == ['stamp-20000']
    # no frames: the call says why, after capture_timeout
    answer = ros_graph.call(client, Trigger.Request(), timeout=5.0)
    assert not answer.success and 'no complete frame set' in answer.message


def test_steady_scene_gives_one_episode_per_still_scene(ros_graph):
    ros_graph.add(PerceptionNode, episode_source='steady', use_scale=False, steady_frames=3)
    camera = Camera(ros_graph)
    camera.wait_connected([camera.color, camera.depth, camera.info])
    other = render([Box(-0.02, 0.01, 0.06, 0.06, 0.08, (0.1, 0.7, 0.1))], 160, 120)
    stamp = 100_000
    for scene in (SCENE, SCENE, other):
        for _ in range(6):      # the scene, still for 6 frames (one episode), then the next
            stamp += 1
            camera.frame(stamp, depth=scene.depth, rgb=scene.rgb)
            ros_graph.spin_for(0.05)
    ros_graph.spin_for(0.5)
    # the first still scene gives one episode; the same scene again (no change) none; the
    # changed scene one more, once it has been still for 3 frames
    assert [o.episode_id for o in camera.observations] == ['stamp-100004', 'stamp-100016']


def test_frames_a_full_reader_queue_overwrote_are_counted_as_lost(ros_graph, capfd):
    """Frames published faster than perception takes them: the reader queue keeps the newest
    (KEEP_LAST); the publisher's sequence numbers tell how many never arrived, and the node
    counts and logs them, once per gap."""
    node = ros_graph.add(PerceptionNode, episode_source='every', use_scale=False, max_lag=0.0,
                         report_period=0.2)
    camera = Camera(ros_graph)
    camera.wait_connected([camera.color, camera.depth, camera.info])
    camera.frame(1_000)
    assert camera.wait_for(1)
    assert node.lost == 0
    depth = qos.SENSOR_QOS.depth
    burst = depth + 40
    for k in range(burst):                 # nobody spins: perception takes none of them
        camera.frame(2_000 + k)
    assert ros_graph.spin_until(lambda: len(camera.observations) >= 1 + depth, 20.0)
    ros_graph.spin_until(lambda: False, 0.5)
    # each stream lost what its queue could not hold
    assert node.gaps.lost == {'color': 40, 'depth': 40, 'camera_info': 40}, node.gaps.lost
    assert len(camera.observations) == 1 + depth
    ros_graph.spin_for(0.5)                # a report period: one line for all of them
    err = capfd.readouterr().err
    assert err.count('frame set(s) lost before perception') == 1, err
    assert '40 frame set(s) lost before perception' in err, err
    assert node.report.sets_lost == 40


def test_sets_perception_is_too_late_for_are_dropped_on_purpose_and_said_once(ros_graph, capfd):
    """every / steady: a complete set that waited longer than max_lag after its last message
    arrived (perception was busy) is dropped and counted; the next fresh one is processed."""
    node = ros_graph.add(PerceptionNode, episode_source='every', use_scale=False, max_lag=0.2,
                         report_period=0.3)
    camera = Camera(ros_graph)
    camera.wait_connected([camera.color, camera.depth, camera.info])
    for k in range(5):                     # nobody spins: the sets wait in the reader queue
        camera.frame(10_000 + k)
    time.sleep(0.5)
    ros_graph.spin_for(0.3)
    assert camera.observations == [] and node.report.behind == 5
    camera.frame(20_000)                   # fresh: taken at once
    assert camera.wait_for(1)
    assert [o.episode_id for o in camera.observations] == ['stamp-20000']
    ros_graph.spin_for(0.5)
    err = capfd.readouterr().err
    assert err.count('perception is behind the camera') == 1, err
    assert '5 set(s) dropped on purpose' in err, err


def test_topic_and_service_sources_never_drop_a_late_set(ros_graph):
    ros_graph.add(PerceptionNode, episode_source='topic', use_scale=False, max_lag=0.05)
    robot = Robot(ros_graph)
    robot.wait_connected([robot.color, robot.depth, robot.info, robot.episode])
    for k in range(3):
        robot.publish(30_000 + k, episode_id=f'late-{k}', force_n=None)
    time.sleep(0.4)
    assert robot.wait_for(3)
    assert [o.episode_id for o in robot.observations] == ['late-0', 'late-1', 'late-2']


def test_the_log_says_which_streams_it_waits_for_and_when_it_has_them(ros_graph, capfd):
    node = ros_graph.add(PerceptionNode, use_scale=False, report_period=0.2)
    assert node.get_parameter('episode_source').value == 'steady'   # works with a camera
    ros_graph.spin_for(0.5)
    err = capfd.readouterr().err
    assert 'waiting for colour /camera/color/image_raw (no publisher), depth ' in err, err
    camera = Camera(ros_graph)
    camera.wait_connected([camera.color, camera.depth, camera.info])
    for k in range(3):
        camera.frame(40_000 + k)
        ros_graph.spin_for(0.1)
    ros_graph.spin_for(0.5)
    err = capfd.readouterr().err
    assert 'receiving colour /camera/color/image_raw, depth /camera/depth/image_raw, ' \
           'camera_info /camera/color/camera_info' in err, err
    assert 'waiting for' not in err, err
