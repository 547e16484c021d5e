"""The recorder as a ROS user runs it: killed mid-stream, its bag opens as it is; `tli_bag`."""

import signal
import subprocess
import time

from rosbags.rosbag2 import Reader
from tli_msgs.msg import Feature, Observation

from tli_bringup.graph import executable
from tli_common.bag_format import build_typestore
from tli_common.qos import EVENT_QOS

RATE = 500          # observations per second
FLUSH = 0.5         # the recorder's flush period [s]


def _recorder(bag, *params) -> subprocess.Popen:
    args = [str(executable('tli_bringup', 'recorder_node')), '--ros-args',
            '-p', f'output:={bag}', '-p', f'flush_period:={FLUSH}']
    for p in params:
        args += ['-p', p]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)


def _episodes(bag):
    store = build_typestore()
    with Reader(bag) as reader:
        return [store.deserialize_cdr(raw, c.msgtype).episode_id
                for c, _, raw in reader.messages() if c.topic == '/tli/observations']


def test_a_recorder_killed_mid_stream_keeps_everything_but_the_last_second(tmp_path, ros_graph):
    bag = tmp_path / 'bag'
    proc = _recorder(bag)
    try:
        node = ros_graph.node('recorder_test_source')
        pub = node.create_publisher(Observation, 'tli/observations', EVENT_QOS)
        assert ros_graph.spin_until(lambda: pub.get_subscription_count() > 0, 30.0)
        sent = []                               # (time sent, episode id)
        start = time.monotonic()
        for i in range(3 * RATE):
            episode = f'ep-{i}'
            pub.publish(Observation(episode_id=episode,
                                    features=[Feature(name='f', values=[float(i)] * 6)]))
            sent.append((time.monotonic(), episode))
            ros_graph.executor.spin_once(timeout_sec=0)
            time.sleep(max(0.0, start + (i + 1) / RATE - time.monotonic()))
        killed = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    recorded = _episodes(bag)                   # as it is: no repair step
    assert recorded == [e for _, e in sent[:len(recorded)]]     # in order, none missing
    before = [e for t, e in sent if t < killed - 1.0]
    assert len(recorded) >= len(before) > RATE


def test_tli_bag_info_and_recover(tmp_path):
    from rclpy.serialization import serialize_message

    from tli_common.bag_writer import BagWriter

    bag = tmp_path / 'bag'
    writer = BagWriter(bag, {'/tli/observations': ('tli_msgs/msg/Observation', EVENT_QOS)})
    writer.open()
    for i in range(300):
        writer.write('/tli/observations', 1_000 + i,
                     serialize_message(Observation(episode_id=f'ep-{i}')))
    writer.flush()                 # never closed: no index, as a recorder killed leaves it
    tool = str(executable('tli_bringup', 'tli_bag'))
    out = subprocess.run([tool, 'info', str(bag)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert 'Messages:          300' in out.stdout and '/tli/observations' in out.stdout
    out = subprocess.run([tool, 'recover', str(bag)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert 'bag_0.mcap: 300 message(s), index rebuilt (read whole' in out.stdout
    from mcap.reader import make_reader
    with (bag / 'bag_0.mcap').open('rb') as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == 300 and summary.chunk_indexes
    assert _episodes(bag) == [f'ep-{i}' for i in range(300)]
    bad = subprocess.run([tool, 'recover', str(tmp_path / 'nothing')], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and 'no bag at' in bad.stderr
    (tmp_path / 'empty').mkdir()
    bad = subprocess.run([tool, 'recover', str(tmp_path / 'empty')], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and 'no .mcap file' in bad.stderr


def test_messages_lost_before_the_recorder_are_counted(tmp_path, ros_graph, capfd):
    """A sensor stream recorded faster than the recorder takes it: the reader queue keeps the
    newest; the gap in the publisher's sequence numbers is counted and logged, and the bag
    holds what arrived."""
    from sensor_msgs.msg import CameraInfo

    from tli_bringup.recorder_node import RecorderNode
    from tli_common.qos import SENSOR_QOS

    recorder = ros_graph.add(RecorderNode, output=str(tmp_path / 'bag'), record_sensors=True)
    node = ros_graph.node('recorder_test_camera')
    pub = node.create_publisher(CameraInfo, 'camera/color/camera_info', SENSOR_QOS)
    assert ros_graph.spin_until(lambda: pub.get_subscription_count() > 0, 30.0)
    ros_graph.spin_until(lambda: False, 0.6)            # a flush: the publisher is counted
    pub.publish(CameraInfo(width=1))
    assert ros_graph.spin_until(lambda: sum(recorder.bag.counts.values()) == 1, 10.0)
    burst = SENSOR_QOS.depth + 25
    for k in range(burst):                              # nobody spins meanwhile
        pub.publish(CameraInfo(width=2 + k))
    assert ros_graph.spin_until(
        lambda: sum(recorder.bag.counts.values()) == 1 + SENSOR_QOS.depth, 10.0)
    assert recorder.gaps.lost == {'/camera/color/camera_info': 25}, recorder.gaps.lost
    assert 'lost before the recorder' in capfd.readouterr().err
