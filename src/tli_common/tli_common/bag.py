"""rosbag2 recording with MCAP storage: serialized CDR messages in, a bag `ros2 bag` reads out.

Layout as rosbag2 writes it: a directory with `<name>_0.mcap` (and `_1`, ... when split; profile
ros2, schema encoding ros2msg with the full definition text, message encoding cdr,
offered_qos_profiles and topic_type_hash per channel) and `metadata.yaml`. Type definitions of
custom packages (tli_msgs) are read from their installed share directories; the RIHS01 type
hashes come from the packages' type-description files.

Crash safety (`BagWriter`): the MCAP file is valid at every moment a process can be killed. The
mcap library's writer builds the records into a buffer; `flush` (the recorder calls it on a
period, and the writer itself whenever a chunk's worth is pending) writes the buffer and a
provisional end (DataEnd and a Footer without summary, which the MCAP specification allows)
with one positioned write over the previous provisional end. A bag whose recorder was killed
therefore opens with rosbags, the mcap library and `ros2 bag info` as it is (the readers scan
it, there is no index) and holds everything up to the last flush; `metadata.yaml` is written
when the bag opens and rewritten (atomically) at every flush. Closing writes the summary and the
indexes, as any MCAP writer does. `recover` rebuilds the index and the metadata of a bag that
another writer left truncated (no footer, a torn last record).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
import dataclasses
import json
import os
import pathlib
from typing import Any

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import get_typestore, get_types_from_msg, Stores
from rosbags.typesys.store import Typestore
import yaml

MCAP_MAGIC = b'\x89MCAP0\r\n'
METADATA_VERSION = 9            # rosbag2's metadata.yaml version in Jazzy
COMPRESSION = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD}


def _share(package: str) -> pathlib.Path | None:
    try:
        return pathlib.Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError):
        return None


def build_typestore(packages: Iterable[str] = ('tli_msgs',)) -> Typestore:
    """ROS 2 Jazzy's standard types plus every .msg of the given installed packages."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for package in packages:
        share = _share(package)
        if share is None:
            raise FileNotFoundError(f'package {package!r} is not installed (AMENT_PREFIX_PATH)')
        for path in sorted((share / 'msg').glob('*.msg')):
            types.update(get_types_from_msg(path.read_text(), f'{package}/msg/{path.stem}'))
    store.register(types)
    return store


def type_hash(msgtype: str, store: Typestore) -> str:
    """The RIHS01 hash ROS computed for the type, falling back to the typestore's own."""
    package, kind, name = msgtype.split('/')
    share = _share(package)
    if share is not None:
        path = share / kind / f'{name}.json'
        if path.exists():
            for entry in json.loads(path.read_text()).get('type_hashes', []):
                if entry.get('type_name') == msgtype:
                    return entry['hash_string']
    return store.hash_rihs01(msgtype)


def to_bag_qos(profile: QoSProfile) -> Qos:
    zero = QosTime(sec=0, nsec=0)
    history = (QosHistory.KEEP_ALL if profile.history == HistoryPolicy.KEEP_ALL
               else QosHistory.KEEP_LAST)
    reliability = (QosReliability.RELIABLE if profile.reliability == ReliabilityPolicy.RELIABLE
                   else QosReliability.BEST_EFFORT)
    durability = (QosDurability.TRANSIENT_LOCAL
                  if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                  else QosDurability.VOLATILE)
    return Qos(history=history, depth=int(profile.depth), reliability=reliability,
               durability=durability, deadline=zero, lifespan=zero,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
               avoid_ros_namespace_conventions=False)


def qos_yaml(profiles: list[dict[str, Any]]) -> str:
    """offered_qos_profiles as rosbag2 (metadata version 9) writes them in a channel."""
    return yaml.safe_dump(profiles, default_flow_style=False, sort_keys=False).strip()


def qos_from_yaml(text: str) -> list[dict[str, Any]]:
    """A channel's offered_qos_profiles back (version 9 form); [] when unreadable."""
    try:
        profiles = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    if not isinstance(profiles, list) or not all(isinstance(p, dict) for p in profiles):
        return []
    return profiles


def _provisional_end() -> bytes:
    """DataEnd and a Footer without summary: the end of a valid, unindexed MCAP file."""
    builder = RecordBuilder()
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    return bytes(builder.end()) + MCAP_MAGIC


PROVISIONAL_END = _provisional_end()


class _CommittedFile:
    """The stream the mcap writer writes to: bytes are buffered until `commit`, which writes
    them and a valid end in one positioned write over the previous provisional end."""

    def __init__(self, path: pathlib.Path) -> None:
        self.path = path
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._committed = 0            # bytes of real content in the file
        self._pending = bytearray()

    def write(self, data: bytes) -> int:
        self._pending += data
        return len(data)

    def tell(self) -> int:
        return self._committed + len(self._pending)

    def flush(self) -> None:
        """The mcap writer's flush: nothing reaches the file before `commit`."""

    @property
    def pending(self) -> int:
        return len(self._pending)

    @property
    def size(self) -> int:
        return self._committed

    def commit(self, end: bytes = PROVISIONAL_END) -> None:
        data = bytes(self._pending) + end
        view = memoryview(data)
        offset = self._committed
        while view:
            written = os.pwrite(self._fd, view, offset)
            view, offset = view[written:], offset + written
        self._committed += len(self._pending)
        self._pending.clear()

    def close(self) -> None:
        """After the writer's finish(): the real end replaces the provisional one."""
        self.commit(b'')
        os.ftruncate(self._fd, self._committed)
        os.fsync(self._fd)
        os.close(self._fd)


@dataclasses.dataclass
class _Topic:
    name: str
    msgtype: str
    qos_profiles: list[dict[str, Any]]     # as metadata version 9 holds them
    type_hash: str
    count: int = 0


@dataclasses.dataclass
class _File:
    path: pathlib.Path
    start_ns: int = 0
    end_ns: int = 0
    count: int = 0

    def add(self, stamp_ns: int) -> None:
        self.start_ns = stamp_ns if self.count == 0 else min(self.start_ns, stamp_ns)
        self.end_ns = stamp_ns if self.count == 0 else max(self.end_ns, stamp_ns)
        self.count += 1


def bag_metadata(topics: Iterable[_Topic], files: Iterable[_File],
                 custom_data: Mapping[str, str] | None = None) -> dict[str, Any]:
    """rosbag2's metadata.yaml (version 9) for these topics and files. Chunk compression is
    the storage's own (the MCAP chunks say it): no compression_mode, as rosbag2 writes for
    its MCAP storage presets (compression_mode 'message' / 'file' would mean messages or
    files compressed outside the storage)."""
    topics, files = list(topics), list(files)
    counted = [f for f in files if f.count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    return {'rosbag2_bagfile_information': {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'relative_file_paths': [f.path.name for f in files],
        'duration': {'nanoseconds': max(0, end - start)},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.count for f in files),
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msgtype,
                                'serialization_format': 'cdr',
                                'offered_qos_profiles': t.qos_profiles,
                                'type_description_hash': t.type_hash},
             'message_count': t.count} for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': f.path.name,
                   'starting_time': {'nanoseconds_since_epoch': f.start_ns},
                   'duration': {'nanoseconds': max(0, f.end_ns - f.start_ns)},
                   'message_count': f.count} for f in files],
        'custom_data': dict(custom_data or {}),
        'ros_distro': os.environ.get('ROS_DISTRO') or 'jazzy',
    }}


# libyaml's emitter writes the same text as PyYAML's safe dumper, several times faster
# (metadata.yaml is rewritten at every flush)
_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


def write_metadata(directory: pathlib.Path, metadata: Mapping[str, Any]) -> None:
    """metadata.yaml, replaced atomically (a reader never sees half of it)."""
    text = yaml.dump(dict(metadata), Dumper=_DUMPER, default_flow_style=False, sort_keys=False)
    tmp = directory / 'metadata.yaml.tmp'
    tmp.write_text(text, encoding='utf-8')
    os.replace(tmp, directory / 'metadata.yaml')


class BagWriter:
    """Writes serialized messages of known topics to a new rosbag2 MCAP bag, crash-safe.

    ``flush`` makes everything written so far durable against the process being killed (the
    recorder calls it on a period); a chunk's worth of pending bytes is flushed at once.
    ``monotonic`` keeps log times non-decreasing in file order (a message given an earlier time
    than the one before it gets that one's): a reader of an unindexed file (the writer killed)
    reads in file order, and rosbags refuses such a file whose times go back. The recorder
    sets it (receive times of drained topics interleave); without it times are as given and
    the index, written on close or by `recover`, orders them.
    ``max_bag_size`` (bytes) and ``max_bag_duration_s`` split the bag into files as rosbag2's
    options of the same names do (0: no limit); ``compression`` 'zstd' compresses the MCAP
    chunks (what rosbag2's MCAP storage presets `zstd_fast` / `zstd_small` do; every MCAP
    reader decompresses them itself).
    """

    def __init__(self, path: str | pathlib.Path, topics: dict[str, tuple[str, QoSProfile]],
                 packages: Iterable[str] = ('tli_msgs',), chunk_size: int = 1 << 20,
                 compression: str = 'none', max_bag_size: int = 0,
                 max_bag_duration_s: float = 0.0, monotonic: bool = False) -> None:
        if compression not in COMPRESSION:
            raise ValueError(f'compression must be one of {sorted(COMPRESSION)}, got '
                             f'{compression!r}')
        if chunk_size < 1 or max_bag_size < 0 or not max_bag_duration_s >= 0:
            raise ValueError('chunk_size must be >= 1, max_bag_size and max_bag_duration_s '
                             '>= 0')
        self.path = pathlib.Path(path)
        self._wanted = dict(topics)
        self._packages = tuple(packages)
        self.chunk_size = int(chunk_size)
        self.compression = compression
        self.max_bag_size = int(max_bag_size)
        self.max_bag_duration_ns = int(max_bag_duration_s * 1e9)
        self.monotonic = bool(monotonic)
        self._writer: Writer | None = None
        self._stream: _CommittedFile | None = None
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, tuple[str, str]] = {}    # msgtype -> (encoding, definition)
        self._channels: dict[str, int] = {}
        self._files: list[_File] = []
        self._last_stamp = 0
        self._dirty = False
        self.counts: dict[str, int] = {t: 0 for t in self._wanted}

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    @property
    def files(self) -> list[pathlib.Path]:
        return [f.path for f in self._files]

    def open(self) -> None:
        store = build_typestore(self._packages)
        if self.path.exists():
            raise FileExistsError(f'bag directory {self.path} exists already')
        for topic, (msgtype, qos) in self._wanted.items():
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            self._schemas[msgtype] = ('ros2msg', msgdef)
            self._topics[topic] = _Topic(topic, msgtype, dump_qos_v9([to_bag_qos(qos)]),
                                         type_hash(msgtype, store))
        self.path.mkdir(parents=True)
        self._open_file()
        self._write_metadata()

    def _open_file(self) -> None:
        file = _File(self.path / f'{self.path.name}_{len(self._files)}.mcap')
        self._files.append(file)
        self._stream = _CommittedFile(file.path)
        self._writer = Writer(self._stream, chunk_size=self.chunk_size,
                              compression=COMPRESSION[self.compression])
        self._writer.start(profile='ros2', library='tli_common.bag')
        schema_ids = {}
        for msgtype, (encoding, definition) in self._schemas.items():
            schema_ids[msgtype] = self._writer.register_schema(msgtype, encoding,
                                                               definition.encode())
        self._channels = {
            topic: self._writer.register_channel(
                topic, 'cdr', schema_ids[t.msgtype],
                {'offered_qos_profiles': qos_yaml(t.qos_profiles),
                 'topic_type_hash': t.type_hash})
            for topic, t in self._topics.items()}
        # schemas and channels sit in the first chunk with a message; the file is valid now
        self._stream.commit()

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        if self._writer is None:
            raise RuntimeError(f'bag {self.path} is not open')
        if topic not in self._channels:
            raise KeyError(f'topic {topic!r} was not declared for bag {self.path}')
        stamp = int(timestamp_ns)
        if self.monotonic:
            stamp = max(stamp, self._last_stamp)
            self._last_stamp = stamp
        if self.max_bag_duration_ns and self._files[-1].count and \
                stamp - self._files[-1].start_ns >= self.max_bag_duration_ns:
            self._split()
        self._writer.add_message(self._channels[topic], log_time=stamp, data=bytes(data),
                                 publish_time=stamp)
        self._files[-1].add(stamp)
        self._topics[topic].count += 1
        self.counts[topic] += 1
        self._dirty = True
        if self._stream.pending >= self.chunk_size:
            self.flush()

    def flush(self) -> None:
        """Everything written so far into the file (with a valid end) and metadata.yaml."""
        if self._writer is None or not self._dirty:
            return
        self._writer.flush()      # the chunk in progress becomes a chunk record
        self._stream.commit()
        self._write_metadata()
        self._dirty = False
        if self.max_bag_size and self._stream.size >= self.max_bag_size:
            self._split()

    def _split(self) -> None:
        self._close_file()
        self._open_file()
        self._write_metadata()

    def _close_file(self) -> None:
        self._writer.finish()
        self._stream.close()
        self._writer = self._stream = None

    def _write_metadata(self) -> None:
        write_metadata(self.path, bag_metadata(self._topics.values(), self._files))

    def close(self) -> None:
        if self._writer is not None:
            self._close_file()
            self._write_metadata()


# --- recovery ------------------------------------------------------------------------------


@dataclasses.dataclass
class RecoveredFile:
    path: pathlib.Path
    messages: int
    rewritten: bool              # the file had no index and was rebuilt
    error: str = ''              # why reading stopped early ('' : the whole file was read)


def is_indexed(path: pathlib.Path) -> bool:
    """True when the file ends with an MCAP footer and magic that point to a summary (the
    index); False for a truncated file, and for one with a provisional end (no summary)."""
    size = path.stat().st_size
    end = 29 + len(MCAP_MAGIC)          # footer record (opcode, length, 20 bytes) and magic
    if size < len(MCAP_MAGIC) + end:
        return False
    with path.open('rb') as f:
        f.seek(-end, os.SEEK_END)
        tail = f.read()
    if not tail.endswith(MCAP_MAGIC) or tail[0] != 0x02:
        return False
    summary_start = int.from_bytes(tail[9:17], 'little')
    return len(MCAP_MAGIC) < summary_start < size - end


def _records(path: pathlib.Path):
    """The readable records of a possibly truncated file, then the error that stopped it."""
    with path.open('rb') as f:
        try:
            yield from StreamReader(f, validate_crcs=True).records
        except Exception as exc:  # noqa: BLE001 - a torn record (EndOfFile, McapError,
            yield exc             # struct.error, ...): reading stops there


def recover_file(path: pathlib.Path, topics: dict[str, _Topic]) -> RecoveredFile:
    """Counts (into `topics`) what a file holds; a file without index (truncated, or with a
    provisional end) is rewritten with everything readable (schemas, channels, messages up to
    the first torn record), a summary and indexes; the original is kept beside it as
    ``<name>.orig``."""
    valid = is_indexed(path)
    writer = stream = None
    tmp = path.with_name(path.name + '.recovering')
    if not valid:
        tmp.unlink(missing_ok=True)
        stream = _CommittedFile(tmp)
        writer = Writer(stream, compression=CompressionType.NONE)
        writer.start(profile='ros2', library='tli_common.bag recover')
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[Channel, int]] = {}     # old id -> (channel, new id)
    new_schema: dict[int, int] = {}
    messages, error = 0, ''
    for record in _records(path):
        if isinstance(record, Exception):
            error = f'{type(record).__name__}: {record}' if str(record) else \
                type(record).__name__
            break
        if isinstance(record, Schema):
            schemas[record.id] = record
            if writer is not None and record.id not in new_schema:
                new_schema[record.id] = writer.register_schema(record.name, record.encoding,
                                                               record.data)
        elif isinstance(record, Channel):
            if record.id in channels:
                continue
            schema = schemas.get(record.schema_id)
            new_id = writer.register_channel(record.topic, record.message_encoding,
                                             new_schema.get(record.schema_id, 0),
                                             dict(record.metadata)) if writer else record.id
            channels[record.id] = (record, new_id)
            topics.setdefault(record.topic, _Topic(
                record.topic, schema.name if schema else '',
                qos_from_yaml(record.metadata.get('offered_qos_profiles', '')),
                record.metadata.get('topic_type_hash', '')))
        elif isinstance(record, Message) and record.channel_id in channels:
            channel, new_id = channels[record.channel_id]
            if writer is not None:
                writer.add_message(new_id, log_time=record.log_time, data=record.data,
                                   publish_time=record.publish_time, sequence=record.sequence)
            topics[channel.topic].count += 1
            messages += 1
    if writer is not None:
        writer.finish()
        stream.close()
        os.replace(path, path.with_name(path.name + '.orig'))
        os.replace(tmp, path)
    return RecoveredFile(path, messages, not valid, error if not valid else '')


def recover(bag: str | pathlib.Path) -> list[RecoveredFile]:
    """Make a bag whose writer died readable: every MCAP file of the directory (in name order,
    or the file given) checked and, without a valid end, rebuilt; metadata.yaml rebuilt from
    what the files hold. Raises FileNotFoundError when there is no MCAP file."""
    bag = pathlib.Path(bag)
    if not bag.exists():
        raise FileNotFoundError(f'no bag at {bag}')
    directory = bag if bag.is_dir() else bag.parent
    paths = sorted(directory.glob('*.mcap'), key=_file_order) if bag.is_dir() else [bag]
    if not paths:
        raise FileNotFoundError(f'no .mcap file in {bag}')
    topics: dict[str, _Topic] = {}
    results, files = [], []
    for path in paths:
        result = recover_file(path, topics)
        results.append(result)
        file = _File(path)
        for stamp in _stamps(path):
            file.add(stamp)
        files.append(file)
    write_metadata(directory, bag_metadata(topics.values(), files))
    return results


def _file_order(path: pathlib.Path) -> tuple[int, str]:
    stem = path.stem
    index = stem.rsplit('_', 1)[-1]
    return (int(index), stem) if index.isdigit() else (-1, stem)


def _stamps(path: pathlib.Path):
    for record in _records(path):
        if isinstance(record, Exception):
            return
        if isinstance(record, Message):
            yield record.log_time
