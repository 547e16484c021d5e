"""ROS domains for rounds that share a machine, however many processes or Ray nodes run them.

A round runs its whole graph on one ROS domain (discovery on the local host). Two rounds on
the same machine must never share one, whichever process, pool or Ray node runs them: each
holds an exclusive lock on a file named after its domain in the machine's temporary folder
while it runs. The kernel drops the lock when the holder ends in any way (a killed worker
included), so nothing is ever left taken.
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import fcntl
import os
import pathlib
import socket
import tempfile
import time

# Fast DDS derives its ports from the domain id; the project keeps ids below this bound
DOMAIN_LIMIT = 230
LOCK_FOLDER = 'tli_ros_domains'


class NoFreeDomain(RuntimeError):
    """Every domain of the block stayed taken for the whole wait."""


def block(base: int, size: int) -> list[int]:
    """The domains a caller on `base` gives its rounds: base + 1 .. base + size (wrapping
    below DOMAIN_LIMIT), as `tli_experiment --jobs` has always used them."""
    if size < 1:
        raise ValueError(f'a domain block needs at least one domain, not {size}')
    return [(base + k) % DOMAIN_LIMIT for k in range(1, size + 1)]


def lock_folder(folder: str | os.PathLike | None = None) -> pathlib.Path:
    path = pathlib.Path(folder or tempfile.gettempdir()) / LOCK_FOLDER
    path.mkdir(parents=True, exist_ok=True)
    return path


@contextlib.contextmanager
def domain_lease(domains: list[int], wait: float = 120.0, poll: float = 0.2,
                 folder: str | os.PathLike | None = None) -> Iterator[int]:
    """Hold one domain of `domains` that no other holder on this machine has, for the
    duration of the block; waits up to `wait` s for one to come free, then NoFreeDomain."""
    path = lock_folder(folder)
    deadline = time.monotonic() + wait
    while True:
        for domain in domains:
            fd = os.open(path / f'domain_{domain:03d}.lock', os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            try:
                # who holds it, for a person looking at the folder
                os.ftruncate(fd, 0)
                os.write(fd, f'{socket.gethostname()} {os.getpid()}\n'.encode())
                yield domain
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
                os.close(fd)
            return
        if time.monotonic() >= deadline:
            raise NoFreeDomain(
                f'no free ROS domain among {domains[0]}..{domains[-1]} on '
                f'{socket.gethostname()} within {wait:.0f} s (held by others in {path}): '
                'give the run another ROS_DOMAIN_ID or a larger domain block')
        time.sleep(poll)
