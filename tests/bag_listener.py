"""A subscriber process of its own that counts what arrives on topics, for replay tests.

    python tests/bag_listener.py TOPIC:TYPE[:best_effort] ... [--quiet S] [--timeout S]

Prints ``ready`` once its subscriptions exist, then, when no message came for ``--quiet``
seconds after the first one (or at ``--timeout``, or on SIGTERM / SIGINT), one JSON line:
``{"counts": {topic: n}, "first": {topic: data of the first message (hex)}}``. Subscriptions are
reliable with KEEP_ALL history (best effort where asked), and take the serialized bytes, so the
counts are what the middleware delivered, not what a decoder accepted.
"""

import argparse
import json
import signal
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('topics', nargs='+', help='TOPIC:TYPE[:best_effort]')
    parser.add_argument('--quiet', type=float, default=3.0)
    parser.add_argument('--timeout', type=float, default=120.0)
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node('bag_listener')
    counts: dict[str, int] = {}
    first: dict[str, str] = {}
    last = [None]

    def on_message(topic: str, data: bytes) -> None:
        counts[topic] = counts.get(topic, 0) + 1
        first.setdefault(topic, bytes(data).hex())
        last[0] = time.monotonic()

    from tli_common.conversions import message_class
    for spec in args.topics:
        topic, msgtype, *rest = spec.split(':')
        reliability = ReliabilityPolicy.BEST_EFFORT if rest == ['best_effort'] \
            else ReliabilityPolicy.RELIABLE
        counts[topic] = 0
        node.create_subscription(
            message_class(msgtype), topic, lambda data, t=topic: on_message(t, data),
            QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=reliability), raw=True)
    stop = [False]
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.__setitem__(0, True))
    print('ready', flush=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    began = time.monotonic()
    try:
        while not stop[0] and time.monotonic() - began < args.timeout:
            executor.spin_once(timeout_sec=0.05)
            if last[0] is not None and time.monotonic() - last[0] > args.quiet:
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    print(json.dumps({'counts': counts, 'first': first}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
