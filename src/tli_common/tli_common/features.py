"""Core (ROS-free) representation of an observation's named features, and its validation."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class FeatureSet:
    """All candidate features of one episode: name -> 1-D float64 vector."""

    episode_id: str
    stamp_ns: int
    features: Mapping[str, np.ndarray] = field(default_factory=dict)
    label: str = ''

    def names(self) -> list[str]:
        return sorted(self.features)

    def vector(self, names: Sequence[str]) -> np.ndarray:
        """Concatenate the named features in the given order.

        Raises KeyError naming the missing features when a name is not present.
        """
        missing = [n for n in names if n not in self.features]
        if missing:
            raise KeyError(f'episode {self.episode_id!r} has no feature(s) {missing}; '
                           f'it has {self.names()}')
        if not names:
            return np.zeros(0)
        return np.concatenate([np.asarray(self.features[n], dtype=float).ravel() for n in names])


def validate_features(episode_id: str, features: Sequence[tuple[str, Sequence[float]]],
                      allow_nonfinite: bool = False) -> dict[str, np.ndarray]:
    """Check names and values of (name, values) pairs and return them as a dict.

    Raises ValueError saying what is wrong: empty episode id, empty or duplicate names, empty
    value vectors, or NaN/inf values (unless allow_nonfinite).
    """
    if not episode_id:
        raise ValueError('observation has an empty episode_id')
    out: dict[str, np.ndarray] = {}
    for name, values in features:
        if not name:
            raise ValueError(f'episode {episode_id!r}: a feature has an empty name')
        if name in out:
            raise ValueError(f'episode {episode_id!r}: feature {name!r} appears twice')
        arr = np.asarray(values, dtype=float).ravel()
        if arr.size == 0:
            raise ValueError(f'episode {episode_id!r}: feature {name!r} has no values')
        if not allow_nonfinite and not np.all(np.isfinite(arr)):
            raise ValueError(f'episode {episode_id!r}: feature {name!r} has non-finite values '
                             f'{arr.tolist()}')
        out[name] = arr
    return out


class FeatureSchema:
    """Remembers the component count of every feature name and rejects mismatches."""

    def __init__(self) -> None:
        self.sizes_: dict[str, int] = {}

    def check(self, fs: FeatureSet) -> None:
        """Raise ValueError if a feature's length differs from the first one seen for its name."""
        for name, values in fs.features.items():
            size = int(np.asarray(values).size)
            known = self.sizes_.setdefault(name, size)
            if known != size:
                raise ValueError(f'episode {fs.episode_id!r}: feature {name!r} has {size} values, '
                                 f'earlier observations had {known}')
