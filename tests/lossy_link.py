"""A link between two network namespaces that can lose, delay and cut packets.

This kernel has no netem, so the link is a TUN device in each namespace and this process
between them: every IP packet one side sends is read from its TUN device and, unless dropped,
written to the other side's after the delay. Nothing leaves the two namespaces.

    python lossy_link.py NS_A NS_B [--loss P] [--delay S] [--seed N] [--max-seconds S]

Ready when it prints ``ready`` (both devices exist; the caller gives them addresses). SIGUSR1
cuts the link (everything dropped), SIGUSR2 restores it; SIGINT/SIGTERM or --max-seconds end
it, with a line of counts (forwarded, lost, cut) on stdout.
"""

from __future__ import annotations

import argparse
import ctypes
import fcntl
import heapq
import os
import random
import select
import signal
import struct
import sys
import time

CLONE_NEWNET = 0x40000000
TUNSETIFF = 0x400454CA
IFF_TUN = 0x0001
IFF_NO_PI = 0x1000
DEVICE = 'tli0'

_libc = ctypes.CDLL('libc.so.6', use_errno=True)


def _enter(netns_path: str) -> None:
    fd = os.open(netns_path, os.O_RDONLY)
    try:
        if _libc.setns(fd, CLONE_NEWNET) != 0:
            err = ctypes.get_errno()
            raise OSError(err, f'setns {netns_path}: {os.strerror(err)}')
    finally:
        os.close(fd)


def open_tun(namespace: str) -> int:
    """A TUN device named DEVICE in `namespace`, open for reading and writing (non-blocking)."""
    _enter(f'/run/netns/{namespace}')
    fd = os.open('/dev/net/tun', os.O_RDWR | os.O_NONBLOCK)
    fcntl.ioctl(fd, TUNSETIFF, struct.pack('16sH', DEVICE.encode(), IFF_TUN | IFF_NO_PI))
    return fd


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('a')
    parser.add_argument('b')
    parser.add_argument('--loss', type=float, default=0.0, help='probability a packet is lost')
    parser.add_argument('--delay', type=float, default=0.0, help='one-way delay [s]')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--max-seconds', type=float, default=600.0)
    args = parser.parse_args(argv)

    own = '/proc/self/ns/net'
    home = os.open(own, os.O_RDONLY)
    fds = {open_tun(args.a): None, open_tun(args.b): None}
    if _libc.setns(home, CLONE_NEWNET) != 0:
        raise OSError(ctypes.get_errno(), 'setns back')
    fa, fb = list(fds)
    other = {fa: fb, fb: fa}
    rng = random.Random(args.seed)
    state = {'cut': False, 'stop': False}
    counts = {'forwarded': 0, 'lost': 0, 'cut': 0}

    def cut(_s, _f):
        state['cut'] = True

    def restore(_s, _f):
        state['cut'] = False

    def stop(_s, _f):
        state['stop'] = True
    signal.signal(signal.SIGUSR1, cut)
    signal.signal(signal.SIGUSR2, restore)
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    print('ready', flush=True)

    queue: list[tuple[float, int, int, bytes]] = []   # (due, order, fd, packet)
    order = 0
    end = time.monotonic() + args.max_seconds
    while not state['stop'] and time.monotonic() < end:
        now = time.monotonic()
        while queue and queue[0][0] <= now:
            _, _, fd, packet = heapq.heappop(queue)
            try:
                os.write(fd, packet)
                counts['forwarded'] += 1
            except OSError:     # the device is down (the namespace is going away)
                counts['lost'] += 1
        wait = min(0.05, max(0.0, queue[0][0] - now)) if queue else 0.05
        try:
            readable, _, _ = select.select([fa, fb], [], [], wait)
        except InterruptedError:
            continue
        for fd in readable:
            while True:
                try:
                    packet = os.read(fd, 65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break
                if state['cut']:
                    counts['cut'] += 1
                elif args.loss > 0 and rng.random() < args.loss:
                    counts['lost'] += 1
                else:
                    order += 1
                    heapq.heappush(queue, (time.monotonic() + args.delay, order, other[fd],
                                           packet))
    print(' '.join(f'{k}={v}' for k, v in counts.items()), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
