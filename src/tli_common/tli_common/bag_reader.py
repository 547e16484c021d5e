"""Reading any bag: one layer for every reader in the project (replay, `tli_bag info`, rebuild).

``BagReader(path)`` opens what ``ros2 bag play`` and the official readers open:

* a rosbag2 directory with MCAP or sqlite3 storage, one file or split into several, with a
  ``metadata.yaml`` or without one (then the storage files found in it, in split order);
* a single ``.mcap`` file (rosbag2's, the mcap writers', rosbags') or a single ``.db3`` file.

MCAP files are read with the mcap library: chunked or not, zstd or lz4 chunks, with a summary and
message indexes or without them (a file without a summary is read linearly; one whose writer died
is read up to its last whole record). sqlite3 files are read with rosbags. Whole files compressed
outside the storage (rosbag2's ``compression_mode: file``) are decompressed into a temporary
directory first, and messages compressed one by one (``compression_mode: message``) as they are
read.

Everything the reader reports (connections, message counts, start and end) comes from the files,
never from ``metadata.yaml``: that file is used only for the order of the files and for how they
were compressed, and where it disagrees with the files (another start time, other counts, another
storage, files missing or not listed) `notes` says so in words a user can act on.

`messages` yields (connection, log time [ns], serialized bytes) in log-time order over all files;
`stamps` yields (connection, log time) without the data (read from the message indexes where a
file has them), for counting a time range or sizing a publisher's history.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
import dataclasses
import heapq
import os
import pathlib
import tempfile
from typing import Any

MCAP_MAGIC = b'\x89MCAP0\r\n'
SQLITE_MAGIC = b'SQLite format 3\x00'
ZSTD_MAGIC = b'\x28\xb5\x2f\xfd'
ROS1_MAGIC = b'#ROSBAG V2.0'
STORAGE_SUFFIXES = ('.mcap', '.db3')
SERVICE_EVENT_SUFFIX = '/_service_event'


class BagError(Exception):
    """The path is no bag this layer can read; the message says why and what to do."""


@dataclasses.dataclass
class Connection:
    """One topic with one type in the bag (over every file that holds it)."""

    id: int
    topic: str
    msgtype: str                          # '' when the file names no type
    serialization_format: str             # 'cdr' for ROS 2 messages
    offered_qos: list                     # rosbags.interfaces.Qos, as recorded
    type_hash: str = ''
    msgdef: str = ''                      # the definition text the file carries ('' none)
    msgdef_encoding: str = ''             # 'ros2msg', 'ros2idl', ...
    count: int = 0

    @property
    def is_service_event(self) -> bool:
        """A service's event topic, as rosbag2 records services (listed apart by info)."""
        return self.topic.endswith(SERVICE_EVENT_SUFFIX) and self.msgtype.endswith('_Event')


@dataclasses.dataclass
class StorageFile:
    """One storage file of the bag, as read."""

    path: pathlib.Path                    # the file as it is on disk
    storage: str                          # 'mcap' or 'sqlite3'
    size: int                             # [bytes] on disk
    count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    indexed: bool = True                  # mcap: a summary with chunk indexes; sqlite3: always
    error: str = ''                       # why reading stops early ('': the whole file reads)


@dataclasses.dataclass
class _Channel:
    """A channel (mcap) or topic row (sqlite3) of one file."""

    topic: str
    msgtype: str
    serialization_format: str
    offered_qos: list
    type_hash: str
    msgdef: str
    msgdef_encoding: str
    count: int = 0


def _qos(text: Any) -> list:
    """Offered QoS profiles in any form rosbag2 wrote them (a YAML string, a list); [] when
    there are none or they cannot be read (the topic still plays, with a default QoS)."""
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.rosbag2.metadata import parse_qos
    if isinstance(text, bytes):
        text = text.decode('utf-8', 'replace')
    try:
        return parse_qos(text) if text else []
    except (ReaderError, KeyError, TypeError, ValueError, AttributeError):
        return []


def _sniff(path: pathlib.Path) -> str:
    """'mcap', 'sqlite3', 'zstd' (a compressed file), 'ros1' or '' from the file's first bytes."""
    with path.open('rb') as f:
        head = f.read(16)
    if head.startswith(MCAP_MAGIC):
        return 'mcap'
    if head.startswith(SQLITE_MAGIC):
        return 'sqlite3'
    if head.startswith(ZSTD_MAGIC):
        return 'zstd'
    if head.startswith(ROS1_MAGIC):
        return 'ros1'
    return ''


def split_order(path: pathlib.Path) -> tuple[int, str]:
    """Storage files in the order rosbag2 splits them (``<name>_<n>.mcap``)."""
    stem = path.name.split('.', 1)[0]
    index = stem.rsplit('_', 1)[-1]
    return (int(index), stem) if index.isdigit() else (-1, stem)


# --- one MCAP file -------------------------------------------------------------------------------


class _McapFile:
    """An MCAP file read with the mcap library. With a summary that indexes its chunks, messages
    are read chunk by chunk in log-time order; without one (a linear file, a writer that died)
    the file is scanned once when opened and then read front to back."""

    def __init__(self, path: pathlib.Path) -> None:
        from mcap.reader import make_reader

        self.path = path
        self._file = path.open('rb')
        self._reader = make_reader(self._file)
        self.channels: dict[int, _Channel] = {}
        self.count = 0
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.error = ''
        self.in_order = True
        self._summary = None
        self._linear_stamps: list[tuple[int, int]] | None = None   # (log time, channel id)
        try:
            summary = self._reader.get_summary()
        except Exception as err:  # noqa: BLE001 - a torn end: EndOfFile, McapError, struct.error
            summary, self.error = None, _describe(err)
        if summary is not None and summary.chunk_indexes and summary.statistics is not None:
            self._summary = summary
            self._index(summary)
        else:
            self._scan()

    @property
    def indexed(self) -> bool:
        return self._summary is not None

    def _channel(self, record, schemas: dict) -> _Channel:
        schema = schemas.get(record.schema_id)
        metadata = dict(record.metadata)
        return _Channel(topic=record.topic, msgtype=schema.name if schema else '',
                        serialization_format=record.message_encoding,
                        offered_qos=_qos(metadata.get('offered_qos_profiles', '')),
                        type_hash=metadata.get('topic_type_hash', ''),
                        msgdef=(schema.data.decode('utf-8', 'replace') if schema else ''),
                        msgdef_encoding=schema.encoding if schema else '')

    def _index(self, summary) -> None:
        for cid, record in summary.channels.items():
            self.channels[cid] = self._channel(record, summary.schemas)
        stats = summary.statistics
        for cid, n in stats.channel_message_counts.items():
            if cid in self.channels:
                self.channels[cid].count = int(n)
        self.count = int(stats.message_count)
        if self.count:
            self.start_ns, self.end_ns = int(stats.message_start_time), \
                int(stats.message_end_time)

    def _records(self):
        """Every readable record front to back; the error that stopped it is kept."""
        from mcap.stream_reader import StreamReader

        self._file.seek(0)
        try:
            yield from StreamReader(self._file, skip_magic=False).records
        except Exception as err:  # noqa: BLE001 - a torn or corrupt record ends the file here
            self.error = self.error or _describe(err)

    def _scan(self) -> None:
        from mcap.records import Channel, Header, Message, Schema

        schemas: dict[int, Any] = {}
        stamps: list[tuple[int, int]] = []
        last = None
        header = False
        self.error = ''
        for record in self._records():
            if isinstance(record, Header):
                header = True
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                if record.id not in self.channels:
                    self.channels[record.id] = self._channel(record, schemas)
            elif isinstance(record, Message):
                channel = self.channels.get(record.channel_id)
                if channel is None:
                    continue             # a message before its channel: no topic to give it
                channel.count += 1
                stamp = int(record.log_time)
                stamps.append((stamp, record.channel_id))
                if last is not None and stamp < last:
                    self.in_order = False
                last = stamp if last is None else max(last, stamp)
        if not header:
            raise ValueError(f'no header record after the magic ({self.error or "empty"})')
        self.count = len(stamps)
        if stamps:
            times = [t for t, _ in stamps]
            self.start_ns, self.end_ns = min(times), max(times)
        self._linear_stamps = stamps

    def messages(self, channel_ids: set[int], start: int | None, stop: int | None
                 ) -> Iterator[tuple[int, int, bytes]]:
        """(channel id, log time, data) of these channels in [start, stop), in time order."""
        if self._summary is not None:
            topics = sorted({self.channels[c].topic for c in channel_ids})
            for _, channel, message in self._reader.iter_messages(
                    topics=topics, starting_at=start, ending_before=stop, log_time_order=True):
                if channel.id in channel_ids:
                    yield channel.id, int(message.log_time), message.data
            return
        if self.in_order:
            yield from self._linear(channel_ids, start, stop)
            return
        # a linear file whose times go back: sorted in memory (a stable sort keeps file order
        # for equal times)
        yield from sorted(self._linear(channel_ids, start, stop), key=lambda m: m[1])

    def _linear(self, channel_ids, start, stop):
        from mcap.records import Message

        for record in self._records():
            if isinstance(record, Message) and record.channel_id in channel_ids:
                stamp = int(record.log_time)
                if (start is None or stamp >= start) and (stop is None or stamp < stop):
                    yield record.channel_id, stamp, record.data

    def stamps(self, channel_ids: set[int], start: int | None, stop: int | None
               ) -> Iterator[tuple[int, int]]:
        """(channel id, log time) of these channels in [start, stop), in no particular order:
        from the message indexes where the chunks have them, else from the chunks."""
        if self._summary is None:
            for stamp, cid in self._linear_stamps:
                if cid in channel_ids and (start is None or stamp >= start) and \
                        (stop is None or stamp < stop):
                    yield cid, stamp
            return
        from mcap.data_stream import ReadDataStream
        from mcap.records import Chunk, Message, MessageIndex
        from mcap.stream_reader import breakup_chunk, StreamReader

        for chunk in self._summary.chunk_indexes:
            if (start is not None and chunk.message_end_time < start) or \
                    (stop is not None and chunk.message_start_time >= stop):
                continue
            if chunk.message_index_offsets:
                for cid, offset in chunk.message_index_offsets.items():
                    if cid not in channel_ids:
                        continue
                    self._file.seek(offset)
                    index = next(StreamReader(self._file, skip_magic=True).records)
                    if not isinstance(index, MessageIndex):
                        raise BagError(f'{self.path.name}: no message index at offset {offset}')
                    for stamp, _ in index.records:
                        if (start is None or stamp >= start) and (stop is None or stamp < stop):
                            yield cid, int(stamp)
                continue
            self._file.seek(chunk.chunk_start_offset + 1 + 8)
            for record in breakup_chunk(Chunk.read(ReadDataStream(self._file))):
                if isinstance(record, Message) and record.channel_id in channel_ids:
                    stamp = int(record.log_time)
                    if (start is None or stamp >= start) and (stop is None or stamp < stop):
                        yield record.channel_id, stamp

    def close(self) -> None:
        self._file.close()


# --- one sqlite3 file ----------------------------------------------------------------------------


class _SqliteFile:
    """A rosbag2 sqlite3 file, read with rosbags (its topics table names the connections)."""

    indexed = True
    in_order = True

    def __init__(self, path: pathlib.Path) -> None:
        from rosbags.rosbag2.errors import ReaderError
        from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

        self.path = path
        self.error = ''
        self._storage = Sqlite3Reader(path)
        try:
            self._storage.open()
        except ReaderError as err:
            raise BagError(f'{path}: {err}') from None
        self._by_id = {c.id: c for c in self._storage.connections}
        self.channels: dict[int, _Channel] = {}
        for c in self._storage.connections:
            fmt = {'MSG': 'ros2msg', 'IDL': 'ros2idl'}.get(c.msgdef.format.name, '')
            self.channels[c.id] = _Channel(
                topic=c.topic, msgtype=c.msgtype,
                serialization_format=c.ext.serialization_format,
                offered_qos=list(c.ext.offered_qos_profiles), type_hash=c.digest or '',
                msgdef=c.msgdef.data if fmt else '', msgdef_encoding=fmt, count=int(c.msgcount))
        meta = self._storage.metadata
        self.count = int(meta.message_count)
        self.start_ns = int(meta.start_time) if self.count else None
        self.end_ns = int(meta.end_time) - 1 if self.count else None     # rosbags: last + 1
        wal = path.with_name(path.name + '-wal')
        if wal.exists() and wal.stat().st_size > 0:
            self.error = (f'{wal.name} holds writes not yet merged into the file (its recorder '
                          'did not close it); they are not read')

    def messages(self, channel_ids, start, stop):
        connections = [self._by_id[c] for c in channel_ids]
        for connection, stamp, data in self._storage.messages(connections, start, stop):
            yield connection.id, int(stamp), data

    def stamps(self, channel_ids, start, stop):
        ids = sorted(channel_ids)
        if not ids:
            return
        query = (f'SELECT topic_id, timestamp FROM messages WHERE topic_id IN '
                 f'({",".join("?" for _ in ids)})')
        args: list[int] = list(ids)
        if start is not None:
            query += ' AND timestamp >= ?'
            args.append(int(start))
        if stop is not None:
            query += ' AND timestamp < ?'
            args.append(int(stop))
        for cid, stamp in self._storage.dbconn.execute(query, args):
            yield int(cid), int(stamp)

    def close(self) -> None:
        self._storage.close()


def _describe(err: BaseException) -> str:
    text = str(err)
    return f'{type(err).__name__}: {text}' if text else type(err).__name__


# --- the bag -------------------------------------------------------------------------------------


class BagReader:
    """A bag of any layout this module reads (see the module docstring); a context manager.

    Attributes after opening: `kind` (what the path is, in words), `storage_id` (as found in
    the files), `files`, `connections`, `message_count`, `start_ns` / `end_ns` (None when the
    bag holds no message), `metadata` (metadata.yaml's content, or None), `ros_distro` and
    `notes` (what a user should know: what metadata.yaml got wrong, files read linearly or up
    to a torn record)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = pathlib.Path(path)
        self.notes: list[str] = []
        self.metadata: dict[str, Any] | None = None
        self.files: list[StorageFile] = []
        self.connections: list[Connection] = []
        self._readers: list[Any] = []
        self._map: list[dict[int, Connection]] = []     # per file: channel id -> connection
        self._tmp: tempfile.TemporaryDirectory | None = None
        self._message_compression = False
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    # --- opening ---------------------------------------------------------------------------------

    def _open(self) -> None:
        path = self.path
        if not path.exists():
            raise BagError(f'{path}: no such file or directory')
        if path.is_dir():
            paths = self._directory(path)
        else:
            self.kind = 'single file'
            paths = [path]
        opened = []
        for p in paths:
            opened.append(self._open_file(p))
        self._readers = opened
        self._unify()
        self._compare_metadata()

    def _directory(self, path: pathlib.Path) -> list[pathlib.Path]:
        meta_path = path / 'metadata.yaml'
        found = sorted((p for p in path.iterdir() if p.is_file() and (
            p.suffix in STORAGE_SUFFIXES or p.name.endswith(('.mcap.zstd', '.db3.zstd')))),
            key=split_order)
        if not meta_path.exists():
            if not found:
                raise BagError(f'{path}: no metadata.yaml and no .mcap or .db3 file: not a bag')
            self.kind = 'rosbag2 directory without metadata.yaml'
            self.notes.append(f'no metadata.yaml: read the {len(found)} storage file(s) found '
                              f'({", ".join(p.name for p in found)}); `tli_bag recover '
                              f'{path}` writes one')
            return found
        import yaml
        try:
            meta = yaml.safe_load(meta_path.read_text(encoding='utf-8'))
            info = meta['rosbag2_bagfile_information']
            listed = [path / pathlib.PurePath(name).name
                      for name in info.get('relative_file_paths') or []]
        except (yaml.YAMLError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as err:
            if not found:
                raise BagError(f'{meta_path}: unreadable ({_describe(err)}) and no storage '
                               'file beside it') from None
            self.kind = 'rosbag2 directory'
            self.notes.append(f'metadata.yaml is unreadable ({_describe(err)}): read the '
                              f'{len(found)} storage file(s) found; `tli_bag recover {path}` '
                              'rewrites it')
            return found
        self.kind = 'rosbag2 directory'
        self.metadata = info
        missing = [p.name for p in listed if not p.exists()]
        if missing:
            raise BagError(f'{path}: metadata.yaml lists {", ".join(missing)}, which '
                           f'{"is" if len(missing) == 1 else "are"} not there; `tli_bag recover '
                           f'{path}` rewrites metadata.yaml from the files present')
        extra = [p for p in found if p not in listed]
        if extra:
            self.notes.append(f'{", ".join(p.name for p in extra)} not listed in metadata.yaml: '
                              'read as well')
        mode = str(info.get('compression_mode') or '').lower()
        fmt = str(info.get('compression_format') or '')
        if mode not in ('', 'none', 'file', 'message'):
            raise BagError(f'{meta_path}: compression_mode {mode!r} is none of file, message')
        if mode in ('file', 'message') and fmt != 'zstd':
            raise BagError(f'{meta_path}: compression format {fmt!r} is not supported (zstd is)')
        self._message_compression = mode == 'message'
        return sorted(listed + extra, key=lambda p: (p not in listed, split_order(p)))

    def _decompressed(self, path: pathlib.Path) -> pathlib.Path:
        import zstandard
        if self._tmp is None:
            self._tmp = tempfile.TemporaryDirectory(prefix='tli_bag_')
        target = pathlib.Path(self._tmp.name) / (path.name[:-5] if path.name.endswith('.zstd')
                                                  else path.name + '.raw')
        with path.open('rb') as src, target.open('wb') as dst:
            try:
                zstandard.ZstdDecompressor().copy_stream(src, dst)
            except zstandard.ZstdError as err:
                raise BagError(f'{path}: not a readable zstd file ({err})') from None
        return target

    def _open_file(self, path: pathlib.Path):
        kind = _sniff(path)
        source = path
        if kind == 'zstd':
            source = self._decompressed(path)
            kind = _sniff(source)
        if kind == 'mcap':
            try:
                reader = _McapFile(source)
            except Exception as err:  # noqa: BLE001 - the mcap library's errors for a bad start
                raise BagError(f'{path}: not a readable MCAP file ({_describe(err)})') from None
            storage = 'mcap'
        elif kind == 'sqlite3':
            reader = _SqliteFile(source)
            storage = 'sqlite3'
        elif kind == 'ros1':
            raise BagError(f'{path}: a ROS 1 bag; convert it first (`rosbags-convert --src '
                           f'{path.name} --dst <folder>`)')
        else:
            raise BagError(f'{path}: neither an MCAP nor a sqlite3 file: not a bag')
        file = StorageFile(path=path, storage=storage, size=path.stat().st_size,
                           count=reader.count, start_ns=reader.start_ns, end_ns=reader.end_ns,
                           indexed=reader.indexed, error=reader.error)
        self.files.append(file)
        if reader.error:
            self.notes.append(f'{path.name}: read up to {reader.count} message(s), then '
                              f'{reader.error}' + ('; `tli_bag recover` rebuilds its index'
                                                   if storage == 'mcap' else ''))
        elif storage == 'mcap' and not reader.indexed:
            self.notes.append(f'{path.name}: no summary (index); read front to back')
        if not reader.in_order:
            self.notes.append(f'{path.name}: unindexed and its log times go back; its messages '
                              'are sorted in memory when read')
        return reader

    def _unify(self) -> None:
        by_key: dict[tuple[str, str, str], Connection] = {}
        for reader in self._readers:
            mapping: dict[int, Connection] = {}
            for cid, ch in reader.channels.items():
                key = (ch.topic, ch.msgtype, ch.serialization_format)
                connection = by_key.get(key)
                if connection is None:
                    connection = by_key[key] = Connection(
                        id=len(by_key) + 1, topic=ch.topic, msgtype=ch.msgtype,
                        serialization_format=ch.serialization_format,
                        offered_qos=list(ch.offered_qos), type_hash=ch.type_hash,
                        msgdef=ch.msgdef, msgdef_encoding=ch.msgdef_encoding)
                else:
                    connection.offered_qos += [q for q in ch.offered_qos
                                               if q not in connection.offered_qos]
                    connection.msgdef = connection.msgdef or ch.msgdef
                    connection.msgdef_encoding = connection.msgdef_encoding or \
                        ch.msgdef_encoding
                    connection.type_hash = connection.type_hash or ch.type_hash
                connection.count += ch.count
                mapping[cid] = connection
            self._map.append(mapping)
        self.connections = list(by_key.values())
        if self.metadata:
            # a topic whose file holds no QoS plays with the one metadata.yaml recorded
            recorded = {}
            for entry in self.metadata.get('topics_with_message_count') or []:
                topic = (entry or {}).get('topic_metadata') or {}
                recorded[topic.get('name')] = _qos(topic.get('offered_qos_profiles', ''))
            for connection in self.connections:
                if not connection.offered_qos and recorded.get(connection.topic):
                    connection.offered_qos = list(recorded[connection.topic])

    def _compare_metadata(self) -> None:
        info = self.metadata
        if not info:
            return
        try:
            start = int(info['starting_time']['nanoseconds_since_epoch'])
            duration = int(info['duration']['nanoseconds'])
            listed_count = int(info['message_count'])
            storage = str(info.get('storage_identifier', ''))
        except (KeyError, TypeError, ValueError):
            self.notes.append('metadata.yaml lacks start, duration or count; the files say '
                              'them')
            return
        if storage and storage != self.storage_id:
            self.notes.append(f'metadata.yaml says storage {storage!r}; the files are '
                              f'{self.storage_id}')
        if listed_count != self.message_count:
            self.notes.append(f'metadata.yaml counts {listed_count} message(s); the files hold '
                              f'{self.message_count}')
        if self.message_count and (start != self.start_ns or
                                   start + duration != self.end_ns):
            self.notes.append(f'metadata.yaml says {start} to {start + duration} ns; the '
                              f'messages run from {self.start_ns} to {self.end_ns} ns')
        counts: dict[str, int] = {}
        for c in self.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.count
        for entry in info.get('topics_with_message_count') or []:
            try:
                name = entry['topic_metadata']['name']
                listed = int(entry['message_count'])
            except (KeyError, TypeError, ValueError):
                continue
            if name in counts and counts[name] != listed:
                self.notes.append(f'{name}: metadata.yaml counts {listed}, the files hold '
                                  f'{counts[name]}')

    # --- what the bag holds -------------------------------------------------------------------

    @property
    def storage_id(self) -> str:
        return ', '.join(dict.fromkeys(f.storage for f in self.files)) or 'none'

    @property
    def message_count(self) -> int:
        return sum(f.count for f in self.files)

    @property
    def start_ns(self) -> int | None:
        return min((f.start_ns for f in self.files if f.start_ns is not None), default=None)

    @property
    def end_ns(self) -> int | None:
        return max((f.end_ns for f in self.files if f.end_ns is not None), default=None)

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns if self.start_ns is not None else 0

    @property
    def size(self) -> int:
        return sum(f.size for f in self.files)

    @property
    def ros_distro(self) -> str:
        return str((self.metadata or {}).get('ros_distro') or 'unknown')

    def _wanted(self, connections: Iterable[Connection] | None) -> list[set[int]]:
        chosen = None if connections is None else {c.id for c in connections}
        return [{cid for cid, c in mapping.items() if chosen is None or c.id in chosen}
                for mapping in self._map]

    def messages(self, connections: Iterable[Connection] | None = None,
                 start: int | None = None, stop: int | None = None
                 ) -> Iterator[tuple[Connection, int, bytes]]:
        """(connection, log time [ns], serialized message) of the given connections (all when
        None) with start <= log time < stop, in log-time order over every file (messages of
        equal time in file order)."""
        def stream(index: int, ids: set[int]):
            mapping = self._map[index]
            for n, (cid, stamp, data) in enumerate(self._readers[index].messages(ids, start,
                                                                                 stop)):
                yield stamp, index, n, mapping[cid], data

        streams = [stream(index, ids) for index, ids in enumerate(self._wanted(connections))
                   if ids]
        decompress = None
        if self._message_compression:
            import zstandard
            decompress = zstandard.ZstdDecompressor().decompressobj
        for stamp, _, _, connection, data in heapq.merge(*streams, key=lambda m: m[:3]):
            if decompress is not None:
                data = decompress().decompress(data)
            yield connection, stamp, data

    def stamps(self, connections: Iterable[Connection] | None = None,
               start: int | None = None, stop: int | None = None
               ) -> Iterator[tuple[Connection, int]]:
        """(connection, log time) of every message `messages` would yield, unordered, without
        reading the messages' data where the files index it."""
        for index, (reader, ids) in enumerate(zip(self._readers, self._wanted(connections))):
            if ids:
                mapping = self._map[index]
                for cid, stamp in reader.stamps(ids, start, stop):
                    yield mapping[cid], stamp

    def counts(self, connections: Iterable[Connection] | None = None,
               start: int | None = None, stop: int | None = None) -> dict[int, int]:
        """Messages per connection id in [start, stop) (every one when both are None)."""
        chosen = list(self.connections if connections is None else connections)
        if start is None and stop is None:
            return {c.id: c.count for c in chosen}
        counts = {c.id: 0 for c in chosen}
        for connection, _ in self.stamps(chosen, start, stop):
            counts[connection.id] += 1
        return counts

    def close(self) -> None:
        for reader in self._readers:
            try:
                reader.close()
            except Exception:  # noqa: BLE001 - closing what could not be opened whole
                pass
        self._readers = []
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

