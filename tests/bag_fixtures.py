"""Bags written by other writers, for the reading layer's and replay's tests.

Each maker writes a bag with an official writer (the `mcap` library, `rosbags`) into a folder of
the test's and returns what it wrote: a list of `Written` in write order. Tests compare what a
reader or a subscriber got with this list, never with a count the reading layer made.
"""

from __future__ import annotations

import dataclasses
import pathlib
import shutil

from mcap.writer import CompressionType, IndexType, Writer as McapWriter
from rclpy.serialization import serialize_message
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer as Rosbag2Writer
from rosbags.typesys import get_typestore, get_types_from_msg, Stores
from std_msgs.msg import Int32, String
import yaml

T0 = 1_750_000_000_000_000_000          # the first message [ns]
STEP = 20_000_000                       # 50 Hz
DEFINITIONS = {'std_msgs/msg/String': 'string data', 'std_msgs/msg/Int32': 'int32 data',
               'foo_msgs/msg/Bar': 'int32 value'}


@dataclasses.dataclass(frozen=True)
class Written:
    topic: str
    msgtype: str
    stamp: int
    data: bytes


def messages(n: int = 60, t0: int = T0, step: int = STEP, uninstalled: bool = False
             ) -> list[Written]:
    """n messages alternating on /chatter (String) and /count (Int32), one every `step`;
    with `uninstalled`, every third on /foo of a type this installation lacks."""
    out = []
    for k in range(n):
        stamp = t0 + k * step
        if uninstalled and k % 3 == 2:
            out.append(Written('/foo', 'foo_msgs/msg/Bar', stamp,
                               b'\x00\x01\x00\x00' + k.to_bytes(4, 'little')))
        elif k % 2 == 0:
            out.append(Written('/chatter', 'std_msgs/msg/String', stamp,
                               bytes(serialize_message(String(data=f'hello {k}')))))
        else:
            out.append(Written('/count', 'std_msgs/msg/Int32', stamp,
                               bytes(serialize_message(Int32(data=k)))))
    return out


def _qos_yaml(reliable: bool = True, latched: bool = False, depth: int = 10) -> str:
    """offered_qos_profiles as rosbag2 (Jazzy) writes them into a channel."""
    never = {'sec': 9223372036, 'nsec': 854775807}
    return yaml.safe_dump([{
        'history': 'keep_last', 'depth': depth,
        'reliability': 'reliable' if reliable else 'best_effort',
        'durability': 'transient_local' if latched else 'volatile', 'deadline': never,
        'lifespan': never, 'liveliness': 'automatic', 'liveliness_lease_duration': never,
        'avoid_ros_namespace_conventions': False}], sort_keys=False)


def write_mcap(path: pathlib.Path, written: list[Written], *, chunked: bool = True,
               compression: str = 'zstd', summary: bool = True, message_index: bool = True,
               chunk_size: int = 1 << 20, qos: bool = True,
               channel_order: list[tuple[str, str]] = ()) -> list[Written]:
    """One MCAP file with the mcap library's writer, as rosbag2 lays it out (profile ros2,
    ros2msg schemas, cdr), in any of its forms; channels registered in `channel_order` first
    (so that two files number the same topic differently)."""
    kinds = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
             'lz4': CompressionType.LZ4}
    index = IndexType.ALL if message_index else IndexType.ALL & ~IndexType.MESSAGE
    with path.open('wb') as f:
        writer = McapWriter(f, chunk_size=chunk_size, compression=kinds[compression],
                            use_chunking=chunked,
                            index_types=index if summary else IndexType.NONE,
                            repeat_channels=summary, repeat_schemas=summary,
                            use_statistics=summary, use_summary_offsets=summary)
        writer.start(profile='ros2', library='test writer')
        schemas: dict[str, int] = {}
        channels: dict[tuple[str, str], int] = {}
        first = [Written(topic, msgtype, -1, b'') for topic, msgtype in channel_order]
        for w in first + written:
            if w.msgtype not in schemas:
                schemas[w.msgtype] = writer.register_schema(
                    w.msgtype, 'ros2msg', DEFINITIONS[w.msgtype].encode())
            if (w.topic, w.msgtype) not in channels:
                channels[(w.topic, w.msgtype)] = writer.register_channel(
                    w.topic, 'cdr', schemas[w.msgtype],
                    {'offered_qos_profiles': _qos_yaml()} if qos else {})
            if w.stamp < 0:          # registered only
                continue
            writer.add_message(channels[(w.topic, w.msgtype)], log_time=w.stamp,
                               publish_time=w.stamp, data=w.data)
        writer.finish()
    return written


def write_mcap_ros2(path: pathlib.Path, written: list[Written], compression: str = 'zstd',
                    chunk_size: int = 1 << 20) -> list[Written]:
    """One MCAP file with mcap-ros2-support's writer, which encodes each message itself from
    the schema text (its bytes are rclpy's for the same values)."""
    from mcap_ros2.writer import Writer as Ros2Writer

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(DEFINITIONS['foo_msgs/msg/Bar'], 'foo_msgs/msg/Bar'))
    kinds = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
             'lz4': CompressionType.LZ4}
    with path.open('wb') as f:
        writer = Ros2Writer(f, chunk_size=chunk_size, compression=kinds[compression])
        schemas = {}
        for w in written:
            if w.msgtype not in schemas:
                schemas[w.msgtype] = writer.register_msgdef(w.msgtype, DEFINITIONS[w.msgtype])
            value = store.deserialize_cdr(w.data, w.msgtype)
            fields = {name: getattr(value, name) for name in value.__dataclass_fields__
                      if not name.startswith('__')}
            writer.write_message(w.topic, schemas[w.msgtype], fields, log_time=w.stamp,
                                 publish_time=w.stamp)
        writer.finish()
    return written


def _rosbags_qos(reliable: bool = True, latched: bool = False) -> list[Qos]:
    never = QosTime(0, 0)
    return [Qos(QosHistory.KEEP_LAST, 10,
                QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
                QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
                never, never, QosLiveliness.AUTOMATIC, never, False)]


def write_rosbags(path: pathlib.Path, written: list[Written], storage: str = 'mcap',
                  compression: str = 'none') -> list[Written]:
    """A rosbag2 directory (metadata.yaml and one file) with rosbags' writer; `compression`
    'file' or 'message' as rosbag2's older zstd compression modes."""
    from rosbags.rosbag2 import enums

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(DEFINITIONS['foo_msgs/msg/Bar'], 'foo_msgs/msg/Bar'))
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    bag = Rosbag2Writer(path, version=9, storage_plugin=plugin)
    if compression != 'none':
        bag.set_compression(enums.CompressionMode[compression.upper()],
                            enums.CompressionFormat.ZSTD)
    with bag:
        connections = {}
        for w in written:
            if (w.topic, w.msgtype) not in connections:
                connections[(w.topic, w.msgtype)] = bag.add_connection(
                    w.topic, w.msgtype, typestore=store, offered_qos_profiles=_rosbags_qos())
            bag.write(connections[(w.topic, w.msgtype)], w.stamp, w.data)
    return written


def write_split(path: pathlib.Path, written: list[Written], files: int = 3,
                metadata: bool = True) -> list[Written]:
    """A rosbag2 directory split into `files` MCAP files (``<name>_<n>.mcap``), each written by
    the mcap library, with a metadata.yaml as rosbag2 writes one (or none, as a recorder that
    died or a copy leaves it)."""
    path.mkdir(parents=True)
    size = -(-len(written) // files)
    parts = [written[k:k + size] for k in range(0, len(written), size)]
    names = []
    for k, part in enumerate(parts):
        name = f'{path.name}_{k}.mcap'
        order = sorted({(w.topic, w.msgtype) for w in written}, reverse=k % 2 == 1)
        write_mcap(path / name, part, compression='zstd' if k % 2 else 'lz4',
                   channel_order=order)
        names.append(name)
    if metadata:
        write_metadata(path, names, written)
    return written


def write_metadata(path: pathlib.Path, names: list[str], written: list[Written],
                   start: int | None = None, qos: dict[str, str] | None = None) -> None:
    """metadata.yaml (version 9) describing `written` in the files `names`."""
    stamps = [w.stamp for w in written]
    begin = min(stamps) if start is None else start
    topics: dict[tuple[str, str], int] = {}
    for w in written:
        topics[(w.topic, w.msgtype)] = topics.get((w.topic, w.msgtype), 0) + 1
    info = {
        'version': 9, 'storage_identifier': 'mcap', 'relative_file_paths': names,
        'duration': {'nanoseconds': max(stamps) - begin},
        'starting_time': {'nanoseconds_since_epoch': begin}, 'message_count': len(written),
        'topics_with_message_count': [
            {'topic_metadata': {'name': topic, 'type': msgtype, 'serialization_format': 'cdr',
                                'offered_qos_profiles': (qos or {}).get(topic, _qos_yaml()),
                                'type_description_hash': ''},
             'message_count': n} for (topic, msgtype), n in topics.items()],
        'compression_format': '', 'compression_mode': '', 'files': [], 'custom_data': {},
        'ros_distro': 'jazzy'}
    (path / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info},
                                                       sort_keys=False))


def write_disagreeing(path: pathlib.Path, written: list[Written]) -> list[Written]:
    """A rosbag2 directory whose metadata.yaml disagrees with its file as rosbag2's own test
    bags do: other offered QoS than the channels recorded, and a starting time after the first
    messages."""
    path.mkdir(parents=True)
    write_mcap(path / f'{path.name}_0.mcap', written)
    later = written[len(written) // 3].stamp
    write_metadata(path, [f'{path.name}_0.mcap'], written, start=later, qos={
        w.topic: _qos_yaml(reliable=False, depth=1) for w in written})
    return written


def single_file(directory: pathlib.Path) -> pathlib.Path:
    """The one storage file of a rosbag2 directory, moved out of it (as users share them)."""
    files = sorted(p for p in directory.iterdir() if p.suffix in ('.mcap', '.db3'))
    assert len(files) == 1, files
    target = directory.parent / files[0].name
    shutil.move(str(files[0]), target)
    shutil.rmtree(directory)
    return target
