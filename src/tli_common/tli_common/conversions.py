"""Message <-> core conversion shared by the TLI nodes (the only place that touches both)."""

from __future__ import annotations

from builtin_interfaces.msg import Time
import numpy as np
from tli_msgs.msg import Feature, Observation

from tli_common.features import FeatureSet, validate_features


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def observation_from_msg(msg: Observation, label: str = '',
                         allow_nonfinite: bool = False) -> FeatureSet:
    """Convert and validate an Observation; raises ValueError describing a malformed one."""
    pairs = []
    for f in msg.features:
        values = list(f.values)
        if f.components and len(f.components) != len(values):
            raise ValueError(f'episode {msg.episode_id!r}: feature {f.name!r} has '
                             f'{len(values)} values but {len(f.components)} component labels')
        pairs.append((f.name, values))
    feats = validate_features(msg.episode_id, pairs, allow_nonfinite=allow_nonfinite)
    return FeatureSet(episode_id=msg.episode_id, stamp_ns=stamp_to_ns(msg.header.stamp),
                      features=feats, label=label)


def observation_to_msg(fs: FeatureSet, frame_id: str = '',
                       components: dict[str, list[str]] | None = None,
                       units: dict[str, str] | None = None) -> Observation:
    msg = Observation()
    msg.header.stamp = ns_to_stamp(fs.stamp_ns)
    msg.header.frame_id = frame_id
    msg.episode_id = fs.episode_id
    for name in sorted(fs.features):
        msg.features.append(Feature(
            name=name,
            values=[float(v) for v in np.asarray(fs.features[name], dtype=float).ravel()],
            components=list((components or {}).get(name, [])),
            unit=(units or {}).get(name, '')))
    return msg
