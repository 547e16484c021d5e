"""Two "hosts" for tests: network namespaces joined by a lossy_link.py link, removed afterwards.

Each namespace has only its loopback and the link's TUN device (10.231.<k>.1 and .2); no
route leads anywhere else, so the traffic of the processes started in them stays between the
two. Tests that need them skip (with the reason) where this is not root or has no `ip netns`.
"""

from __future__ import annotations

import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

import pytest

LINK = pathlib.Path(__file__).with_name('lossy_link.py')


def unavailable() -> str:
    """Why two namespaces cannot be made here ('' : they can)."""
    if os.geteuid() != 0:
        return 'network namespaces need root'
    if shutil.which('ip') is None:
        return 'no ip (iproute2)'
    if not os.path.exists('/dev/net/tun'):
        return 'no /dev/net/tun'
    probe = f'tli-probe-{os.getpid()}'
    made = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f'ip netns add failed: {made.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'del', probe], capture_output=True)
    return ''


def skip_unless_netns() -> None:
    reason = unavailable()
    if reason:
        pytest.skip(reason)


def _ip(*args: str) -> None:
    subprocess.run(['ip', *args], check=True, capture_output=True, text=True)


class TwoHosts:
    """Namespaces ``a`` and ``b`` (addresses ``address['a']``, ``address['b']``) joined by a
    link with `loss` and `delay`; `cut()` / `restore()` take it down and up."""

    def __init__(self, loss: float = 0.0, delay: float = 0.0, seed: int = 0,
                 max_seconds: float = 600.0) -> None:
        tag = f'{os.getpid() % 10000}-{time.monotonic_ns() % 100000}'
        self.names = {'a': f'tli-a-{tag}', 'b': f'tli-b-{tag}'}
        octet = os.getpid() % 200 + 20
        self.address = {'a': f'10.231.{octet}.1', 'b': f'10.231.{octet}.2'}
        self.processes: list[subprocess.Popen] = []
        self.link = None
        self.link_report = ''
        for name in self.names.values():
            _ip('netns', 'add', name)
            _ip('-n', name, 'link', 'set', 'lo', 'up')
        try:
            self.link = subprocess.Popen(
                [sys.executable, str(LINK), self.names['a'], self.names['b'],
                 '--loss', str(loss), '--delay', str(delay), '--seed', str(seed),
                 '--max-seconds', str(max_seconds)],
                stdout=subprocess.PIPE, text=True)
            line = self.link.stdout.readline().strip()
            if line != 'ready':
                raise RuntimeError(f'lossy_link did not start: {line!r}')
            for side, name in self.names.items():
                _ip('-n', name, 'addr', 'add', f'{self.address[side]}/24', 'dev', 'tli0')
                _ip('-n', name, 'link', 'set', 'tli0', 'up', 'multicast', 'on')
                _ip('-n', name, 'route', 'add', '224.0.0.0/4', 'dev', 'tli0')
        except BaseException:
            self.close()
            raise

    def popen(self, side: str, argv: list[str], **kwargs) -> subprocess.Popen:
        """A process on host `side` (started in its namespace), stopped at close()."""
        process = subprocess.Popen(['ip', 'netns', 'exec', self.names[side], *argv], **kwargs)
        self.processes.append(process)
        return process

    def cut(self) -> None:
        self.link.send_signal(signal.SIGUSR1)

    def restore(self) -> None:
        self.link.send_signal(signal.SIGUSR2)

    def close(self) -> None:
        for process in self.processes:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in self.processes:
            try:
                process.wait(15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        if self.link is not None and self.link.poll() is None:
            self.link.send_signal(signal.SIGTERM)
            try:
                self.link_report = self.link.communicate(timeout=10)[0].strip()
            except subprocess.TimeoutExpired:
                self.link.kill()
                self.link.wait()
        for name in self.names.values():
            subprocess.run(['ip', 'netns', 'del', name], capture_output=True)

    def __enter__(self) -> TwoHosts:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
