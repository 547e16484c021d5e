"""The bag writer round trip, checked with two independent readers (rosbags and mcap)."""

import pathlib

import pytest
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
from tli_common.bag import BagWriter, build_typestore, type_hash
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
