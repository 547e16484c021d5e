"""Replay any bag into the graph, with its recorded timing (like ``ros2 bag play``).

    ros2 run tli_bringup replay BAG [--rate R] [--loop] [--start-offset S]
        [--playback-duration S] [--topics T ...] [--exclude-topics T ...] [--remap OLD:=NEW ...]
        [--clock [HZ]] [--start-paused] [--delay S] [--wait-for-subscribers S]
        [--wait-for-matching S | --no-wait-for-matching] [--wait-for-acks S] [--ros-args ...]
    tli_replay BAG ...                    # the same, as a console command

Every bag `tli_common.bag_reader` reads plays: a rosbag2 directory (MCAP or sqlite3, split or
not, with or without metadata.yaml) or a single .mcap / .db3 file, ours or another writer's.
Messages are published as the recorded CDR bytes, never decoded. Each topic gets a QoS made from
the recorded ``offered_qos_profiles`` (reliable / transient local only when every recorded
publisher was) and a history deep enough for the bag's rate (`history_depth`). A type this
installation does not know, a topic that is not CDR, and a second type on one topic are refused
by name (the rest plays); so are ``--topics`` the bag does not hold.

Before the first message the player waits (at most ``--wait-for-matching`` seconds, 5 by
default; said in one line) until its publishers have matched every subscriber already on the
graph, as discovery finds them: messages published before a subscriber matched are lost to it.
``--wait-for-subscribers S`` waits longer, until every played topic has a subscriber. At the end
it waits (up to ``--wait-for-acks``, 30 s) for reliable subscribers to acknowledge what it sent,
then prints per topic how many messages it published against how many the bag holds in the
selection; a shortfall that is not the selection's or an uninstalled type's, and messages a
reliable subscriber had not acknowledged when the wait ended, are an error (exit status 1, with
the reason). Exit status 2: not a bag, bad options, or nothing to play.

As rosbag2's player, the node (``replay``) offers services: ``~/pause``, ``~/resume``,
``~/toggle_paused``, ``~/is_paused`` and ``~/play_next`` (while paused: publish the next message
now), all std_srvs/Trigger (rosbag2_interfaces is not installed everywhere); pausing holds the
bag time. ``--clock`` publishes /clock at HZ (40) with the bag time of the play head, so that
nodes with ``use_sim_time`` follow the bag (a recorded /clock is then not played).

The plan (which topics play, with which depth, how many messages) and the schedule are plain
Python (`plan`, `Schedule`, `Tally`); `ReplayNode` is the ROS side: publishers, the play thread,
the services.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
import pathlib
import sys
import threading
import time
from typing import Any

# A sample stays in a reliable writer's history until every reliable reader has acknowledged
# it; a reader that missed it asks again at the writer's next heartbeat (Fast DDS: every 3 s).
# The history holds what is published in this much wall time, so a burst is repaired, not lost.
HISTORY_WINDOW_S = 5.0
MIN_DEPTH = 10                # rosbag2's and rclpy's default depth
MAX_DEPTH = 10_000            # memory bound: a deeper burst is said, not silently lost
DISCOVERY_QUIET_S = 1.0       # the graph unchanged this long: discovery has found what is there

# --- the plan and the schedule (no ROS) ---------------------------------------------------------


@dataclass
class Options:
    bag: pathlib.Path
    rate: float = 1.0
    loop: bool = False
    start_offset: float = 0.0           # [s] from the bag's first message
    duration: float = 0.0               # [s] of bag time played from there (0: to the end)
    topics: tuple[str, ...] = ()        # only these ('' : all)
    exclude: tuple[str, ...] = ()
    remap: dict[str, str] = field(default_factory=dict)
    clock_hz: float = 0.0               # 0: no /clock
    start_paused: bool = False
    delay: float = 0.0                  # [s] before playing
    wait_for_matching: float = 5.0      # [s] at most, for the subscribers already there (0: no)
    wait_for_subscribers: float = 0.0   # [s] at most, until every played topic has one
    wait_for_acks: float = 30.0         # [s] at most, at the end, for reliable subscribers

    def __post_init__(self) -> None:
        if not (self.rate > 0 and self.rate < float('inf')):
            raise ValueError(f'--rate must be > 0, got {self.rate}')
        if not all(0 <= v < float('inf') for v in (
                self.start_offset, self.delay, self.clock_hz, self.wait_for_subscribers,
                self.wait_for_matching, self.duration, self.wait_for_acks)):
            raise ValueError('--start-offset, --playback-duration, --delay, --clock, '
                             '--wait-for-matching, --wait-for-subscribers and --wait-for-acks '
                             'take finite values >= 0')
        for old, new in self.remap.items():
            if not old or not new:
                raise ValueError(f'--remap takes OLD:=NEW topic names: {old}:={new}')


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


def message_type_name(msgtype: str) -> str:
    """The installed name of a recorded type: 'pkg/Name' (as some writers name it) is
    'pkg/msg/Name'."""
    parts = msgtype.split('/')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 and all(parts) else msgtype


def peak_in_window(stamps: Iterable[int], window_ns: int) -> int:
    """The most messages whose stamps fall within any `window_ns` (a burst's size)."""
    import numpy as np

    times = np.sort(np.fromiter(stamps, dtype=np.int64))
    if times.size == 0:
        return 0
    ends = np.searchsorted(times, times + max(int(window_ns), 0), side='right')
    return int((ends - np.arange(times.size)).max())


def history_depth(offered: Sequence[Any], peak: int) -> int:
    """Publisher depth: the recorded depth, at least MIN_DEPTH, and for a volatile topic at
    least the bag's peak in HISTORY_WINDOW_S (bounded by MAX_DEPTH). A latched topic keeps the
    recorded depth: it is what a late subscriber gets."""
    recorded = max([int(getattr(q, 'depth', 0) or 0) for q in offered] + [0])
    if offered and all(q.durability.name == 'TRANSIENT_LOCAL' for q in offered):
        return max(recorded, 1)
    return min(max(recorded, MIN_DEPTH, peak), MAX_DEPTH)


def qos_from_offered(offered: Sequence[Any], depth: int | None = None):
    """A publisher QoS that every recorded subscriber could have matched (rosbag2's choice),
    and durable (TRANSIENT_LOCAL) wherever it is reliable: a durable publisher matches
    volatile subscribers as well, and the readers that keep TLI's events (memory, the
    recorder) ask for durability, which a bag recorded from volatile publishers does not
    offer. A subscription that asks for durability gets up to `depth` messages already played
    when it joins late."""
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

    if depth is None:
        depth = history_depth(offered, 0)
    reliable = bool(offered) and all(q.reliability.name == 'RELIABLE' for q in offered)
    latched = bool(offered) and all(q.durability.name == 'TRANSIENT_LOCAL' for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=ReliabilityPolicy.RELIABLE if reliable or not offered
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched or reliable
                      or not offered else DurabilityPolicy.VOLATILE)


@dataclass
class TopicPlan:
    """One topic of the bag in the selection: what plays and what does not, and why."""

    topic: str                          # as recorded
    name: str                           # as published (after --remap)
    msgtype: str
    connections: list = field(default_factory=list)     # bag_reader.Connection, played
    expected: int = 0                   # messages the bag holds for it in the time range
    refused: dict[str, int] = field(default_factory=dict)   # reason -> messages not played
    depth: int = MIN_DEPTH
    peak: int = 0
    offered: list = field(default_factory=list)

    @property
    def plays(self) -> bool:
        return bool(self.connections)


@dataclass
class Plan:
    """What a replay of this bag with these options publishes."""

    topics: list[TopicPlan]
    start_ns: int | None                # None: the bag holds no message
    stop_ns: int | None                 # exclusive; None: to the end
    warnings: list[str] = field(default_factory=list)

    @property
    def playing(self) -> list[TopicPlan]:
        return [t for t in self.topics if t.plays]


def plan(reader, options: Options, installed: Callable[[str], bool]) -> Plan:
    """Which of the bag's topics play (and with which depth), and how many messages the bag
    holds for each in the selected time range. `installed(msgtype)` tells whether a type can
    be published here."""
    warnings = []
    in_bag = list(dict.fromkeys(c.topic for c in reader.connections))
    for flag, names in (('--topics', options.topics), ('--exclude-topics', options.exclude),
                        ('--remap', tuple(options.remap))):
        absent = [n for n in names if n not in in_bag]
        if absent:
            warnings.append(f'{flag} names {", ".join(absent)}, which the bag does not hold')
    start = stop = None
    if reader.start_ns is not None:
        start = reader.start_ns + int(round(options.start_offset * 1e9))
        stop = start + int(round(options.duration * 1e9)) if options.duration > 0 else None
        if start > reader.end_ns:
            warnings.append(f'--start-offset {options.start_offset:g} s is past the last message '
                            f'of the bag ({(reader.end_ns - reader.start_ns) / 1e9:.3f} s in)')
    playing = set(selected(in_bag, options))
    plans: dict[str, TopicPlan] = {}
    refused = []                        # (topic, reason, connection)
    for connection in reader.connections:
        if connection.topic not in playing:
            continue
        msgtype = message_type_name(connection.msgtype)
        topic = plans.get(connection.topic)
        if topic is None:
            topic = plans[connection.topic] = TopicPlan(
                topic=connection.topic, msgtype=msgtype,
                name=options.remap.get(connection.topic, connection.topic))
        if connection.serialization_format != 'cdr':
            reason = f'serialization format {connection.serialization_format!r} is not CDR'
        elif not msgtype:
            reason = 'no type recorded'
        elif topic.connections and msgtype != topic.msgtype:
            reason = f'type {msgtype} beside {topic.msgtype} on one topic'
        elif not installed(msgtype):
            reason = f'type {msgtype} is not installed here'
        else:
            topic.msgtype = msgtype
            topic.connections.append(connection)
            topic.offered += [q for q in connection.offered_qos if q not in topic.offered]
            continue
        refused.append((topic, reason, connection))
    played = [c for t in plans.values() for c in t.connections]
    counts = reader.counts(played + [c for _, _, c in refused], start, stop)
    stamps: dict[int, list[int]] = {c.id: [] for c in played}
    if played:
        for connection, stamp in reader.stamps(played, start, stop):
            stamps[connection.id].append(stamp)
    for topic, reason, connection in refused:
        topic.refused[reason] = topic.refused.get(reason, 0) + counts[connection.id]
    window = int(HISTORY_WINDOW_S * options.rate * 1e9)
    for topic in plans.values():
        topic.expected = sum(counts[c.id] for c in topic.connections)
        topic.peak = peak_in_window((s for c in topic.connections for s in stamps[c.id]),
                                    window)
        topic.depth = history_depth(topic.offered, topic.peak)
        if topic.plays and topic.peak > MAX_DEPTH and topic.depth == MAX_DEPTH:
            warnings.append(f'{topic.topic}: {topic.peak} messages within '
                            f'{HISTORY_WINDOW_S:.0f} s of play exceed the history of '
                            f'{MAX_DEPTH}: a subscriber that misses one may not get it again')
        for reason, n in topic.refused.items():
            warnings.append(f'{topic.topic}: {reason}; not played ({n} message(s))')
    return Plan(topics=list(plans.values()), start_ns=start, stop_ns=stop, warnings=warnings)


@dataclass
class Tally:
    """What was published per topic, against what the plan says the bag holds."""

    plan: Plan
    published: dict[str, int] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)     # topic -> the first error
    failed: dict[str, int] = field(default_factory=dict)     # topic -> publishes that failed
    passes: int = 0                     # whole passes over the selection
    read_error: str = ''
    stopped: bool = False               # by the user (Ctrl-C, shutdown)
    unacked: list[str] = field(default_factory=list)   # topics a reliable subscriber left
                                                       # unacknowledged at the end

    def expected(self, topic: TopicPlan) -> int:
        """Messages of this topic a finished replay publishes (every pass for --loop)."""
        return topic.expected * max(self.passes, 1)

    def shortfalls(self) -> list[str]:
        """Each topic that published fewer messages than the bag holds, with the reason; none
        when the user stopped the replay."""
        if self.stopped:
            return []
        out = []
        for topic in self.plan.playing:
            sent = self.published.get(topic.topic, 0)
            if sent < self.expected(topic):
                why = self.errors.get(topic.topic) or self.read_error or 'not read from the bag'
                out.append(f'{topic.topic}: published {sent} of {self.expected(topic)} ({why})')
            elif topic.topic in self.unacked:
                out.append(f'{topic.topic}: published {sent}, not all acknowledged by its '
                           'reliable subscribers in time (--wait-for-acks)')
        return out

    def lines(self) -> list[str]:
        rows = []
        width = max((len(t.topic) for t in self.plan.topics), default=0)
        for topic in self.plan.topics:
            sent = self.published.get(topic.topic, 0)
            held = topic.expected + sum(topic.refused.values())
            note = '; '.join(f'{reason}: {n} not played' for reason, n in topic.refused.items())
            if topic.topic in self.failed:
                note = '; '.join(filter(None, [note, f'{self.failed[topic.topic]} publish(es) '
                                               f'failed: {self.errors[topic.topic]}']))
            name = topic.topic + (f' -> {topic.name}' if topic.name != topic.topic else '')
            rows.append(f'  {name:<{width}}  published {sent:>7} of {held:>7} in the bag'
                        + (f' (x{self.passes} passes)' if self.passes > 1 and topic.plays
                           else '') + (f'  [{note}]' if note else ''))
        return rows


def matches(offered, requested) -> bool:
    """Whether a subscription with the `requested` QoS matches a publisher that offers
    `offered` (DDS's request-offered rules for what a player sets: reliability, durability; a
    requested deadline or manual liveliness the player never offers). rclpy's
    qos_check_compatible reads a discovered endpoint's infinite deadline as a deadline."""
    from rclpy.qos import DurabilityPolicy, LivelinessPolicy, ReliabilityPolicy

    if requested.reliability == ReliabilityPolicy.RELIABLE and \
            offered.reliability == ReliabilityPolicy.BEST_EFFORT:
        return False
    if requested.durability == DurabilityPolicy.TRANSIENT_LOCAL and \
            offered.durability == DurabilityPolicy.VOLATILE:
        return False
    if requested.liveliness == LivelinessPolicy.MANUAL_BY_TOPIC:
        return False
    deadline = requested.deadline.nanoseconds
    return not 0 < deadline < (1 << 62)


# --- the ROS side --------------------------------------------------------------------------------


def _message_class(msgtype: str):
    from tli_common.conversions import message_class
    try:
        return message_class(msgtype)
    except ValueError:
        return None


class ReplayNode:
    """Publishes a bag's messages on their topics with the recorded timing."""

    def __init__(self, options: Options, context=None, node_name: str = 'replay',
                 logger: Callable[[str], None] | None = None) -> None:
        from rclpy.node import Node
        from std_srvs.srv import Trigger

        from tli_common.bag_reader import BagReader

        self.options = options
        self.reader = BagReader(options.bag)
        try:
            self.plan = plan(self.reader, options, lambda t: _message_class(t) is not None)
        except BaseException:
            self.reader.close()
            raise
        self.node = Node(node_name, context=context)
        log = self.node.get_logger()
        for note in self.reader.notes:
            log.info(f'{options.bag}: {note}')
        for warning in self.plan.warnings:
            log.warning(warning)
        self.schedule = Schedule(options.rate)
        # paused from the start when asked: the services answer so while the player waits
        self.schedule.start(self.plan.start_ns or 0, paused=options.start_paused)
        self._playing = False          # the first message is due (the waits are over)
        self.tally = Tally(self.plan)
        self._publishers: dict[int, Any] = {}    # connection id -> publisher
        self._topic_of: dict[int, str] = {}       # connection id -> recorded topic
        self._by_topic: dict[str, Any] = {}
        for topic in self.plan.playing:
            publisher = self.node.create_publisher(
                _message_class(topic.msgtype), topic.name,
                qos_from_offered(topic.offered, topic.depth))
            self._by_topic[topic.topic] = publisher
            for c in topic.connections:
                self._publishers[c.id] = publisher
                self._topic_of[c.id] = topic.topic
        self.connections = [c for t in self.plan.playing for c in t.connections]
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
        held = sum(t.expected for t in self.plan.playing)
        log.info(f'{options.bag} ({self.reader.kind}, {self.reader.storage_id}): {held} '
                 f'message(s) on {len(self.plan.playing)} topic(s) to play')

    @property
    def published(self) -> int:
        return sum(self.tally.published.values())

    # --- playing ---------------------------------------------------------------------------

    def start(self) -> None:
        self._thread = threading.Thread(target=self._play, name='replay', daemon=True)
        self._thread.start()

    def _play(self) -> None:
        log = self.node.get_logger()
        try:
            if self.options.delay > 0:
                time.sleep(self.options.delay)
            self._wait_for_matching()
            self._wait_for_subscribers()
            start, stop = self.plan.start_ns, self.plan.stop_ns
            if start is None or not any(t.expected for t in self.plan.playing):
                return                  # nothing in the selection: no pass (nor a loop of them)
            passes = 0
            while not self.schedule.stopped:
                if passes or not self.options.start_paused:
                    self.schedule.start(start, paused=passes > 0 and self.schedule.paused)
                self._playing = True
                if not self._one_pass(start, stop):
                    return
                passes += 1
                self.tally.passes = passes
                if not self.options.loop:
                    break
            self._wait_for_acks()
        except Exception as err:  # noqa: BLE001 - said in the summary, never a traceback
            self.tally.read_error = self.tally.read_error or _describe(err)
            log.error(f'replay stopped: {_describe(err)}')
        finally:
            self.finished.set()

    def _wait_for_acks(self) -> None:
        """Until every reliable subscriber has acknowledged what was sent (bounded): a message
        a subscriber has not acknowledged when the publisher goes is lost to it."""
        limit = self.options.wait_for_acks
        if limit <= 0:
            return
        deadline = time.monotonic() + limit
        for topic, publisher in self._by_topic.items():
            left = max(deadline - time.monotonic(), 0.0)
            if not publisher.wait_for_all_acked(_duration(left)):
                self.tally.unacked.append(topic)
        if self.tally.unacked:
            self.node.get_logger().error(
                f'not acknowledged by every reliable subscriber within {limit:g} s: '
                f'{", ".join(self.tally.unacked)}; they may not have received all of it')

    def _one_pass(self, start: int, stop: int | None) -> bool:
        """Publish the selection once; False when stopped or the bag could not be read on."""
        tally = self.tally
        try:
            for connection, stamp, data in self.reader.messages(self.connections, start, stop):
                if not self.schedule.wait_for(stamp):
                    return False
                topic = self._topic_of[connection.id]
                try:
                    self._publishers[connection.id].publish(bytes(data))
                except Exception as err:  # noqa: BLE001 - RCLError, a context shut down
                    tally.failed[topic] = tally.failed.get(topic, 0) + 1
                    tally.errors.setdefault(topic, _describe(err))
                    continue
                tally.published[topic] = tally.published.get(topic, 0) + 1
        except Exception as err:  # noqa: BLE001 - a torn chunk, a decompression error
            tally.read_error = f'reading the bag failed: {_describe(err)}'
            self.node.get_logger().error(tally.read_error)
            return False
        return True

    def _graph_state(self) -> tuple[frozenset, dict[str, tuple[int, int]]]:
        """(the nodes discovered, per played topic: (compatible subscribers discovered,
        matched))."""
        nodes = frozenset(self.node.get_node_names_and_namespaces())
        state = {}
        for topic, publisher in self._by_topic.items():
            compatible = sum(
                matches(publisher.qos_profile, info.qos_profile)
                for info in self.node.get_subscriptions_info_by_topic(publisher.topic_name))
            state[topic] = (compatible, publisher.get_subscription_count())
        return nodes, state

    def _wait_for_matching(self) -> None:
        """Wait (bounded) until every subscriber discovery finds on the graph is matched, and
        the graph has been quiet for DISCOVERY_QUIET_S; said in one line."""
        limit = self.options.wait_for_matching
        if limit <= 0 or not self._by_topic:
            return
        log = self.node.get_logger()
        began = time.monotonic()
        last, changed = None, began
        own = (self.node.get_name(), self.node.get_namespace())
        while not self.schedule.stopped:
            now = time.monotonic()
            current = self._graph_state()
            if current != last:
                last, changed = current, now
            nodes, state = current
            others = nodes - {own}
            matched = all(m >= d for d, m in state.values())
            if matched and others and now - changed >= DISCOVERY_QUIET_S:
                found = sum(d for d, _ in state.values())
                log.info(f'{found} subscriber(s) on the graph matched after '
                         f'{now - began:.1f} s; playing')
                return
            if now - began >= limit:
                waiting = [f'{t} ({m} of {d})' for t, (d, m) in state.items() if m < d]
                log.warning(f'after {limit:.1f} s ' + (
                    f'not all subscribers matched on {", ".join(waiting)}' if waiting else
                    'no other node found on the graph' if not others else
                    'the graph still changing') + '; playing')
                return
            time.sleep(0.02)

    def _wait_for_subscribers(self) -> None:
        """Wait (bounded) until every played topic has a subscriber, and a moment more for the
        matching to settle."""
        limit = self.options.wait_for_subscribers
        if limit <= 0:
            return
        deadline = time.monotonic() + limit
        lonely = []
        while time.monotonic() < deadline and not self.schedule.stopped:
            lonely = [p.topic_name for p in self._by_topic.values()
                      if p.get_subscription_count() == 0]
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
            now = self.schedule.now_bag() if self._playing else self.plan.start_ns or 0
            self._clock_pub.publish(Clock(clock=ns_to_stamp(now)))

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


def _describe(err: BaseException) -> str:
    text = str(err)
    return f'{type(err).__name__}: {text}' if text else type(err).__name__


def _duration(seconds: float):
    from rclpy.duration import Duration
    return Duration(seconds=seconds)


def parse(argv: Sequence[str]) -> tuple[Options, list[str]]:
    argv = list(argv)
    ros = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    ours = argv[:len(argv) - len(ros)]
    parser = argparse.ArgumentParser(prog='replay', description=__doc__.splitlines()[0])
    parser.add_argument('bag', type=pathlib.Path,
                        help='a rosbag2 directory (MCAP or sqlite3) or a .mcap / .db3 file')
    parser.add_argument('--rate', type=float, default=1.0)
    parser.add_argument('--loop', action='store_true')
    parser.add_argument('--start-offset', type=float, default=0.0, help='[s] into the bag')
    parser.add_argument('--playback-duration', type=float, default=0.0, metavar='S',
                        help='[s] of bag time to play from the start offset (0: to the end)')
    parser.add_argument('--topics', nargs='+', default=[], help='only these topics')
    parser.add_argument('--exclude-topics', nargs='+', default=[])
    parser.add_argument('--remap', nargs='+', default=[], metavar='OLD:=NEW',
                        help='publish a recorded topic under another name')
    parser.add_argument('--clock', type=float, nargs='?', const=40.0, default=0.0,
                        metavar='HZ', help='publish /clock (default 40 Hz when given)')
    parser.add_argument('--start-paused', action='store_true')
    parser.add_argument('--delay', type=float, default=0.0, help='[s] before playing')
    match = parser.add_mutually_exclusive_group()
    match.add_argument('--wait-for-matching', type=float, default=5.0, metavar='S',
                       help='wait up to S seconds for the subscribers already on the graph to '
                            'match before the first message (default 5)')
    match.add_argument('--no-wait-for-matching', action='store_true',
                       help='play at once, without waiting for matching')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds until every played topic has a subscriber')
    parser.add_argument('--wait-for-acks', type=float, default=30.0, metavar='S',
                        help='at the end, wait up to S seconds for reliable subscribers to '
                             'acknowledge every message (default 30; 0: no wait, not checked)')
    args = parser.parse_args(ours)
    remap = {}
    for rule in args.remap:
        if ':=' not in rule:
            parser.error(f'--remap takes OLD:=NEW, got {rule!r}')
        old, new = rule.split(':=', 1)
        remap[old] = new
    try:
        options = Options(bag=args.bag, rate=args.rate, loop=args.loop,
                          start_offset=args.start_offset, duration=args.playback_duration,
                          topics=tuple(args.topics), exclude=tuple(args.exclude_topics),
                          remap=remap, clock_hz=args.clock, start_paused=args.start_paused,
                          delay=args.delay,
                          wait_for_matching=0.0 if args.no_wait_for_matching
                          else args.wait_for_matching,
                          wait_for_subscribers=args.wait_for_subscribers,
                          wait_for_acks=args.wait_for_acks)
    except ValueError as err:
        parser.error(str(err))
    return options, ros


def main(argv: Sequence[str] | None = None) -> int:
    options, ros = parse(sys.argv[1:] if argv is None else argv)
    try:
        return _run(options, ros)
    except KeyboardInterrupt:     # before the play began (while the bag was being read)
        print('replay: stopped by the user before playing', file=sys.stderr, flush=True)
        return 0
    except Exception as err:  # noqa: BLE001 - one line for the user, never a traceback
        print(f'replay: {_describe(err)}', file=sys.stderr, flush=True)
        return 1


def _run(options: Options, ros: list[str]) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from tli_common.bag_reader import BagError
    from tli_common.dds import use_large_frames

    transport = use_large_frames()   # a bag's camera frames are large samples too
    rclpy.init(args=['replay', *ros] if ros else None)
    print(f'replay: {transport}', flush=True)
    replay = None
    try:
        try:
            replay = ReplayNode(options)
        except (BagError, OSError) as err:
            print(f'replay: {err}', file=sys.stderr, flush=True)
            return 2
        if not replay.plan.playing:
            reasons = replay.plan.warnings or ['the bag holds no topic']
            print('replay: nothing to play: ' + '; '.join(reasons), file=sys.stderr,
                  flush=True)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(replay.node)
        replay.start()
        try:
            while rclpy.ok() and not replay.finished.is_set():
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        if not replay.finished.is_set():
            replay.tally.stopped = True
        return _report(replay)
    finally:
        if replay is not None:
            replay.stop()
            replay.node.destroy_node()
        rclpy.try_shutdown()


def _report(replay: ReplayNode) -> int:
    """The end: published against the bag, per topic; 1 when something fell short."""
    tally = replay.tally
    total = replay.published
    held = sum(tally.expected(t) for t in tally.plan.playing)
    head = (f'replay: {total} message(s) published of {held} in the selection'
            + (' (stopped by the user)' if tally.stopped else ''))
    print('\n'.join([head, *tally.lines()]), flush=True)
    short = tally.shortfalls()
    if short:
        print('replay: fell short: ' + '; '.join(short), file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
