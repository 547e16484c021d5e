"""Replay: the schedule and the plan (no ROS), and the `replay` executable playing bags other
writers wrote (the mcap library, rosbags; split, without metadata.yaml, sqlite3, a type this
installation lacks) into subscribers of a process of their own that were running before it
started, every count checked against what the test wrote."""

import json
import pathlib
import subprocess
import sys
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
from tli_bringup.replay import (history_depth, MAX_DEPTH, MIN_DEPTH, Options, peak_in_window,
                                plan, qos_from_offered, Schedule, selected)
from tli_common.bag_format import build_typestore
from tli_common.bag_reader import BagReader
from tli_common.conversions import stamp_to_ns

from bag_fixtures import (messages, single_file, write_disagreeing, write_mcap,
                          write_mcap_ros2, write_rosbags, write_split, Written)

LISTENER = pathlib.Path(__file__).resolve().parents[1] / 'bag_listener.py'
INSTALLED = {'std_msgs/msg/String', 'std_msgs/msg/Int32'}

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
    for bad in ({'rate': 0.0}, {'start_offset': -1.0}, {'duration': -1.0},
                {'wait_for_matching': float('nan')}, {'remap': {'/a': ''}}):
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


def test_the_history_holds_a_burst_and_a_latched_topic_keeps_its_depth():
    assert peak_in_window([], 10) == 0
    assert peak_in_window([0, 5, 10, 11, 30], 10) == 3          # 0..10 and 5..11 hold 3
    assert peak_in_window([7] * 800 + [10**12], 10**9) == 800
    volatile = [_qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 5)]
    assert history_depth(volatile, 3) == MIN_DEPTH
    assert history_depth(volatile, 800) == 800
    assert history_depth([], 800) == 800                         # nothing recorded
    assert history_depth(volatile, 10 * MAX_DEPTH) == MAX_DEPTH
    latched = [_qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1)]
    assert history_depth(latched, 800) == 1


def test_the_plan_counts_the_selection_and_refuses_by_name(tmp_path):
    written = messages(60, uninstalled=True)
    write_split(tmp_path / 'bag', written, files=2)
    with BagReader(tmp_path / 'bag') as reader:
        t1 = written[0].stamp + int(0.5e9)
        options = Options(bag=tmp_path / 'bag', start_offset=0.5, duration=0.3,
                          topics=('/chatter', '/foo', '/nowhere'))
        p = plan(reader, options, INSTALLED.__contains__)
    assert (p.start_ns, p.stop_ns) == (t1, t1 + int(0.3e9))
    by_topic = {t.topic: t for t in p.topics}
    assert set(by_topic) == {'/chatter', '/foo'}
    assert by_topic['/chatter'].expected == sum(
        1 for w in written if w.topic == '/chatter' and t1 <= w.stamp < t1 + int(0.3e9))
    assert not by_topic['/foo'].plays
    assert by_topic['/foo'].refused == {'type foo_msgs/msg/Bar is not installed here': sum(
        1 for w in written if w.topic == '/foo' and t1 <= w.stamp < t1 + int(0.3e9))}
    assert any('/nowhere' in w and 'does not hold' in w for w in p.warnings)
    assert any('/foo' in w and 'not installed' in w for w in p.warnings)
    with BagReader(tmp_path / 'bag') as reader:
        late = plan(reader, Options(bag=tmp_path / 'bag', start_offset=60.0),
                    INSTALLED.__contains__)
    assert all(t.expected == 0 for t in late.topics)
    assert any('past the last message' in w for w in late.warnings)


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

    def trigger(self, name: str, attempts: int = 1) -> Trigger.Response:
        """Call a Trigger service; `attempts` > 1 for a query that may be asked again: the
        first answer of a service whose reply path has not matched yet can be lost (DDS)."""
        client = self.listener.create_client(Trigger, name)
        for attempt in range(attempts):
            try:
                return self.call(client, Trigger.Request(), timeout=30.0 / attempts)
            except AssertionError:
                if attempt == attempts - 1:
                    raise


def _replay(bag, *args) -> subprocess.Popen:
    return subprocess.Popen([str(executable('tli_bringup', 'replay')), str(bag), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_replay_plays_a_foreign_bag_with_its_timing_qos_and_services(tmp_path):
    bag = tmp_path / 'foreign'
    foreign_bag(bag)
    listener = Listener()
    proc = _replay(bag, '--rate', '2', '--clock', '20', '--start-paused')
    try:
        assert listener.trigger('/replay/is_paused', attempts=3).success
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
    assert '7 message(s) published of 7' in out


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
    assert '6 message(s) published of 6' in out
    bad = subprocess.run([str(executable('tli_bringup', 'replay')), str(tmp_path)],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and 'not a bag' in bad.stderr and 'Traceback' not in bad.stderr


# --- other writers' bags into a subscriber that was there first ----------------------------------


class Subscriber:
    """tests/bag_listener.py in a process of its own: started, and ready, before the replay."""

    def __init__(self, *specs: str, quiet: float = 1.5) -> None:
        self.proc = subprocess.Popen([sys.executable, str(LISTENER), *specs, '--quiet',
                                      str(quiet), '--timeout', '90'],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        assert line.strip() == 'ready', (line, self.proc.stderr.read())

    def result(self) -> dict:
        out, err = self.proc.communicate(timeout=120)
        assert self.proc.returncode == 0, err
        return json.loads(out.splitlines()[-1])

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


def _played(bag, *args, timeout: float = 90.0) -> subprocess.CompletedProcess:
    return subprocess.run([str(executable('tli_bringup', 'replay')), str(bag), *args],
                          capture_output=True, text=True, timeout=timeout)


def _installed(written: list[Written]) -> dict[str, list[Written]]:
    out: dict[str, list[Written]] = {}
    for w in written:
        if w.msgtype in INSTALLED:
            out.setdefault(w.topic, []).append(w)
    return out


SPECS = ('/chatter:std_msgs/msg/String', '/count:std_msgs/msg/Int32')


def _single_mcap(tmp, written):
    write_mcap_ros2(tmp / 'x.mcap', written, compression='lz4', chunk_size=400)
    return tmp / 'x.mcap'


def _unindexed_mcap(tmp, written):
    write_mcap(tmp / 'x.mcap', written, summary=False)
    return tmp / 'x.mcap'


def _split_without_metadata(tmp, written):
    write_split(tmp / 'split', written, files=3, metadata=False)
    return tmp / 'split'


def _sqlite_single(tmp, written):
    write_rosbags(tmp / 'rb', written, 'sqlite3')
    return single_file(tmp / 'rb')


def _disagreeing(tmp, written):
    write_disagreeing(tmp / 'disagree', written)
    return tmp / 'disagree'


PLAYED = {'mcap-ros2-support lz4 file': _single_mcap, 'mcap without summary': _unindexed_mcap,
          'split, no metadata.yaml': _split_without_metadata,
          'single sqlite3 file': _sqlite_single,
          'metadata.yaml disagreeing, starting late': _disagreeing}


@pytest.mark.parametrize('layout', PLAYED)
def test_a_subscriber_running_before_the_replay_gets_every_message(tmp_path, layout):
    """No flag: the replay waits for the subscriber already there, then plays all of it."""
    written = messages(60, uninstalled=True)
    bag = PLAYED[layout](tmp_path, written)
    subscriber = Subscriber(*SPECS)
    try:
        out = _played(bag, '--rate', '4')
        got = subscriber.result()
    finally:
        subscriber.kill()
    assert out.returncode == 0, out.stdout + out.stderr
    expected = _installed(written)
    assert got['counts'] == {t: len(ws) for t, ws in expected.items()}, out.stderr
    assert got['first'] == {t: ws[0].data.hex() for t, ws in expected.items()}
    total = sum(len(ws) for ws in expected.values())
    assert f'{total} message(s) published of {total} in the selection' in out.stdout
    assert 'subscriber(s) on the graph matched' in out.stderr
    assert 'foo_msgs/msg/Bar is not installed here' in out.stderr
    assert 'Traceback' not in out.stderr


def test_a_burst_with_no_recorded_qos_reaches_a_subscriber_whole(tmp_path):
    """2000 messages within a millisecond on a topic that recorded no QoS: the publisher's
    history is sized for it (a depth of 10 lost some of them)."""
    burst = [Written('/chatter', 'std_msgs/msg/String', 1_000_000 + k // 4,
                     w.data) for k, w in enumerate(messages(4000)) if w.topic == '/chatter']
    write_mcap(tmp_path / 'burst.mcap', burst, qos=False)
    subscriber = Subscriber(SPECS[0])
    try:
        out = _played(tmp_path / 'burst.mcap')
        got = subscriber.result()
    finally:
        subscriber.kill()
    assert out.returncode == 0, out.stderr
    assert got['counts'] == {'/chatter': len(burst)}


def test_unknown_topics_and_types_are_warnings_and_nothing_to_play_is_an_error(tmp_path):
    written = messages(30, uninstalled=True)
    write_mcap(tmp_path / 'x.mcap', written)
    out = _played(tmp_path / 'x.mcap', '--topics', '/foo', '/nowhere', '--no-wait-for-matching')
    assert out.returncode == 2 and 'nothing to play' in out.stderr, out.stderr
    assert '/nowhere, which the bag does not hold' in out.stderr
    assert 'foo_msgs/msg/Bar is not installed here' in out.stderr
    out = _played(tmp_path / 'x.mcap', '--topics', '/count', '/nowhere',
                  '--no-wait-for-matching')
    n = sum(1 for w in written if w.topic == '/count')
    assert out.returncode == 0 and f'{n} message(s) published of {n}' in out.stdout
    assert '/nowhere, which the bag does not hold' in out.stderr
    out = _played(tmp_path / 'x.mcap', '--start-offset', '100', '--loop',
                  '--no-wait-for-matching', timeout=30)    # a loop over nothing ends
    assert out.returncode == 0 and 'past the last message' in out.stderr, out.stderr
    wrong = [Written(w.topic, w.msgtype, w.stamp, w.data) for w in written[:5]]
    write_mcap(tmp_path / 'wrong.mcap', wrong)
    data = (tmp_path / 'wrong.mcap').read_bytes().replace(b'\x03\x00\x00\x00cdr',
                                                           b'\x03\x00\x00\x00xyz')
    (tmp_path / 'wrong.mcap').write_bytes(data)
    out = _played(tmp_path / 'wrong.mcap', '--no-wait-for-matching')
    assert out.returncode == 2 and "serialization format 'xyz' is not CDR" in out.stderr
    for result in (out,):
        assert 'Traceback' not in result.stderr


def test_messages_a_reliable_subscriber_never_acknowledged_are_a_shortfall(tmp_path):
    """A subscriber that stops (SIGSTOP) once the replay has matched it takes nothing and
    acknowledges nothing: the replay says so and exits 1 instead of claiming the bag reached
    it."""
    import signal

    write_mcap(tmp_path / 'x.mcap', messages(100))          # 2 s of bag
    subscriber = Subscriber(*SPECS)
    proc = subprocess.Popen([str(executable('tli_bringup', 'replay')), str(tmp_path / 'x.mcap'),
                             '--wait-for-acks', '2'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        while not any('matched after' in line for line in lines):
            lines.append(proc.stderr.readline())
            assert lines[-1], ''.join(lines)
        subscriber.proc.send_signal(signal.SIGSTOP)
        out, err = proc.communicate(timeout=60)
    finally:
        subscriber.proc.send_signal(signal.SIGCONT)
        subscriber.kill()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, out + err
    assert 'not all acknowledged by its reliable subscribers' in err
    assert '100 message(s) published of 100' in out


def test_a_bag_that_cannot_be_read_to_its_end_is_a_shortfall_with_the_reason(tmp_path):
    written = messages(200)
    path = tmp_path / 'x.mcap'
    write_mcap(path, written, compression='zstd', chunk_size=2000)
    with BagReader(path) as reader:
        chunks = reader._readers[0]._summary.chunk_indexes
    assert len(chunks) >= 3
    data = bytearray(path.read_bytes())
    middle = chunks[len(chunks) // 2]
    start = middle.chunk_start_offset + 1 + 8 + 40        # inside its compressed records
    data[start:start + 64] = bytes(64)
    path.write_bytes(bytes(data))
    out = _played(path, '--no-wait-for-matching', '--rate', '10')
    assert out.returncode == 1, out.stdout + out.stderr
    assert 'fell short' in out.stderr and 'reading the bag failed' in out.stderr
    assert 'Traceback' not in out.stderr
