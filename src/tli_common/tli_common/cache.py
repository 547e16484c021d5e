"""A bounded cache of observations by episode (no ROS).

Memory keeps the first observation of an episode and never changes it, so a node that has
recalled an observation once need not move it again: it asks memory for the labels (small,
they may change) and for the features of the episodes it does not hold yet. What one request
moves then grows with the new evidence, not with K_t.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable, Sequence
import dataclasses

from tli_common.features import FeatureSet


class FeatureCache:
    """Least recently used episodes' features (labels are not kept: memory owns them)."""

    def __init__(self, capacity: int = 200_000) -> None:
        if capacity < 1:
            raise ValueError(f'capacity must be >= 1, got {capacity}')
        self.capacity = int(capacity)
        self._sets: OrderedDict[str, FeatureSet] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._sets)

    def __contains__(self, episode_id: str) -> bool:
        return episode_id in self._sets

    def missing(self, episode_ids: Iterable[str]) -> list[str]:
        """The episodes not held, in the given order, each once."""
        out = [e for e in dict.fromkeys(episode_ids) if e not in self._sets]
        return out

    def add(self, sets: Iterable[FeatureSet]) -> None:
        for fs in sets:
            self._sets[fs.episode_id] = dataclasses.replace(fs, label='')
            self._sets.move_to_end(fs.episode_id)
        while len(self._sets) > self.capacity:
            self._sets.popitem(last=False)

    def get(self, episode_ids: Sequence[str], labels: dict[str, str]) -> list[FeatureSet]:
        """The held episodes of `episode_ids` (in that order) with their labels."""
        out = []
        for e in episode_ids:
            fs = self._sets.get(e)
            if fs is None:
                self.misses += 1
                continue
            self.hits += 1
            self._sets.move_to_end(e)
            out.append(dataclasses.replace(fs, label=labels.get(e, '')))
        return out
