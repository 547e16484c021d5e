"""Recorder node: every evidence and update event (optionally the sensors) into an MCAP bag.

Subscribes with raw=True, so the bag holds exactly the serialized CDR messages that travelled,
with the receive time (system clock, as rosbag2 records by default) as the log time. Each
callback also takes whatever else its subscription holds (`tli_common.drain`): an executor
round per message would cost more than the write itself, and a recorder that falls behind a
burst would lose what the publishers' queues no longer hold.
The bag is flushed every `flush_period` seconds (and whenever a chunk is full): killed at any
moment, the recorder leaves a bag that opens as it is and holds every message received up to
the last flush (`tli_common.bag_writer`). `max_bag_size` and `max_bag_duration` are rosbag2's
options of the same names; `compression` 'zstd' compresses the MCAP chunks.
"""

from __future__ import annotations

import datetime
import pathlib
import time

from rclpy.node import Node
from rclpy.qos import QoSProfile
from tli_common import topics
from tli_common.bag_writer import BagWriter
from tli_common.conversions import message_class
from tli_common.counted_log import CountedLog
from tli_common.drain import drain
from tli_common.node_main import run_node
from tli_common.parameters import Param, ParameterTable
from tli_common.qos import EVENT_QOS, LATCHED_QOS, LATCHED_READER_QOS, SENSOR_QOS
from tli_common.sequence import PublisherCounts, SequenceGaps

LATCHED_TOPICS = {topics.LEARNING_OBJECTS, topics.THINKING_STATE, topics.DEVICE_DESCRIPTION}


def default_bag_path() -> pathlib.Path:
    stamp = datetime.datetime.now().strftime('%Y_%m_%d-%H_%M_%S')
    return pathlib.Path('output') / 'bags' / f'tli_{stamp}'


PARAMETERS = ParameterTable((
    Param('output', '', 'bag directory to create (must not exist); empty: output/bags/tli_<date>'),
    Param('record_sensors', False, 'also record camera images, camera info and the scale'),
    Param('flush_period', 0.5, 'seconds between flushes (what a kill can lose at most)',
          low=0.01, high=3600.0),
    Param('chunk_size', 1 << 20,
          'bytes of messages per MCAP chunk (a full chunk is flushed at once)', low=1024,
          high=1 << 30),
    Param('max_bag_size', 0, 'split the bag into a new file at this many bytes (0: never)',
          low=0, high=1 << 62),
    Param('max_bag_duration', 0.0,
          'split the bag into a new file after this many seconds (0: never)', low=0.0),
    Param('compression', 'none',
          "MCAP chunk compression (zstd as rosbag2's storage preset zstd_fast)",
          choices=('none', 'zstd')),
))


class RecorderNode(Node):
    """Writes the TLI event topics (and, if asked, the sensor streams) to a rosbag2 MCAP bag."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder_node', **kwargs)
        v = PARAMETERS.declare(self)
        output = v['output'] or str(default_bag_path())
        period = float(v['flush_period'])
        if not period > 0:
            raise ValueError(f'flush_period must be > 0, got {period}')
        wanted: dict[str, tuple[str, QoSProfile]] = {}
        for topic, msgtype in topics.RECORDED_EVENTS.items():
            wanted[topic] = (msgtype, LATCHED_QOS if topic in LATCHED_TOPICS else EVENT_QOS)
        if v['record_sensors']:
            for topic, msgtype in topics.RECORDED_SENSORS.items():
                wanted[topic] = (msgtype, SENSOR_QOS)
        # the bag holds the names as resolved in this node's namespace (and remappings), as
        # rosbag2 records them: '/robot1/tli/observations'
        resolved = {self.resolve_topic_name(topic): spec for topic, spec in wanted.items()}
        self.bag = BagWriter(
            output, resolved, chunk_size=int(v['chunk_size']),
            compression=str(v['compression']),
            max_bag_size=int(v['max_bag_size']),
            max_bag_duration_s=float(v['max_bag_duration']),
            monotonic=True)
        self.bag.open()
        # messages lost before the recorder (gaps in a topic's one publisher's sequence numbers)
        self.gaps = SequenceGaps()
        self._publisher_count = PublisherCounts(self.count_publishers)
        self._counted = CountedLog(self.get_logger().warning)
        self._flush_timer = self.create_timer(period, self.bag.flush)
        # The bag holds the QoS the graph's publishers offer (what a player republishes with);
        # the latched state is read with room for a burst, so that no state change is lost.
        reading = {self.resolve_topic_name(t): LATCHED_READER_QOS for t in LATCHED_TOPICS}
        self._subs = {
            topic: self.create_subscription(
                message_class(msgtype), topic,
                lambda data, info, t=topic: self._on_message(t, data, info),
                reading.get(topic, qos), raw=True)
            for topic, (msgtype, qos) in resolved.items()}
        self.get_logger().info(f'recording {len(wanted)} topics to {output}')

    def _on_message(self, topic: str, data: bytes, info: dict | None) -> None:
        self._write(topic, data, info)
        for more, more_info in drain(self._subs[topic]):
            self._write(topic, more, more_info)

    def _write(self, topic: str, data: bytes, info: dict | None) -> None:
        self.bag.write(topic, _received(info), data)
        lost = self.gaps.see(topic, info, self._publisher_count(topic))
        if lost:
            self._counted('lost', f'{lost} message(s) on {topic} lost before the recorder '
                                  f'({self.gaps.lost[topic]} on that topic)')

    def destroy_node(self) -> None:
        self.bag.close()
        lost = f'; {self.gaps.total} lost before the recorder' if self.gaps.total else ''
        self.get_logger().info(f'bag closed: {self.bag.path} ({sum(self.bag.counts.values())} '
                               f'messages{lost})')
        super().destroy_node()


def _received(info: dict | None) -> int:
    """The middleware's receive time of a message (system clock), or now."""
    stamp = info.get('received_timestamp') if info else None
    return int(stamp) if stamp else time.time_ns()


def main(args=None) -> None:
    run_node(RecorderNode, args)


if __name__ == '__main__':
    main()
