"""The rosbag2 MCAP layout TLI's bags follow: types, type hashes, QoS profiles, metadata.yaml.

Layout as rosbag2 writes it: a directory with `<name>_0.mcap` (and `_1`, ... when split; profile
ros2, schema encoding ros2msg with the full definition text, message encoding cdr,
offered_qos_profiles and topic_type_hash per channel) and `metadata.yaml`. Type definitions of
custom packages (tli_msgs) are read from their installed share directories; the RIHS01 type
hashes come from the packages' type-description files. Writing is `tli_common.bag_writer`,
reading `tli_common.bag_reader`, making a truncated bag readable `tli_common.bag_recovery`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
import dataclasses
import json
import os
import pathlib
from typing import Any

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer
from mcap.writer import CompressionType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.typesys import get_typestore, get_types_from_msg, Stores
from rosbags.typesys.store import Typestore
import yaml

MCAP_MAGIC = b'\x89MCAP0\r\n'
METADATA_VERSION = 9            # rosbag2's metadata.yaml version in Jazzy
COMPRESSION = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD}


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


def qos_yaml(profiles: list[dict[str, Any]]) -> str:
    """offered_qos_profiles as rosbag2 (metadata version 9) writes them in a channel."""
    return yaml.safe_dump(profiles, default_flow_style=False, sort_keys=False).strip()


def qos_from_yaml(text: str) -> list[dict[str, Any]]:
    """A channel's offered_qos_profiles back (version 9 form); [] when unreadable."""
    try:
        profiles = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    if not isinstance(profiles, list) or not all(isinstance(p, dict) for p in profiles):
        return []
    return profiles


def _provisional_end() -> bytes:
    """DataEnd and a Footer without summary: the end of a valid, unindexed MCAP file."""
    builder = RecordBuilder()
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    return bytes(builder.end()) + MCAP_MAGIC


PROVISIONAL_END = _provisional_end()


@dataclasses.dataclass
class TopicInfo:
    """A topic of a bag, as metadata.yaml lists it."""

    name: str
    msgtype: str
    qos_profiles: list[dict[str, Any]]     # as metadata version 9 holds them
    type_hash: str
    count: int = 0


@dataclasses.dataclass
class FileInfo:
    """One MCAP file of a bag: its path, time span and message count."""

    path: pathlib.Path
    start_ns: int = 0
    end_ns: int = 0
    count: int = 0

    def add(self, stamp_ns: int) -> None:
        self.start_ns = stamp_ns if self.count == 0 else min(self.start_ns, stamp_ns)
        self.end_ns = stamp_ns if self.count == 0 else max(self.end_ns, stamp_ns)
        self.count += 1


def bag_metadata(topics: Iterable[TopicInfo], files: Iterable[FileInfo],
                 custom_data: Mapping[str, str] | None = None) -> dict[str, Any]:
    """rosbag2's metadata.yaml (version 9) for these topics and files. Chunk compression is
    the storage's own (the MCAP chunks say it): no compression_mode, as rosbag2 writes for
    its MCAP storage presets (compression_mode 'message' / 'file' would mean messages or
    files compressed outside the storage)."""
    topics, files = list(topics), list(files)
    counted = [f for f in files if f.count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    return {'rosbag2_bagfile_information': {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'relative_file_paths': [f.path.name for f in files],
        'duration': {'nanoseconds': max(0, end - start)},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.count for f in files),
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msgtype,
                                'serialization_format': 'cdr',
                                'offered_qos_profiles': t.qos_profiles,
                                'type_description_hash': t.type_hash},
             'message_count': t.count} for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': f.path.name,
                   'starting_time': {'nanoseconds_since_epoch': f.start_ns},
                   'duration': {'nanoseconds': max(0, f.end_ns - f.start_ns)},
                   'message_count': f.count} for f in files],
        'custom_data': dict(custom_data or {}),
        'ros_distro': os.environ.get('ROS_DISTRO') or 'jazzy',
    }}


# libyaml's emitter writes the same text as PyYAML's safe dumper, several times faster
# (metadata.yaml is rewritten at every flush)
_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


def write_metadata(directory: pathlib.Path, metadata: Mapping[str, Any]) -> None:
    """metadata.yaml, replaced atomically (a reader never sees half of it)."""
    text = yaml.dump(dict(metadata), Dumper=_DUMPER, default_flow_style=False, sort_keys=False)
    tmp = directory / 'metadata.yaml.tmp'
    tmp.write_text(text, encoding='utf-8')
    os.replace(tmp, directory / 'metadata.yaml')

