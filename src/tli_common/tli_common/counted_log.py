"""Counted log lines: under a flood of bad input a node logs the first few of each kind and then
every `every`-th, each line with the count so far, so that nothing goes unsaid and the log (and
the node's time) is not spent on one line per message."""

from __future__ import annotations

from collections.abc import Callable


class CountedLog:
    """Counts per kind; `__call__` logs a line when it is among the `first` or every `every`-th
    of its kind, and always counts.

    rclpy refuses a call site that logs with two severities ('Logger severity cannot be
    changed between calls'), and every CountedLog's line is logged from `__call__`: give them
    all one severity (warning), or log at your own call site the text `due` returns.
    """

    def __init__(self, log: Callable[[str], None], first: int = 10, every: int = 100) -> None:
        if first < 0 or every < 1:
            raise ValueError(f'first must be >= 0 and every >= 1, got {first}, {every}')
        self._log = log
        self.first = int(first)
        self.every = int(every)
        self.counts: dict[str, int] = {}

    def __call__(self, kind: str, text: str) -> bool:
        """Count one `kind`; log `text` with the count when due. True when logged."""
        line = self.due(kind, text)
        if line is not None:
            self._log(line)
        return line is not None

    def due(self, kind: str, text: str) -> str | None:
        """Count one `kind`; the line to log (`text` with the count) when due, else None."""
        n = self.counts.get(kind, 0) + 1
        self.counts[kind] = n
        if n <= self.first or n % self.every == 0:
            more = '' if n <= self.first else '; the ones between are counted, not logged'
            return f'{text} ({n} {kind} so far{more})'
        return None
