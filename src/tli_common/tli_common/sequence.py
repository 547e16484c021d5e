"""Messages lost on the way, from the publisher's sequence numbers (no ROS).

rmw gives every received message its publication sequence number (rclpy's `MessageInfo`
``publication_sequence_number``, per publisher, counting from 1). A subscription fed by one
publisher sees them without gaps unless messages were lost between the two: best-effort
transport that dropped a sample, or a reader queue (KEEP_LAST) that overwrote the oldest ones
because the node fell behind. Neither is reported anywhere else, so the gap is the count.

With several publishers on a topic the numbers interleave and prove nothing: the caller says
how many publishers there are and nothing is counted unless there is one. A number that goes
back (a restarted publisher) starts over without counting.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
import time
from typing import Any


class SequenceGaps:
    """Lost messages per stream from the sequence numbers of what arrived."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}
        self.lost: dict[str, int] = {}

    def see(self, stream: str, info: Mapping[str, Any] | None, publishers: int = 1) -> int:
        """Account for one received message of `stream`; the messages lost just before it."""
        seq = info.get('publication_sequence_number') if info else None
        if not seq or publishers != 1:
            self._last.pop(stream, None)
            return 0
        seq = int(seq)
        last = self._last.get(stream)
        self._last[stream] = seq
        if last is None or seq <= last:
            return 0
        gap = seq - last - 1
        if gap:
            self.lost[stream] = self.lost.get(stream, 0) + gap
        return gap

    @property
    def total(self) -> int:
        return sum(self.lost.values())


class PublisherCounts:
    """A topic's publisher count for `SequenceGaps`, asked of the graph at most once every
    `max_age` seconds per topic (a graph query per message would sit in the hot path)."""

    def __init__(self, count: Callable[[str], int], max_age: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._count = count
        self._max_age = float(max_age)
        self._clock = clock
        self._known: dict[str, tuple[float, int]] = {}

    def __call__(self, topic: str) -> int:
        now = self._clock()
        asked, count = self._known.get(topic, (-float('inf'), 0))
        if now - asked > self._max_age:
            count = int(self._count(topic))
            self._known[topic] = (now, count)
        return count
