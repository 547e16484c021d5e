"""The bag writer round trip, checked with two independent readers (rosbags and mcap)."""

import pathlib
import subprocess

import pytest
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
from tli_common.bag_format import build_typestore, type_hash
from tli_common.bag_writer import BagWriter
from tli_common.qos import EVENT_QOS, LATCHED_QOS
from tli_msgs.msg import Feature, LearningObjects, Observation
import yaml


def _write(path: pathlib.Path) -> None:
    obs = Observation(episode_id='ep-1', features=[Feature(name='f', values=[1.5, -2.0],
                                                           components=['u', 'v'], unit='m')])
    obs.header.stamp.sec = 3
    objects = LearningObjects(revision=2, input_features=['f', 'g'])
    topics = {'/tli/observations': ('tli_msgs/msg/Observation', EVENT_QOS),
              '/tli/learning_objects': ('tli_msgs/msg/LearningObjects', LATCHED_QOS)}
    with BagWriter(path, topics) as bag:
        bag.write('/tli/observations', 10, serialize_message(obs))
        bag.write('/tli/learning_objects', 20, serialize_message(objects))
        assert bag.counts == {'/tli/observations': 1, '/tli/learning_objects': 1}


def test_round_trip_with_rosbags(tmp_path):
    path = tmp_path / 'bag'
    _write(path)
    store = build_typestore()
    with Reader(path) as reader:
        assert reader.message_count == 2
        conns = {c.topic: c for c in reader.connections}
        assert conns['/tli/observations'].msgtype == 'tli_msgs/msg/Observation'
        assert conns['/tli/learning_objects'].ext.offered_qos_profiles[0].durability.name == \
            'TRANSIENT_LOCAL'
        decoded = {c.topic: store.deserialize_cdr(raw, c.msgtype)
                   for c, _, raw in reader.messages()}
    assert decoded['/tli/observations'].episode_id == 'ep-1'
    assert list(decoded['/tli/observations'].features[0].values) == [1.5, -2.0]
    assert list(decoded['/tli/learning_objects'].input_features) == ['f', 'g']
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'mcap' and meta['message_count'] == 2


def test_mcap_layout_is_rosbag2s(tmp_path):
    path = tmp_path / 'bag'
    _write(path)
    mcap_file = next(path.glob('*.mcap'))
    with mcap_file.open('rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
    schemas = {s.name: s for s in summary.schemas.values()}
    assert schemas['tli_msgs/msg/Observation'].encoding == 'ros2msg'
    assert 'MSG: tli_msgs/Feature' in schemas['tli_msgs/msg/Observation'].data.decode()
    for channel in summary.channels.values():
        assert channel.message_encoding == 'cdr'
        assert 'offered_qos_profiles' in channel.metadata
    msgs = list(read_ros2_messages(str(mcap_file)))
    assert msgs[0].ros_msg.features[0].unit == 'm'


def test_type_hash_is_the_one_ros_generated():
    store = build_typestore()
    assert type_hash('tli_msgs/msg/Observation', store).startswith('RIHS01_')
    assert type_hash('std_msgs/msg/Header', get_typestore(Stores.ROS2_JAZZY)) == \
        'RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01'


def test_writing_an_undeclared_topic_or_a_closed_bag_fails_clearly(tmp_path):
    bag = BagWriter(tmp_path / 'bag', {'/a': ('tli_msgs/msg/Observation', EVENT_QOS)})
    with pytest.raises(RuntimeError, match='not open'):
        bag.write('/a', 1, b'')
    with bag:
        with pytest.raises(KeyError, match='/b'):
            bag.write('/b', 1, b'')
    with pytest.raises(Exception, match='exists'):
        BagWriter(tmp_path / 'bag', {}).open()


def test_every_interface_opens_from_the_bag_alone(tmp_path):
    """Readers that know only what the bag holds parse every connection's definition text
    (rosbags' AnyReader, as `ros2 bag` or Foxglove would) and decode a message of every
    tli_msgs type (mcap's ros2 decoder, byte-compatible with Fast CDR)."""
    import importlib

    from rosbags.highlevel import AnyReader

    msgs = importlib.import_module('tli_msgs.msg')
    store = build_typestore()
    types = sorted(t for t in store.fielddefs if t.startswith('tli_msgs/msg/'))
    assert len(types) > 20
    topics = {f'/t{i}': (t, EVENT_QOS) for i, t in enumerate(types)}
    with BagWriter(tmp_path / 'bag', topics) as bag:
        for topic, (msgtype, _) in topics.items():
            bag.write(topic, 1, serialize_message(getattr(msgs, msgtype.split('/')[-1])()))
    with AnyReader([tmp_path / 'bag']) as reader:
        assert sorted(c.msgtype for c in reader.connections) == types
    mcap_file = next((tmp_path / 'bag').glob('*.mcap'))
    decoded = {m.schema.name for m in read_ros2_messages(str(mcap_file))}
    assert sorted(decoded) == types


# --- crash safety, splitting, compression, recovery ----------------------------------------

WRITER = """
import sys, time
from rclpy.serialization import serialize_message
from tli_common.bag_writer import BagWriter
from tli_common.qos import EVENT_QOS
from tli_msgs.msg import Feature, Observation
bag = BagWriter(sys.argv[1], {'/tli/observations': ('tli_msgs/msg/Observation', EVENT_QOS),
                              '/tli/quiet': ('tli_msgs/msg/Observation', EVENT_QOS)},
                chunk_size=int(sys.argv[2]), monotonic=True)
bag.open()
for i in range(10**9):
    obs = Observation(episode_id=f'ep-{i}', features=[Feature(name='f', values=[float(i)])])
    bag.write('/tli/observations', 1_000_000 + i, serialize_message(obs))
    if i % 7 == 0:       # another topic, received earlier than the last one written
        bag.write('/tli/quiet', 1_000_000 + i - 30, serialize_message(obs))
    if i % 50 == 49:
        bag.flush()
        print(i + 1, flush=True)       # durable from here on
    time.sleep(0.0002)
"""


def _episodes(path, topic='/tli/observations'):
    store = build_typestore()
    with Reader(path) as reader:
        return [store.deserialize_cdr(raw, c.msgtype).episode_id
                for c, _, raw in reader.messages() if c.topic == topic]


@pytest.mark.parametrize('chunk_size', [1 << 20, 4096])
def test_a_writer_killed_mid_run_leaves_a_bag_every_reader_opens(tmp_path, chunk_size):
    """kill -9 at an arbitrary moment (between flushes, with a chunk in progress, or while a
    full chunk is written): rosbags, mcap and AnyReader open the bag as it is and hold every
    message flushed before the kill, in order, without a repair step."""
    import signal
    import sys

    from rosbags.highlevel import AnyReader

    path = tmp_path / 'bag'
    proc = subprocess.Popen([sys.executable, '-c', WRITER, str(path), str(chunk_size)],
                            stdout=subprocess.PIPE, text=True)
    flushed = 0
    for line in proc.stdout:
        flushed = int(line)
        if flushed >= 1000:
            break
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    episodes = _episodes(path)
    assert len(episodes) >= flushed
    assert episodes == [f'ep-{i}' for i in range(len(episodes))]
    quiet = _episodes(path, '/tli/quiet')
    assert quiet == [f'ep-{i}' for i in range(0, len(episodes), 7)][:len(quiet)]
    mcap_file = path / 'bag_0.mcap'
    with mcap_file.open('rb') as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == len(episodes) + len(quiet)
    with AnyReader([path]) as reader:
        assert {c.topic for c in reader.connections} >= {'/tli/observations'}
        assert sum(1 for _ in reader.messages()) == len(episodes) + len(quiet)
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['message_count'] >= flushed        # kept current at every flush
    assert {t['topic_metadata']['name'] for t in meta['topics_with_message_count']} == \
        {'/tli/observations', '/tli/quiet'}


def test_metadata_text_is_what_pyyamls_safe_dumper_writes(tmp_path):
    """The fast (libyaml) emitter must not change a character of metadata.yaml."""
    bag = BagWriter(tmp_path / 'bag', {'/a': ('tli_msgs/msg/Observation', EVENT_QOS),
                                       '/b': ('tli_msgs/msg/Observation', LATCHED_QOS)})
    bag.open()
    bag.close()
    text = (tmp_path / 'bag' / 'metadata.yaml').read_text()
    assert text == yaml.safe_dump(yaml.safe_load(text), default_flow_style=False,
                                  sort_keys=False)


def test_an_opened_bag_without_messages_is_a_bag(tmp_path):
    bag = BagWriter(tmp_path / 'bag', {'/a': ('tli_msgs/msg/Observation', EVENT_QOS)})
    bag.open()                        # never closed: as if the recorder died at once
    with Reader(tmp_path / 'bag') as reader:
        assert reader.message_count == 0 and [c.topic for c in reader.connections] == ['/a']


def _observations(bag, n, start=0, step=1):
    for i in range(start, start + n):
        obs = Observation(episode_id=f'ep-{i}', features=[Feature(name='f', values=[1.0] * 6)])
        bag.write('/tli/observations', 1_000_000_000 + i * step, serialize_message(obs))


def test_split_by_size_and_by_duration(tmp_path):
    topics = {'/tli/observations': ('tli_msgs/msg/Observation', EVENT_QOS)}
    with BagWriter(tmp_path / 'size', topics, chunk_size=2048, max_bag_size=8192) as bag:
        _observations(bag, 600)
    files = sorted((tmp_path / 'size').glob('*.mcap'))
    assert len(files) > 3
    meta = yaml.safe_load((tmp_path / 'size' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    assert meta['relative_file_paths'] == [f'size_{i}.mcap' for i in range(len(files))]
    assert sum(f['message_count'] for f in meta['files']) == meta['message_count'] == 600
    assert _episodes(tmp_path / 'size') == [f'ep-{i}' for i in range(600)]
    # 10 s of messages, 0.1 s apart, split every 3 s: files of 3, 3, 3 and 1 s
    with BagWriter(tmp_path / 'time', topics, max_bag_duration_s=3.0) as bag:
        _observations(bag, 100, step=100_000_000)
    meta = yaml.safe_load((tmp_path / 'time' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    assert [f['message_count'] for f in meta['files']] == [30, 30, 30, 10]
    assert _episodes(tmp_path / 'time') == [f'ep-{i}' for i in range(100)]


def test_zstd_chunk_compression(tmp_path):
    topics = {'/tli/observations': ('tli_msgs/msg/Observation', EVENT_QOS)}
    with BagWriter(tmp_path / 'plain', topics) as bag:
        _observations(bag, 2000)
    with BagWriter(tmp_path / 'zstd', topics, compression='zstd') as bag:
        _observations(bag, 2000)
    with (tmp_path / 'zstd' / 'zstd_0.mcap').open('rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert chunks and all(c.compression == 'zstd' for c in chunks)
    assert (tmp_path / 'zstd' / 'zstd_0.mcap').stat().st_size < \
        (tmp_path / 'plain' / 'plain_0.mcap').stat().st_size / 3
    assert _episodes(tmp_path / 'zstd') == [f'ep-{i}' for i in range(2000)]
    with pytest.raises(ValueError, match='compression'):
        BagWriter(tmp_path / 'x', topics, compression='lz5')


def test_recover_a_bag_another_writer_left_truncated(tmp_path):
    """rosbags' own writer (another writer) killed: its file cut at arbitrary offsets, the
    metadata never written. `recover` rebuilds index and metadata; the bag then holds every
    message of the chunks before the cut, and a longer cut never holds fewer."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tli_common.bag_recovery import recover

    source = tmp_path / 'source'
    store = build_typestore()
    with Writer(source, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/tli/observations', 'tli_msgs/msg/Observation',
                                     typestore=store)
        for i in range(20000):    # about 4 MB: chunks of 1 MB, the cuts tear one
            obs = Observation(episode_id=f'ep-{i}',
                              features=[Feature(name='f', values=[float(i)] * 6)])
            writer.write(conn, 1_000 + i, serialize_message(obs))
    data = (source / 'source.mcap').read_bytes()
    held = []
    for cut in (len(data) // 2, 2 * len(data) // 3, len(data) - 100):
        bag = tmp_path / f'cut_{cut}'
        bag.mkdir()
        (bag / 'cut_0.mcap').write_bytes(data[:cut])
        with pytest.raises(Exception):
            Reader(bag).open()                       # no metadata, no footer
        results = recover(bag)
        assert results[0].rewritten and results[0].error
        assert (bag / 'cut_0.mcap.orig').read_bytes() == data[:cut]
        episodes = _episodes(bag)
        assert episodes == [f'ep-{i}' for i in range(len(episodes))]
        assert results[0].messages == len(episodes)
        held.append(len(episodes))
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']
        topic = meta['topics_with_message_count'][0]
        assert topic['topic_metadata']['type'] == 'tli_msgs/msg/Observation'
        assert topic['message_count'] == len(episodes) == meta['message_count']
    assert 0 < held[0] <= held[1] < held[2] == 20000   # the last cut tore the summary only
    # a whole bag is left as it is
    results = recover(source)
    assert not results[0].rewritten and results[0].messages == 20000
