"""Making a bag readable whose writer died: `recover` rebuilds the index of every MCAP file
without a valid end (truncated, a torn last record) and the bag's metadata.yaml.

TLI's own recorder needs none of this (its bags are valid at every moment,
`tli_common.bag_writer`); bags other writers left behind may.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from tli_common.bag_format import (bag_metadata, FileInfo, MCAP_MAGIC, qos_from_yaml, TopicInfo,
                                   write_metadata)
from tli_common.bag_writer import CommittedFile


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


def recover_file(path: pathlib.Path, topics: dict[str, TopicInfo]) -> RecoveredFile:
    """Counts (into `topics`) what a file holds; a file without index (truncated, or with a
    provisional end) is rewritten with everything readable (schemas, channels, messages up to
    the first torn record), a summary and indexes; the original is kept beside it as
    ``<name>.orig``."""
    valid = is_indexed(path)
    writer = stream = None
    tmp = path.with_name(path.name + '.recovering')
    if not valid:
        tmp.unlink(missing_ok=True)
        stream = CommittedFile(tmp)
        writer = Writer(stream, compression=CompressionType.NONE)
        writer.start(profile='ros2', library='tli_common.bag_recovery')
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
            topics.setdefault(record.topic, TopicInfo(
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
    topics: dict[str, TopicInfo] = {}
    results, files = [], []
    for path in paths:
        result = recover_file(path, topics)
        results.append(result)
        file = FileInfo(path)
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
