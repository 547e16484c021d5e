"""rosbag2 recording with MCAP storage: serialized CDR messages in, a bag `ros2 bag` reads out.

Layout as rosbag2 writes it: a directory with `<name>_0.mcap` (profile ros2, schema encoding
ros2msg with the full definition text, message encoding cdr, offered_qos_profiles per channel)
and `metadata.yaml`. Type definitions of custom packages (tli_msgs) are read from their installed
share directories; the RIHS01 type hashes come from the packages' type-description files.
"""

from __future__ import annotations

from collections.abc import Iterable
import json
import pathlib

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, get_types_from_msg, Stores
from rosbags.typesys.store import Typestore


def _share(package: str) -> pathlib.Path | None:
    try:
        return pathlib.Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError):
        return None


def build_typestore(packages: Iterable[str] = ('tli_msgs',)) -> Typestore:
    """ROS 2 Jazzy's standard types plus every .msg of the given installed packages."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for package in packages:
        share = _share(package)
        if share is None:
            raise FileNotFoundError(f'package {package!r} is not installed (AMENT_PREFIX_PATH)')
        for path in sorted((share / 'msg').glob('*.msg')):
            types.update(get_types_from_msg(path.read_text(), f'{package}/msg/{path.stem}'))
    store.register(types)
    return store


def type_hash(msgtype: str, store: Typestore) -> str:
    """The RIHS01 hash ROS computed for the type, falling back to the typestore's own."""
    package, kind, name = msgtype.split('/')
    share = _share(package)
    if share is not None:
        path = share / kind / f'{name}.json'
        if path.exists():
            for entry in json.loads(path.read_text()).get('type_hashes', []):
                if entry.get('type_name') == msgtype:
                    return entry['hash_string']
    return store.hash_rihs01(msgtype)


def to_bag_qos(profile: QoSProfile) -> Qos:
    zero = QosTime(sec=0, nsec=0)
    history = (QosHistory.KEEP_ALL if profile.history == HistoryPolicy.KEEP_ALL
               else QosHistory.KEEP_LAST)
    reliability = (QosReliability.RELIABLE if profile.reliability == ReliabilityPolicy.RELIABLE
                   else QosReliability.BEST_EFFORT)
    durability = (QosDurability.TRANSIENT_LOCAL
                  if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                  else QosDurability.VOLATILE)
    return Qos(history=history, depth=int(profile.depth), reliability=reliability,
               durability=durability, deadline=zero, lifespan=zero,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
               avoid_ros_namespace_conventions=False)


class BagWriter:
    """Context manager writing serialized messages of known topics to a new rosbag2 MCAP bag."""

    def __init__(self, path: str | pathlib.Path, topics: dict[str, tuple[str, QoSProfile]],
                 packages: Iterable[str] = ('tli_msgs',)) -> None:
        self.path = pathlib.Path(path)
        self._topics = dict(topics)
        self._packages = tuple(packages)
        self._writer: Writer | None = None
        self._connections: dict = {}
        self.counts: dict[str, int] = {t: 0 for t in self._topics}

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    def open(self) -> None:
        store = build_typestore(self._packages)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        for topic, (msgtype, qos) in self._topics.items():
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, msgdef=msgdef, rihs01=type_hash(msgtype, store),
                offered_qos_profiles=[to_bag_qos(qos)])

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        if self._writer is None:
            raise RuntimeError(f'bag {self.path} is not open')
        if topic not in self._connections:
            raise KeyError(f'topic {topic!r} was not declared for bag {self.path}')
        self._writer.write(self._connections[topic], int(timestamp_ns), bytes(data))
        self.counts[topic] += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
