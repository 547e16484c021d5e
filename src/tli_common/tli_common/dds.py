"""The transport our processes use: Fast DDS with a shared-memory segment sized for frames.

Fast DDS keeps a sample's shared-memory buffers in the sender's segment (512 kB by default) and
overwrites the oldest once it is full, read or not: a 640x480 colour + depth frame set (2 MB)
does not fit, and most sets are lost on the way to any subscriber. `use_large_frames` points
Fast DDS at `share/tli_common/dds/fastdds_large_frames.xml` (32 MB) before rclpy starts, unless
the user chose a transport configuration of their own: their profile file, another RMW.
"""

from __future__ import annotations

from collections.abc import MutableMapping
import os
import pathlib
import re

PROFILE_NAME = 'fastdds_large_frames.xml'
# Environment variables through which a user gives Fast DDS a configuration of their own.
USER_SETTINGS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                 'FASTDDS_BUILTIN_TRANSPORTS')
# Profile files Fast DDS loads from the working directory on its own.
WORKING_DIRECTORY_PROFILES = ('DEFAULT_FASTRTPS_PROFILES.xml', 'DEFAULT_FASTDDS_PROFILES.xml')
FAST_DDS = 'rmw_fastrtps_cpp'


def profile_path() -> pathlib.Path | None:
    """The installed profile, or None when tli_common's share directory does not hold it."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = pathlib.Path(get_package_share_directory('tli_common'))
    except Exception:   # noqa: BLE001 - not installed through ament: no profile to give
        return None
    path = share / 'dds' / PROFILE_NAME
    return path if path.is_file() else None


def user_transport(environ: MutableMapping[str, str] | None = None,
                   cwd: pathlib.Path | None = None) -> str | None:
    """What the user set that decides the transport themselves (None: nothing)."""
    environ = os.environ if environ is None else environ
    rmw = environ.get('RMW_IMPLEMENTATION', '')
    if rmw and rmw != FAST_DDS:
        return f'RMW_IMPLEMENTATION={rmw}'
    ours = str(profile_path())
    for name in USER_SETTINGS:
        if environ.get(name) and environ[name] != ours:   # ours: a parent TLI process set it
            return f'{name}={environ[name]}'
    here = pathlib.Path.cwd() if cwd is None else cwd
    for name in WORKING_DIRECTORY_PROFILES:
        if (here / name).is_file():
            return str(here / name)
    return None


def use_large_frames(environ: MutableMapping[str, str] | None = None,
                     cwd: pathlib.Path | None = None) -> str:
    """Give Fast DDS the large-frames profile unless the user configured the transport; call
    before rclpy.init. Returns one line that says which configuration this process uses."""
    environ = os.environ if environ is None else environ
    own = user_transport(environ, cwd)
    if own is not None:
        return f'transport: yours ({own})'
    path = profile_path()
    if path is None:
        return (f'transport: Fast DDS defaults ({PROFILE_NAME} is not installed): frame sets '
                'larger than 512 kB may be lost')
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)
    return f'transport: Fast DDS, {segment_mb(path):g} MB shared-memory segment ({path})'


def segment_mb(path: pathlib.Path) -> float:
    """The shared-memory segment size a profile file sets [MB] (0 when it sets none)."""
    found = re.search(r'<segment_size>\s*(\d+)\s*</segment_size>', path.read_text())
    return int(found.group(1)) / 2**20 if found else 0.0
