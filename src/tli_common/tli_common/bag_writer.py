"""rosbag2 recording with MCAP storage: serialized CDR messages in, a bag `ros2 bag` reads out
(the layout: `tli_common.bag_format`).

Crash safety (`BagWriter`): the MCAP file is valid at every moment a process can be killed. The
mcap library's writer builds the records into a buffer; `flush` (the recorder calls it on a
period, and the writer itself whenever a chunk's worth is pending) writes the buffer and a
provisional end (DataEnd and a Footer without summary, which the MCAP specification allows)
with one positioned write over the previous provisional end. A bag whose recorder was killed
therefore opens with rosbags, the mcap library and `ros2 bag info` as it is (the readers scan
it, there is no index) and holds everything up to the last flush; `metadata.yaml` is written
when the bag opens and rewritten (atomically) at every flush. Closing writes the summary and the
indexes, as any MCAP writer does.
"""

from __future__ import annotations

from collections.abc import Iterable
import os
import pathlib

from mcap.writer import Writer
from rclpy.qos import QoSProfile
from rosbags.rosbag2.metadata import dump_qos_v9

from tli_common.bag_format import (bag_metadata, build_typestore, COMPRESSION, FileInfo,
                                   PROVISIONAL_END, qos_yaml, to_bag_qos, TopicInfo, type_hash,
                                   write_metadata)


class CommittedFile:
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
        self._stream: CommittedFile | None = None
        self._topics: dict[str, TopicInfo] = {}
        self._schemas: dict[str, tuple[str, str]] = {}    # msgtype -> (encoding, definition)
        self._channels: dict[str, int] = {}
        self._files: list[FileInfo] = []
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
            self._topics[topic] = TopicInfo(topic, msgtype, dump_qos_v9([to_bag_qos(qos)]),
                                         type_hash(msgtype, store))
        self.path.mkdir(parents=True)
        self._open_file()
        self._write_metadata()

    def _open_file(self) -> None:
        file = FileInfo(self.path / f'{self.path.name}_{len(self._files)}.mcap')
        self._files.append(file)
        self._stream = CommittedFile(file.path)
        self._writer = Writer(self._stream, chunk_size=self.chunk_size,
                              compression=COMPRESSION[self.compression])
        self._writer.start(profile='ros2', library='tli_common.bag_writer')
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
