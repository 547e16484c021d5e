"""Replay: the schedule (no ROS), and the `replay` executable playing a bag another recorder
wrote (rosbags' writer, a type this installation lacks among them) into real subscribers."""

import pathlib
import subprocess
import time

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_types_from_msg
from rosgraph import RosGraph
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from std_srvs.srv import Trigger
from tli_msgs.msg import LearningObjects

from tli_bringup.graph import executable
from tli_bringup.replay import Options, qos_from_offered, Schedule, selected
from tli_common.bag import build_typestore
from tli_common.conversions import stamp_to_ns

T0 = 1_800_000_000_000_000_000      # the bag's first message [ns]
STEP = 200_000_000                  # 0.2 s between the chatter messages


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_schedule_scales_time_and_holds_it_while_paused():
    clock = FakeClock()
    schedule = Schedule(rate=2.0, clock=clock)
    schedule.start(T0)
    assert schedule.due(T0 + 1_000_000_000) == pytest.approx(100.5)   # 1 s of bag at rate 2
    clock.t = 100.25
    assert schedule.now_bag() == T0 + 500_000_000
    assert schedule.pause() and not schedule.pause()
    clock.t = 110.0                                    # ten paused seconds do not count
    assert schedule.now_bag() == T0 + 500_000_000
    assert schedule.resume() and not schedule.resume()
    assert schedule.due(T0 + 1_000_000_000) == pytest.approx(110.25)
    assert schedule.pause() and schedule.play_next()
    assert schedule.wait_for(T0 + 3_000_000_000)       # next message released at once...
    assert schedule.now_bag() == T0 + 3_000_000_000 and schedule.paused   # ...still paused
    schedule.stop()
    assert not schedule.wait_for(T0 + 4_000_000_000)


def test_topic_selection_and_bad_options():
    options = Options(bag=pathlib.Path('x'), exclude=('/b',), clock_hz=10.0)
    assert selected(['/a', '/b', '/clock'], options) == ['/a']
    assert selected(['/a', '/b'], Options(bag=pathlib.Path('x'), topics=('/b',))) == ['/b']
    for bad in ({'rate': 0.0}, {'start_offset': -1.0}, {'remap': {'a': '/b'}}):
        with pytest.raises(ValueError):
            Options(bag=pathlib.Path('x'), **bad)


def _qos(reliability, durability, depth=10) -> Qos:
    never = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, depth, reliability, durability, never, never,
               QosLiveliness.AUTOMATIC, never, False)


def test_publisher_qos_from_the_recorded_profiles():
    latched = qos_from_offered([_qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)])
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL
    mixed = qos_from_offered([_qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 5),
                              _qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE, 64)])
    assert mixed.reliability == ReliabilityPolicy.BEST_EFFORT and mixed.depth == 64
    assert qos_from_offered([]).reliability == ReliabilityPolicy.RELIABLE


def foreign_bag(path: pathlib.Path) -> None:
    """A bag as another recorder writes it: rosbags' own writer, a type we do not have."""
    store = build_typestore()
    store.register(get_types_from_msg('int32 value', 'foo_msgs/msg/Bar'))
    reliable = [_qos(QosReliability.RELIABLE, QosDurability.VOLATILE)]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as bag:
        chatter = bag.add_connection('/chatter', 'std_msgs/msg/String', typestore=store,
                                     offered_qos_profiles=reliable)
        objects = bag.add_connection(
            '/tli/learning_objects', 'tli_msgs/msg/LearningObjects', typestore=store,
            offered_qos_profiles=[_qos(QosReliability.RELIABLE,
                                       QosDurability.TRANSIENT_LOCAL)])
        foo = bag.add_connection('/foo', 'foo_msgs/msg/Bar', typestore=store,
                                 offered_qos_profiles=reliable)
        Bar = store.types['foo_msgs/msg/Bar']
        latched = LearningObjects(revision=7, input_features=['shape', 'colour'])
        bag.write(objects, T0, serialize_message(latched))
        for i in range(6):
            bag.write(chatter, T0 + i * STEP, serialize_message(String(data=f'hello {i}')))
            bag.write(foo, T0 + i * STEP + 1, store.serialize_cdr(Bar(value=i), Bar.__msgtype__))


class Listener(RosGraph):
    """A graph of one listener node on the topics the test bag holds."""

    def __init__(self) -> None:
        super().__init__()
        self.listener = self.node('replay_listener')
        self.chatter: list[tuple[float, str]] = []
        self.talk: list[str] = []
        self.clock: list[int] = []
        self.objects: list[LearningObjects] = []
        self.listener.create_subscription(String, '/chatter',
                                      lambda m: self.chatter.append((time.monotonic(),
                                                                     m.data)), 10)
        self.listener.create_subscription(String, '/talk', lambda m: self.talk.append(m.data), 10)
        self.listener.create_subscription(Clock, '/clock',
                                      lambda m: self.clock.append(stamp_to_ns(m.clock)), 10)
        self.listener.create_subscription(
            LearningObjects, '/tli/learning_objects', self.objects.append,
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def trigger(self, name: str) -> Trigger.Response:
        return self.call(self.listener.create_client(Trigger, name), Trigger.Request(),
                         timeout=30.0)


def _replay(bag, *args) -> subprocess.Popen:
    return subprocess.Popen([str(executable('tli_bringup', 'replay')), str(bag), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_replay_plays_a_foreign_bag_with_its_timing_qos_and_services(tmp_path):
    bag = tmp_path / 'foreign'
    foreign_bag(bag)
    listener = Listener()
    proc = _replay(bag, '--rate', '2', '--clock', '20', '--start-paused')
    try:
        assert listener.trigger('/replay/is_paused').success
        assert listener.trigger('/replay/play_next').success      # one message, still paused
        assert listener.spin_until(lambda: listener.objects, 10.0)
        assert listener.objects[0].revision == 7
        assert list(listener.objects[0].input_features) == ['shape', 'colour']
        assert listener.spin_until(lambda: len(listener.clock) >= 3, 10.0)
        assert listener.chatter == []
        assert set(listener.clock[-3:]) == {T0}   # paused: the bag time is held
        assert listener.trigger('/replay/resume').success
        assert listener.spin_until(lambda: len(listener.chatter) == 6, 20.0)
        assert [d for _, d in listener.chatter] == [f'hello {i}' for i in range(6)]
        # 0.2 s of bag between them, at rate 2: 0.1 s (received here, so with some jitter)
        times = [t for t, _ in listener.chatter]
        assert 0.35 < times[-1] - times[0] < 1.2, times
        assert 0.06 < float(np.median(np.diff(times))) < 0.2, times
        # /clock follows the play head (20 Hz, so a little behind the last message)
        assert listener.spin_until(lambda: max(listener.clock) >= T0 + 4 * STEP, 5.0)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        listener.close()
    assert proc.returncode == 0, out
    assert 'foo_msgs/msg/Bar is not installed here' in out
    assert '7 message(s) published' in out


def test_replay_selects_and_remaps_topics_and_refuses_a_non_bag(tmp_path):
    bag = tmp_path / 'foreign'
    foreign_bag(bag)
    listener = Listener()
    proc = _replay(bag, '--topics', '/chatter', '--remap', '/chatter:=/talk',
                   '--wait-for-subscribers', '30')     # not a fixed delay: matched, then played
    try:
        assert listener.spin_until(lambda: len(listener.talk) == 6, 30.0)
        out, _ = proc.communicate(timeout=30)
        listener.spin_for(0.3)
        assert listener.chatter == [] and listener.objects == []
    finally:
        if proc.poll() is None:
            proc.kill()
        listener.close()
    assert '6 message(s) published' in out
    bad = subprocess.run([str(executable('tli_bringup', 'replay')), str(tmp_path)],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and 'not a rosbag2 bag' in bad.stderr
