"""Core (ROS-free) synchronizer: groups the messages of several streams by their exact stamp."""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class SyncedSet:
    """The messages of every stream that delivered one stamp [ns]."""

    stamp_ns: int
    messages: Mapping[str, Any]
    missing: tuple[str, ...] = ()  # optional streams that did not deliver within the grace


class StampSynchronizer:
    """Emits a set once every required stream has a message with the same stamp.

    Optional streams (enabled but possibly silent, such as a scale) are waited for during a grace
    period counted in received messages, so the outcome depends only on the order of arrival,
    never on wall time. At most max_pending stamps are buffered: beyond that the oldest stamp is
    dropped (counted in `dropped`), or emitted if it only lacks optional streams. Messages for a
    stamp that was already emitted or dropped are ignored (counted in `late`). A newer message of
    a stream for a pending stamp replaces the older one.

    With ``slop_ns`` > 0 (drivers that stamp colour and depth a little apart), a message joins
    the pending set nearest in stamp within the slop that lacks its stream (else it starts a
    set); the set keeps the stamp of its first stream listed in `required` once that arrives
    (the colour image's, for perception). 0: exact stamps only.
    """

    def __init__(self, required: Sequence[str], optional: Sequence[str] = (),
                 max_pending: int = 32, grace_messages: int = 10, slop_ns: int = 0) -> None:
        if not required:
            raise ValueError('at least one required stream is needed')
        streams = list(required) + list(optional)
        if len(set(streams)) != len(streams):
            raise ValueError(f'stream names must be unique, got required={list(required)}, '
                             f'optional={list(optional)}')
        if max_pending < 1:
            raise ValueError(f'max_pending must be at least 1, got {max_pending}')
        if slop_ns < 0:
            raise ValueError(f'slop_ns must not be negative, got {slop_ns}')
        if grace_messages < 0:
            raise ValueError(f'grace_messages must not be negative, got {grace_messages}')
        self.required = tuple(required)
        self.optional = tuple(optional)
        self.max_pending = int(max_pending)
        self.grace_messages = int(grace_messages)
        self.slop_ns = int(slop_ns)
        self.dropped = 0
        self.missing: dict[str, int] = {}   # per required stream: dropped sets it was missing in
        self.late = 0
        self.emitted = 0
        self._pending: dict[int, dict[str, Any]] = {}
        self._deadline: dict[int, int] = {}  # stamp -> message count at which its grace ends
        self._received = 0
        self._received_at_tick = 0           # quiet_tick: the count at the previous tick
        self._waiting_at_tick: set[int] = set()   # and the stamps waiting then
        self._finished: deque[int] = deque(maxlen=4 * self.max_pending)
        self._finished_set: set[int] = set()

    @property
    def pending(self) -> int:
        """Number of stamps buffered (incomplete or waiting for optional streams)."""
        return len(self._pending)

    def waiting(self) -> list[int]:
        """Stamps that have every required stream and wait only for optional ones."""
        return sorted(self._deadline)

    def add(self, stream: str, stamp_ns: int, message: Any) -> list[SyncedSet]:
        """Store one message; return the sets it completes or whose grace it ends, by stamp."""
        if stream not in self.required and stream not in self.optional:
            raise ValueError(f'unknown stream {stream!r}; streams are '
                             f'{list(self.required + self.optional)}')
        self._received += 1
        out: list[SyncedSet] = []
        stamp_ns = self._match(stream, int(stamp_ns))
        if stamp_ns is None or stamp_ns in self._finished_set:
            self.late += 1
        else:
            entry = self._pending.setdefault(stamp_ns, {})
            entry[stream] = message
            if all(s in entry for s in self.required):
                if all(s in entry for s in self.optional):
                    out.append(self._emit(stamp_ns))
                else:
                    self._deadline.setdefault(stamp_ns, self._received + self.grace_messages)
            out.extend(self._evict())
        expired = [s for s, end in self._deadline.items() if end <= self._received]
        out.extend(self._emit(s) for s in expired)
        return sorted(out, key=lambda synced: synced.stamp_ns)

    def _match(self, stream: str, stamp_ns: int) -> int | None:
        """The key of the set this message joins (None: a finished set's, within the slop)."""
        if self.slop_ns == 0 or stamp_ns in self._pending:
            return stamp_ns
        near = [k for k in self._pending
                if abs(k - stamp_ns) <= self.slop_ns and stream not in self._pending[k]]
        if near:
            key = min(near, key=lambda k: (abs(k - stamp_ns), k))
            if stream == self.required[0] and key != stamp_ns:   # the set takes this stamp
                self._pending[stamp_ns] = self._pending.pop(key)
                if key in self._deadline:
                    self._deadline[stamp_ns] = self._deadline.pop(key)
                return stamp_ns
            return key
        if any(abs(k - stamp_ns) <= self.slop_ns for k in self._finished):
            return None
        return stamp_ns

    def release(self, stamps: Iterable[int]) -> list[SyncedSet]:
        """End the grace of the given stamps now (those still waiting); return their sets."""
        return [self._emit(s) for s in sorted(set(stamps)) if s in self._deadline]

    def quiet_tick(self) -> list[SyncedSet]:
        """One period of a wall-clock safety net passed: the sets that waited through a whole
        period in which no message came at all (a silent optional stream, the sender gone).

        While messages keep coming, the grace counted in messages ends the wait (the outcome
        stays a function of the arrival order), however slowly the receiver takes them."""
        quiet = self._received == self._received_at_tick
        out = self.release(self._waiting_at_tick) if quiet else []
        self._received_at_tick = self._received
        self._waiting_at_tick = set(self._deadline)
        return out

    def flush(self) -> list[SyncedSet]:
        """End the grace of every waiting stamp now; return their sets."""
        return self.release(self._deadline)

    def _evict(self) -> list[SyncedSet]:
        out = []
        while len(self._pending) > self.max_pending:
            oldest = min(self._pending)
            if oldest in self._deadline:
                out.append(self._emit(oldest))
            else:
                entry = self._pending.pop(oldest)
                for stream in self.required:
                    if stream not in entry:
                        self.missing[stream] = self.missing.get(stream, 0) + 1
                self._finish(oldest)
                self.dropped += 1
        return out

    def _emit(self, stamp_ns: int) -> SyncedSet:
        entry = self._pending.pop(stamp_ns)
        self._deadline.pop(stamp_ns, None)
        self._finish(stamp_ns)
        self.emitted += 1
        missing = tuple(s for s in self.optional if s not in entry)
        return SyncedSet(stamp_ns=stamp_ns, messages=dict(entry), missing=missing)

    def _finish(self, stamp_ns: int) -> None:
        if len(self._finished) == self._finished.maxlen:
            self._finished_set.discard(self._finished[0])
        self._finished.append(stamp_ns)
        self._finished_set.add(stamp_ns)
