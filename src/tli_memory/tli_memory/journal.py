"""Append-only SQLite journal of serialized messages: the durable log K_t is rebuilt from.

Each row is one message as it arrived: (seq, topic, msgtype, stamp_ns, data) where ``data`` is
the CDR serialization (what ``rclpy.serialization.serialize_message`` gives and what a rosbag2
MCAP file stores), ``msgtype`` the ROS type name ('tli_msgs/msg/Observation') and ``stamp_ns``
the receive time. Replaying the rows in ``seq`` order through the same ingestion as live
messages rebuilds the same K_t.

Durability: WAL mode with ``synchronous=NORMAL`` and one commit per append. A message is
acknowledged once ``append`` returned (its transaction is committed): it survives the process
being killed at any point (``kill -9``). An operating-system crash or power loss may lose the
last committed transactions (the WAL is not fsynced on every commit), never corrupt the file.

No ROS imports: the journal stores bytes and names, the node (de)serializes.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
import os
import pathlib
import sqlite3

SCHEMA_VERSION = 1
# PRAGMA application_id marks the file as a TLI journal ('TLIJ'), so that another SQLite file
# is refused instead of being written into.
APPLICATION_ID = 0x544C494A

_SCHEMA = """
CREATE TABLE messages (
    seq INTEGER PRIMARY KEY,
    topic TEXT NOT NULL,
    msgtype TEXT NOT NULL,
    stamp_ns INTEGER NOT NULL,
    data BLOB NOT NULL
)
"""


@dataclass(frozen=True)
class JournalRow:
    """One journaled message."""

    seq: int
    topic: str
    msgtype: str
    stamp_ns: int      # [ns] receive time (bag time for rebuilt journals)
    data: bytes        # CDR serialization


class Journal:
    """Context manager around one journal file; creates it (and its directories) when new.

    Raises ValueError naming the path when the file exists but is not a journal of this schema
    version; such a file is left untouched.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = pathlib.Path(path)
        self._conn: sqlite3.Connection | None = None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        new = not self.path.exists() or self.path.stat().st_size == 0
        if self.path.exists() and not self.path.is_file():
            raise ValueError(f'journal {self.path} exists and is not a file')
        try:
            # autocommit: every statement outside an explicit BEGIN is its own transaction
            conn = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        except sqlite3.Error as err:
            raise ValueError(f'cannot open journal {self.path}: {err}') from err
        try:
            if new:
                self._create(conn)
            else:
                self._check(conn)
            conn.execute('PRAGMA journal_mode=WAL')
            conn.execute('PRAGMA synchronous=NORMAL')
        except BaseException:
            conn.close()
            raise
        self._conn = conn
        self._count = self._connection().execute('SELECT COUNT(*) FROM messages').fetchone()[0]

    def _create(self, conn: sqlite3.Connection) -> None:
        conn.execute('BEGIN')
        conn.execute(_SCHEMA)
        conn.execute(f'PRAGMA application_id={APPLICATION_ID}')
        conn.execute(f'PRAGMA user_version={SCHEMA_VERSION}')
        conn.execute('COMMIT')

    def _check(self, conn: sqlite3.Connection) -> None:
        """Refuse a file that is not a journal of this version, reading only."""
        try:
            application_id = conn.execute('PRAGMA application_id').fetchone()[0]
            version = conn.execute('PRAGMA user_version').fetchone()[0]
        except sqlite3.DatabaseError as err:
            raise ValueError(f'{self.path} is not a TLI memory journal ({err}); '
                             f'give another path or delete the file to start empty') from err
        if application_id != APPLICATION_ID:
            raise ValueError(f'{self.path} is an SQLite file but not a TLI memory journal '
                             f'(application_id {application_id:#x}); give another path')
        if version != SCHEMA_VERSION:
            raise ValueError(f'journal {self.path} has schema version {version}, this code '
                             f'reads version {SCHEMA_VERSION}; rebuild it from the bags '
                             f'(python -m tli_memory.rebuild) into a new file')

    def _connection(self) -> sqlite3.Connection:
        if self._conn is None:
            raise RuntimeError(f'journal {self.path} is closed')
        return self._conn

    def append(self, topic: str, msgtype: str, data: bytes, stamp_ns: int) -> int:
        """Append one message and commit it; returns its seq (it is durable on return)."""
        cursor = self._connection().execute(
            'INSERT INTO messages (topic, msgtype, stamp_ns, data) VALUES (?, ?, ?, ?)',
            (topic, msgtype, int(stamp_ns), bytes(data)))
        self._count += 1
        return int(cursor.lastrowid)

    def append_many(self, rows: Iterable[tuple[str, str, bytes, int]]) -> int:
        """Append (topic, msgtype, data, stamp_ns) rows in one transaction; returns how many."""
        conn = self._connection()
        rows = [(t, m, int(s), bytes(d)) for t, m, d, s in rows]
        conn.execute('BEGIN')
        try:
            conn.executemany(
                'INSERT INTO messages (topic, msgtype, stamp_ns, data) VALUES (?, ?, ?, ?)', rows)
        except BaseException:
            conn.execute('ROLLBACK')
            raise
        conn.execute('COMMIT')
        self._count += len(rows)
        return len(rows)

    def replay(self, after: int = 0) -> Iterator[JournalRow]:
        """Every row after seq `after` (0: all of them) in seq (arrival) order."""
        cursor = self._connection().execute(
            'SELECT seq, topic, msgtype, stamp_ns, data FROM messages WHERE seq > ? ORDER BY seq',
            (int(after),))
        for seq, topic, msgtype, stamp_ns, data in cursor:
            yield JournalRow(seq, topic, msgtype, stamp_ns, bytes(data))

    def first_seq(self) -> int:
        """The seq of the oldest row (0 for an empty journal; above 1 once compacted)."""
        oldest = self._connection().execute('SELECT MIN(seq) FROM messages').fetchone()[0]
        return int(oldest or 0)

    def last_seq(self) -> int:
        """The seq of the newest row (0 for an empty journal)."""
        newest = self._connection().execute('SELECT MAX(seq) FROM messages').fetchone()[0]
        return int(newest or 0)

    def compact(self, through: int) -> int:
        """Delete the rows a snapshot holds (seq <= `through`) but the newest of them: SQLite
        gives a new row the largest seq + 1, so that row stays as the anchor that keeps every
        later seq above `through`. Returns how many rows were deleted; the freed pages are
        reused by the rows that follow, so the file stops growing."""
        conn = self._connection()
        deleted = conn.execute('DELETE FROM messages WHERE seq < ?', (int(through),)).rowcount
        self._count -= deleted
        conn.execute('PRAGMA wal_checkpoint(TRUNCATE)')
        return int(deleted)

    def __len__(self) -> int:
        return self._count

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *_exc) -> None:
        self.close()
