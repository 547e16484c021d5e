"""Snapshots of K_t, so that a restart does not replay (and deserialize) the whole journal.

A snapshot is the KnowledgeStore as it was after the journal row ``seq``: pickled with every
ROS message payload replaced by its CDR bytes (`LazyMessage`, deserialized when a recall first
needs it), written to a temporary file, fsynced and renamed over the previous one. A restart
loads it and replays only the journal rows after ``seq``; once a snapshot is durable, the rows
it holds are deleted from the journal (compaction: the journal stays as long as the traffic
between two snapshots). A snapshot that is missing, unreadable or of another format is ignored
(logged) and the journal replayed from where it starts.

The file is this node's own state next to its journal (pickle: load only snapshots you wrote).
No ROS node code here; message (de)serialization goes through rclpy.serialization.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
import gc
import io
import os
import pathlib
import pickle
from typing import Any

from rclpy.serialization import deserialize_message, serialize_message

from tli_common.conversions import message_class
from tli_memory.store import KnowledgeStore

FORMAT = 'tli-memory-snapshot/1'


class LazyMessage:
    """A payload kept as its CDR bytes (a snapshot holds only those) and deserialized when it
    is first needed; a live one carries the received message too, so that writing a snapshot
    does not serialize again what the journal serialized already."""

    __slots__ = ('data', 'msgtype', '_msg')

    def __init__(self, data: bytes, msgtype: str, msg: Any = None) -> None:
        self.data = bytes(data)
        self.msgtype = msgtype
        self._msg = msg             # the message itself when it is at hand (live)

    def get(self) -> Any:
        if self._msg is None:
            self._msg = deserialize_message(self.data, message_class(self.msgtype))
        return self._msg

    def __reduce__(self):
        return LazyMessage, (self.data, self.msgtype)


def payload(record: Any) -> Any:
    """The record's payload message (deserialized now if the record came from a snapshot)."""
    value = record.payload
    return value.get() if isinstance(value, LazyMessage) else value


def message_type_name(msg: Any) -> str | None:
    """'pkg/msg/Name' of a ROS message instance; None for anything else."""
    cls = type(msg)
    if not hasattr(cls, '_TYPE_SUPPORT') or not hasattr(cls, 'get_fields_and_field_types'):
        return None
    package = cls.__module__.split('.')[0]
    kind = cls.__module__.split('.')[1] if '.' in cls.__module__ else 'msg'
    return f'{package}/{kind}/{cls.__name__}'


class _Pickler(pickle.Pickler):
    """Pickles ROS messages as LazyMessage (their CDR bytes), everything else as usual."""

    def reducer_override(self, obj: Any):
        name = message_type_name(obj)
        if name is None:
            return NotImplemented
        return LazyMessage, (serialize_message(obj), name)


@contextmanager
def _no_gc():
    """The cyclic collector off while a snapshot is built or read: it has nothing to collect
    in a pickle's object graph and would run over and over as the objects are created."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


@dataclass
class Snapshot:
    seq: int                    # the last journal row the store holds
    store: KnowledgeStore


def write_snapshot(path: str | os.PathLike, store: KnowledgeStore, seq: int) -> int:
    """Write the store as of journal row `seq` atomically; returns the file's size."""
    path = pathlib.Path(path)
    tmp = path.with_name(path.name + '.tmp')
    with tmp.open('wb') as f, _no_gc():
        pickle.dump(FORMAT, f, protocol=pickle.HIGHEST_PROTOCOL)
        pickle.dump(int(seq), f, protocol=pickle.HIGHEST_PROTOCOL)
        _Pickler(f, protocol=pickle.HIGHEST_PROTOCOL).dump(store)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)         # the rename is durable before rows are compacted away
    finally:
        os.close(directory)
    return path.stat().st_size


def read_snapshot(path: str | os.PathLike) -> Snapshot:
    """The snapshot at `path`; ValueError naming the problem when it is not one of ours."""
    path = pathlib.Path(path)
    try:
        with path.open('rb') as f, _no_gc():
            data = io.BufferedReader(f, buffer_size=1 << 20)
            if pickle.load(data) != FORMAT:
                raise ValueError(f'{path} is not a {FORMAT} snapshot')
            seq = pickle.load(data)
            store = pickle.load(data)
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError,
            IndexError, TypeError) as err:
        raise ValueError(f'cannot read snapshot {path}: {err!r}') from err
    if not isinstance(seq, int) or not isinstance(store, KnowledgeStore):
        raise ValueError(f'{path} does not hold a memory snapshot')
    return Snapshot(seq, store)
