"""Replay a rosbag2 MCAP bag into the graph, with its recorded timing (like ``ros2 bag play``).

    ros2 run tli_bringup replay BAG [--rate R] [--loop] [--start-offset S] [--topics T ...]
        [--exclude-topics T ...] [--remap OLD:=NEW ...] [--clock [HZ]] [--start-paused]
        [--delay S] [--wait-for-subscribers S] [--ros-args ...]
    tli_replay BAG ...                    # the same, as a console command

Any rosbag2 bag with MCAP storage plays: ours or one another recorder wrote (read with rosbags;
messages are published as the recorded CDR bytes, never decoded). Each topic is published with a
QoS made from the bag's ``offered_qos_profiles`` (reliable / transient local only when every
recorded publisher was). A type this installation does not know is refused by name (its topic is
skipped, the rest plays). ``--clock`` publishes /clock at HZ (40) with the bag time of the play
head, so that nodes with ``use_sim_time`` follow the bag (a recorded /clock is then not played).

As rosbag2's player, the node (``replay``) offers services: ``~/pause``, ``~/resume``,
``~/toggle_paused``, ``~/is_paused`` and ``~/play_next`` (while paused: publish the next message
now), all std_srvs/Trigger (rosbag2_interfaces is not installed everywhere); pausing holds the
bag time. At the end it waits up to 5 s for reliable subscribers to acknowledge what it sent.

The schedule (which messages, when, paused or not) is `Schedule`, plain Python; `ReplayNode` is
the ROS side: publishers, the play thread, the services.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
import pathlib
import sys
import threading
import time
from typing import Any

# --- the schedule (no ROS) -----------------------------------------------------------------------


@dataclass
class Options:
    bag: pathlib.Path
    rate: float = 1.0
    loop: bool = False
    start_offset: float = 0.0           # [s] from the bag's first message
    topics: tuple[str, ...] = ()        # only these ('' : all)
    exclude: tuple[str, ...] = ()
    remap: dict[str, str] = field(default_factory=dict)
    clock_hz: float = 0.0               # 0: no /clock
    start_paused: bool = False
    delay: float = 0.0                  # [s] before playing
    wait_for_subscribers: float = 0.0   # [s] at most, until every played topic has one

    def __post_init__(self) -> None:
        if not (self.rate > 0 and self.rate < float('inf')):
            raise ValueError(f'--rate must be > 0, got {self.rate}')
        if min(self.start_offset, self.delay, self.clock_hz, self.wait_for_subscribers) < 0:
            raise ValueError('--start-offset, --delay, --clock and --wait-for-subscribers must '
                             'not be negative')
        for old, new in self.remap.items():
            if not old.startswith('/') or not new.startswith('/'):
                raise ValueError(f'--remap takes absolute topic names: {old}:={new}')


class Schedule:
    """When each message is due: bag time -> wall time at `rate`, held while paused.

    `clock` is the monotonic wall clock (a parameter so that tests can drive it)."""

    def __init__(self, rate: float, clock=time.monotonic) -> None:
        self.rate = float(rate)
        self.clock = clock
        self._lock = threading.Condition()
        self._bag0 = 0
        self._wall0 = 0.0
        self._paused_at: float | None = None
        self._next = 0          # play_next requests pending
        self.stopped = False

    def start(self, bag_time_ns: int, paused: bool = False) -> None:
        with self._lock:
            self._bag0, self._wall0 = int(bag_time_ns), self.clock()
            self._paused_at = self._wall0 if paused else None

    def now_bag(self) -> int:
        """The bag time of the play head [ns] (held while paused)."""
        with self._lock:
            wall = self._paused_at if self._paused_at is not None else self.clock()
            return self._bag0 + int((wall - self._wall0) * self.rate * 1e9)

    def due(self, bag_time_ns: int) -> float:
        with self._lock:
            return self._wall0 + (bag_time_ns - self._bag0) / (self.rate * 1e9)

    @property
    def paused(self) -> bool:
        with self._lock:
            return self._paused_at is not None

    def pause(self) -> bool:
        with self._lock:
            if self._paused_at is not None:
                return False
            self._paused_at = self.clock()
            self._lock.notify_all()
            return True

    def resume(self) -> bool:
        with self._lock:
            if self._paused_at is None:
                return False
            self._wall0 += self.clock() - self._paused_at   # the pause does not count
            self._paused_at = None
            self._lock.notify_all()
            return True

    def play_next(self) -> bool:
        """While paused: let the next message go now. False when not paused."""
        with self._lock:
            if self._paused_at is None:
                return False
            self._next += 1
            self._lock.notify_all()
            return True

    def stop(self) -> None:
        with self._lock:
            self.stopped = True
            self._lock.notify_all()

    def wait_for(self, bag_time_ns: int, poll: float = 0.05) -> bool:
        """Block until the message at `bag_time_ns` is due; False when stopped."""
        with self._lock:
            while not self.stopped:
                if self._paused_at is not None:
                    if self._next > 0:
                        self._next -= 1
                        # the play head moves to this message; it stays paused there
                        self._bag0 = int(bag_time_ns)
                        self._wall0 = self._paused_at
                        return True
                    self._lock.wait(poll)
                    continue
                left = self._wall0 + (bag_time_ns - self._bag0) / (self.rate * 1e9) \
                    - self.clock()
                if left <= 0:
                    return True
                self._lock.wait(min(left, poll))
            return False


def selected(topics: Sequence[str], options: Options) -> list[str]:
    """The bag's topics that play, in the bag's order."""
    chosen = [t for t in topics if (not options.topics or t in options.topics)
              and t not in options.exclude]
    if options.clock_hz > 0:
        chosen = [t for t in chosen if t != '/clock']
    return chosen


# --- the ROS side --------------------------------------------------------------------------------


def qos_from_offered(offered: Sequence[Any]):
    """A publisher QoS that every recorded subscriber could have matched (rosbag2's choice)."""
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

    depth = max([int(getattr(q, 'depth', 0) or 0) for q in offered] + [10])
    reliable = bool(offered) and all(q.reliability.name == 'RELIABLE' for q in offered)
    latched = bool(offered) and all(q.durability.name == 'TRANSIENT_LOCAL' for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable or not offered
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def _message_class(msgtype: str):
    from tli_common.conversions import message_class
    try:
        return message_class(msgtype)
    except ValueError:
        return None


class ReplayNode:
    """Publishes a bag's messages on their topics with the recorded timing."""

    def __init__(self, options: Options, context=None, node_name: str = 'replay') -> None:
        from rclpy.node import Node
        from rosbags.rosbag2 import Reader
        from std_srvs.srv import Trigger

        self.options = options
        if not (options.bag / 'metadata.yaml').exists():
            raise ValueError(f'{options.bag} is not a rosbag2 bag (no metadata.yaml)')
        self.reader = Reader(options.bag)
        self.reader.open()
        self.node = Node(node_name, context=context)
        self.schedule = Schedule(options.rate)
        self.published = 0
        self.refused: dict[str, str] = {}        # topic -> its unknown type
        self._publishers: dict[int, Any] = {}    # connection id -> publisher
        topics = list(dict.fromkeys(c.topic for c in self.reader.connections))
        playing = set(selected(topics, options))
        by_topic: dict[str, list] = {}
        for c in self.reader.connections:
            if c.topic in playing:
                by_topic.setdefault(c.topic, []).append(c)
        self.connections = []
        for topic, connections in by_topic.items():
            msgtype = connections[0].msgtype
            cls = _message_class(msgtype)
            if cls is None:
                self.refused[topic] = msgtype
                self.node.get_logger().warning(
                    f'{topic}: type {msgtype} is not installed here; not played')
                continue
            offered = [q for c in connections
                       for q in (getattr(c.ext, 'offered_qos_profiles', None) or [])]
            publisher = self.node.create_publisher(
                cls, options.remap.get(topic, topic), qos_from_offered(offered))
            for c in connections:
                self._publishers[c.id] = publisher
                self.connections.append(c)
        self._clock_pub = None
        if options.clock_hz > 0:
            from rclpy.qos import QoSProfile
            from rosgraph_msgs.msg import Clock
            self._clock_pub = self.node.create_publisher(Clock, '/clock', QoSProfile(depth=10))
            self.node.create_timer(1.0 / options.clock_hz, self._publish_clock)
        for name, handler in (('pause', self._on_pause), ('resume', self._on_resume),
                              ('toggle_paused', self._on_toggle), ('is_paused', self._on_is),
                              ('play_next', self._on_next)):
            self.node.create_service(Trigger, f'~/{name}', handler)
        self._thread: threading.Thread | None = None
        self.finished = threading.Event()
        self.node.get_logger().info(
            f'{options.bag}: {len(self.connections)} connection(s) on '
            f'{len(set(c.topic for c in self.connections))} topic(s) to play'
            + (f'; refused {self.refused}' if self.refused else ''))

    # --- playing ---------------------------------------------------------------------------

    def start(self) -> None:
        self._thread = threading.Thread(target=self._play, name='replay', daemon=True)
        self._thread.start()

    def _messages(self, start: int) -> Iterator[tuple[Any, int, bytes]]:
        return self.reader.messages(connections=self.connections, start=start)

    def _play(self) -> None:
        try:
            if self.options.delay > 0:
                time.sleep(self.options.delay)
            self._wait_for_subscribers()
            passes = 0
            start = self.reader.start_time + int(self.options.start_offset * 1e9)
            while not self.schedule.stopped:
                passes += 1
                self.schedule.start(start, paused=self.options.start_paused and passes == 1)
                for connection, stamp, data in self._messages(start):
                    if not self.schedule.wait_for(stamp):
                        return
                    self._publishers[connection.id].publish(bytes(data))
                    self.published += 1
                if not self.options.loop:
                    break
            for publisher in set(self._publishers.values()):
                publisher.wait_for_all_acked(_duration(5.0))
        finally:
            self.finished.set()

    def _wait_for_subscribers(self) -> None:
        """Messages sent before a subscriber is matched are lost: wait (bounded) for one on
        every played topic, and a moment more for the matching to settle."""
        limit = self.options.wait_for_subscribers
        if limit <= 0:
            return
        deadline = time.monotonic() + limit
        publishers = {p.topic_name: p for p in self._publishers.values()}
        while time.monotonic() < deadline and not self.schedule.stopped:
            lonely = [t for t, p in publishers.items() if p.get_subscription_count() == 0]
            if not lonely:
                time.sleep(0.5)
                return
            time.sleep(0.05)
        self.node.get_logger().warning(f'no subscriber after {limit:.0f} s on {lonely}; '
                                       'playing anyway')

    def _publish_clock(self) -> None:
        from rosgraph_msgs.msg import Clock

        from tli_common.conversions import ns_to_stamp
        if self._thread is not None and not self.finished.is_set():
            self._clock_pub.publish(Clock(clock=ns_to_stamp(self.schedule.now_bag())))

    def stop(self) -> None:
        self.schedule.stop()
        if self._thread is not None:
            self._thread.join(5.0)
        self.reader.close()

    # --- services --------------------------------------------------------------------------

    def _answer(self, response, success: bool, message: str):
        response.success, response.message = bool(success), message
        return response

    def _on_pause(self, request, response):
        return self._answer(response, self.schedule.pause(), 'paused')

    def _on_resume(self, request, response):
        return self._answer(response, self.schedule.resume(), 'playing')

    def _on_toggle(self, request, response):
        if self.schedule.paused:
            self.schedule.resume()
            return self._answer(response, True, 'playing')
        self.schedule.pause()
        return self._answer(response, True, 'paused')

    def _on_is(self, request, response):
        paused = self.schedule.paused
        return self._answer(response, paused, 'paused' if paused else 'playing')

    def _on_next(self, request, response):
        before = self.published
        if not self.schedule.play_next():
            return self._answer(response, False, 'not paused: play_next only while paused')
        deadline = time.monotonic() + 2.0
        while self.published == before and time.monotonic() < deadline \
                and not self.finished.is_set():
            time.sleep(0.005)
        done = self.published > before
        return self._answer(response, done, f'published message {self.published}' if done
                            else 'no message left')


def _duration(seconds: float):
    from rclpy.duration import Duration
    return Duration(seconds=seconds)


def parse(argv: Sequence[str]) -> tuple[Options, list[str]]:
    argv = list(argv)
    ros = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    ours = argv[:len(argv) - len(ros)]
    parser = argparse.ArgumentParser(prog='replay', description=__doc__.splitlines()[0])
    parser.add_argument('bag', type=pathlib.Path, help='rosbag2 bag directory (MCAP storage)')
    parser.add_argument('--rate', type=float, default=1.0)
    parser.add_argument('--loop', action='store_true')
    parser.add_argument('--start-offset', type=float, default=0.0, help='[s] into the bag')
    parser.add_argument('--topics', nargs='+', default=[], help='only these topics')
    parser.add_argument('--exclude-topics', nargs='+', default=[])
    parser.add_argument('--remap', nargs='+', default=[], metavar='OLD:=NEW',
                        help='publish a recorded topic under another name')
    parser.add_argument('--clock', type=float, nargs='?', const=40.0, default=0.0,
                        metavar='HZ', help='publish /clock (default 40 Hz when given)')
    parser.add_argument('--start-paused', action='store_true')
    parser.add_argument('--delay', type=float, default=0.0, help='[s] before playing')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds until every played topic has a subscriber')
    args = parser.parse_args(ours)
    remap = {}
    for rule in args.remap:
        if ':=' not in rule:
            parser.error(f'--remap takes OLD:=NEW, got {rule!r}')
        old, new = rule.split(':=', 1)
        remap[old] = new
    try:
        options = Options(bag=args.bag, rate=args.rate, loop=args.loop,
                          start_offset=args.start_offset, topics=tuple(args.topics),
                          exclude=tuple(args.exclude_topics), remap=remap,
                          clock_hz=args.clock, start_paused=args.start_paused,
                          delay=args.delay, wait_for_subscribers=args.wait_for_subscribers)
    except ValueError as err:
        parser.error(str(err))
    return options, ros


def main(argv: Sequence[str] | None = None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rosbags.rosbag2 import ReaderError

    options, ros = parse(sys.argv[1:] if argv is None else argv)
    rclpy.init(args=['replay', *ros] if ros else None)
    replay = None
    try:
        try:
            replay = ReplayNode(options)
        except (ValueError, OSError, ReaderError) as err:
            print(f'replay: {err}', file=sys.stderr)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(replay.node)
        replay.start()
        while rclpy.ok() and not replay.finished.is_set():
            executor.spin_once(timeout_sec=0.1)
        print(f'replay: {replay.published} message(s) published'
              + (f'; not played (types not installed): {replay.refused}'
                 if replay.refused else ''), flush=True)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if replay is not None:
            replay.stop()
            replay.node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
