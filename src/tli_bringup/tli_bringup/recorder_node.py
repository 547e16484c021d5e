"""Recorder node: every evidence and update event (optionally the sensors) into an MCAP bag.

Subscribes with raw=True, so the bag holds exactly the serialized CDR messages that travelled,
with the receive time (system clock, as rosbag2 records by default) as the log time.
"""

from __future__ import annotations

import datetime
import pathlib
import time

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from tli_common import topics
from tli_common.bag import BagWriter
from tli_common.conversions import message_class
from tli_common.node_main import run_node
from tli_common.qos import LATCHED_QOS, SENSOR_QOS, EVENT_QOS

LATCHED_TOPICS = {topics.LEARNING_OBJECTS, topics.THINKING_STATE, topics.DEVICE_DESCRIPTION}


def default_bag_path() -> pathlib.Path:
    stamp = datetime.datetime.now().strftime('%Y_%m_%d-%H_%M_%S')
    return pathlib.Path('output') / 'bags' / f'tli_{stamp}'


class RecorderNode(Node):
    """Writes the TLI event topics (and, if asked, the sensor streams) to a rosbag2 MCAP bag."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder_node', **kwargs)
        self.declare_parameter('output', '', ParameterDescriptor(
            description='bag directory to create (must not exist); empty: '
                        'output/bags/tli_<date>', read_only=True))
        self.declare_parameter('record_sensors', False, ParameterDescriptor(
            description='also record camera images, camera info and the scale', read_only=True))
        output = self.get_parameter('output').value or str(default_bag_path())
        wanted: dict[str, tuple[str, QoSProfile]] = {}
        for topic, msgtype in topics.RECORDED_EVENTS.items():
            wanted[topic] = (msgtype, LATCHED_QOS if topic in LATCHED_TOPICS else EVENT_QOS)
        if self.get_parameter('record_sensors').value:
            for topic, msgtype in topics.RECORDED_SENSORS.items():
                wanted[topic] = (msgtype, SENSOR_QOS)
        # the bag holds the names as resolved in this node's namespace (and remappings), as
        # rosbag2 records them: '/robot1/tli/observations'
        resolved = {self.resolve_topic_name(topic): spec for topic, spec in wanted.items()}
        self.bag = BagWriter(output, resolved)
        self.bag.open()
        self._subs = [
            self.create_subscription(message_class(msgtype), topic,
                                     lambda data, t=topic: self._on_message(t, data), qos,
                                     raw=True)
            for topic, (msgtype, qos) in resolved.items()]
        self.get_logger().info(f'recording {len(wanted)} topics to {output}')

    def _on_message(self, topic: str, data: bytes) -> None:
        self.bag.write(topic, time.time_ns(), data)

    def destroy_node(self) -> None:
        self.bag.close()
        self.get_logger().info(f'bag closed: {self.bag.path} ({sum(self.bag.counts.values())} '
                               'messages)')
        super().destroy_node()


def main(args=None) -> None:
    run_node(RecorderNode, args)


if __name__ == '__main__':
    main()
