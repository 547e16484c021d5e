"""What perception says about its input streams (no ROS): which it waits for and which it has,
and, once every few seconds, what was lost (one line per period, never one per frame)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field


STARVED_AFTER = 10    # messages of another stream before a silent one counts as starved


@dataclass
class _Stream:
    topic: str
    received: int = 0
    lost: int = 0             # messages missing by the publisher's sequence numbers


@dataclass
class _Period:
    """Counts since the last summary."""

    received: dict[str, int] = field(default_factory=dict)
    lost: dict[str, int] = field(default_factory=dict)
    observations: int = 0
    behind: int = 0
    incomplete: int = 0
    missing: dict[str, int] = field(default_factory=dict)   # stream -> incomplete sets without it


class StreamReport:
    """Counts per stream and per frame set, and the lines that report them.

    `streams` maps each stream perception subscribes to (colour, depth, ...) to its topic as
    resolved; `required` are the ones a frame set cannot do without.
    """

    def __init__(self, streams: Mapping[str, str], required: Sequence[str],
                 said: Mapping[str, str] | None = None) -> None:
        self._streams = {name: _Stream(topic) for name, topic in streams.items()}
        self._said = dict(said or {})     # how a line names a stream, where not by its key
        self.required = tuple(required)
        self._period = _Period()
        self._last_status: str | None = None
        self.observations = 0
        self.behind = 0          # complete sets dropped on purpose: perception was behind
        self.incomplete = 0      # sets that never completed (a stream's message missing)
        self.sets_lost = 0       # sets lost before perception, as far as the counts show
        self._missing: dict[str, int] = {}   # the synchroniser's per-stream totals, last seen

    def received(self, stream: str, lost_before: int = 0) -> None:
        """One message of `stream` arrived, `lost_before` of its publisher's were missing."""
        entry = self._streams[stream]
        entry.received += 1
        entry.lost += lost_before
        self._period.received[stream] = self._period.received.get(stream, 0) + 1
        if lost_before:
            self._period.lost[stream] = self._period.lost.get(stream, 0) + lost_before

    def observed(self) -> None:
        self.observations += 1
        self._period.observations += 1

    def fell_behind(self) -> None:
        self.behind += 1
        self._period.behind += 1

    def incomplete_sets(self, total: int, missing: Mapping[str, int] | None = None) -> None:
        """The synchroniser's count of sets dropped incomplete so far, and per stream how many
        of them lacked it."""
        self._period.incomplete += max(total - self.incomplete, 0)
        self.incomplete = max(total, self.incomplete)
        for stream, count in (missing or {}).items():
            new = count - self._missing.get(stream, 0)
            if new > 0:
                self._period.missing[stream] = self._period.missing.get(stream, 0) + new
                self._missing[stream] = count

    def _name(self, stream: str) -> str:
        return self._said.get(stream, stream)

    def lost(self, stream: str) -> int:
        return self._streams[stream].lost

    def status(self, publishers: Mapping[str, int]) -> str | None:
        """The line saying which streams perception waits for and which it has, when that
        changed since the last call (None otherwise). `publishers`: count per stream."""
        waiting, have = [], []
        for name, entry in self._streams.items():
            if entry.received:
                have.append(self._name(name))
            elif name in self.required:
                count = publishers.get(name, 0)
                why = ('no publisher' if count == 0 else
                       f'{count} publisher{"s" if count > 1 else ""}, nothing received')
                waiting.append(f'{self._name(name)} {entry.topic} ({why})')
        if waiting:
            line = 'waiting for ' + ', '.join(waiting)
            if have:
                line += '; have ' + ', '.join(have)
        else:
            line = 'receiving ' + ', '.join(f'{self._name(n)} {e.topic}'
                                            for n, e in self._streams.items() if e.received)
        if line == self._last_status:
            return None
        self._last_status = line
        return line

    def starved(self, publishers: Mapping[str, int], plenty: int = STARVED_AFTER) -> list[str]:
        """Streams that have a publisher and have delivered nothing while another stream
        delivered `plenty` messages: everything they sent was lost (no sequence number arrived
        to count the gap from)."""
        most = max((e.received for e in self._streams.values()), default=0)
        return [name for name, entry in self._streams.items()
                if entry.received == 0 and publishers.get(name, 0) > 0 and most >= plenty]

    def summary(self, seconds: float) -> tuple[str | None, list[str]]:
        """(the line for the period that ends now, or None when nothing was lost or dropped;
        the streams that lost messages in it: by sequence gaps, or missing from sets that never
        completed), and a new period begins."""
        period, self._period = self._period, _Period()
        if not (period.lost or period.behind or period.incomplete):
            return None, []
        parts = []
        # A set loses all its messages or some: the first shows in every stream's gaps, the
        # second as a set that never completed. Their larger count is a lower bound on both.
        lost_sets = max([period.incomplete] + [period.lost.get(s, 0) for s in self.required])
        self.sets_lost += lost_sets
        if period.incomplete or period.lost:
            gaps = ', '.join(f'{self._name(n)} {k}' for n, k in sorted(period.lost.items()))
            lacking = ', '.join(f'{self._name(n)} {k}'
                                for n, k in sorted(period.missing.items()))
            why = ([f"messages missing by the publishers' sequence numbers: {gaps}"]
                   if gaps else []) + ([f'sets that never completed, without: {lacking}']
                                      if lacking else [])
            parts.append(f'{lost_sets} frame set(s) lost before perception'
                         + (f' ({"; ".join(why)})' if why else ''))
        if period.behind:
            parts.append(f'{period.behind} set(s) dropped on purpose, perception was behind')
        received = ', '.join(f'{self._name(n)} {k}' for n, k in period.received.items())
        line = (f'last {seconds:.0f} s: ' + '; '.join(parts)
                + f'; {period.observations} observation(s) made, received {received or "none"}'
                + f' (so far: {self.sets_lost} lost, {self.behind} dropped, '
                  f'{self.observations} observations)')
        return line, sorted(set(period.lost) | set(period.missing))
