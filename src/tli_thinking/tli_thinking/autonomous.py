"""Autonomous mode: when thinking runs cycles by itself, with nobody sending an Adapt goal."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from tli_thinking.port import Port
from tli_thinking.reasoning import AccuracyWatch, Need


class AutonomousCheck:
    """Due when `evaluate_every` new labelled episodes reached memory since the last run, or
    when the deployed M_t names too few of the latest `watch_window` labelled episodes it was
    not trained on right (a binomial test at `watch_alpha` against `sufficient_accuracy`)."""

    def __init__(self, port: Port, model_id: Callable[[], str],
                 parameter: Callable[[str], Any],
                 sufficient_accuracy: Callable[[], float]) -> None:
        self.port = port
        self.model_id = model_id
        self.parameter = parameter
        self.sufficient_accuracy = sufficient_accuracy
        self.watch = AccuracyWatch()
        self._last_total = -1
        self._total = 0

    async def due(self) -> bool:
        """Whether to run cycles now (then call `started`)."""
        self._total = total = await self.port.count_labelled()
        if total - max(self._last_total, 0) >= int(self.parameter('evaluate_every')):
            return True
        need = await self._watch_accuracy(total)
        if need is None:
            return False
        self.port.log('info', f'{need.description}: learning M_t again')
        return True

    def started(self) -> None:
        """Cycles run on what memory held at the last look."""
        self._last_total = self._total
        self.watch.clear()

    async def _watch_accuracy(self, total: int) -> Need | None:
        """Judge the deployed M_t on the labelled episodes memory received since the last look
        (none it was trained on: what memory held when M_t was adopted counts as seen); the
        need when the latest `watch_window` of them say it no longer holds."""
        window = int(self.parameter('watch_window'))
        model_id = self.model_id()
        watch = self.watch
        if window <= 0 or not model_id:
            return None
        if (model_id, window) != (watch.model_id, watch.window):
            watch.adopt(model_id, window, list(await self.port.labels(labelled_only=True)),
                        total)
            return None
        if not watch.due(total):
            return None
        labels = await self.port.labels(labelled_only=True)
        fresh = watch.take(list(labels), total)
        samples = await self.port.observations(fresh) if fresh else []
        if samples:
            answer = await self.port.recognize_open(samples, model_id)
            watch.record([predicted == labels[s.episode_id]
                          for s, predicted in zip(samples, answer.labels)])
        return watch.need(self.sufficient_accuracy(), float(self.parameter('watch_alpha')))
