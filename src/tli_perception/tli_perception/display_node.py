"""display_node: reads a device's display (which lamps are lit) from the camera's colour images.

Needs the device's legend (DeviceDescription, latched). Publishes one DisplayReading per colour
image, stamped like the image; a reading that cannot be made (no legend yet, a malformed image,
lamps hidden) is published as invalid with the reason, so a waiting client learns of it.
"""

from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import Image
from tli_common import topics
from tli_common.node_main import run_node
from tli_common.qos import EVENT_QOS, LATCHED_QOS, SENSOR_QOS
from tli_msgs.msg import DeviceDescription, DisplayReading

from tli_perception.display import read_display
from tli_perception.features import PerceptionError
from tli_perception.perception_node import rgb_from_msg


class DisplayNode(Node):

    def __init__(self, **kwargs) -> None:
        super().__init__('display_node', **kwargs)
        self._labels: list[str] = []
        self._rows: list[int] = []
        self._pub = self.create_publisher(DisplayReading, topics.DISPLAY_READINGS, EVENT_QOS)
        self.create_subscription(DeviceDescription, topics.DEVICE_DESCRIPTION,
                                 self._on_description, LATCHED_QOS)
        self.create_subscription(Image, topics.COLOR_IMAGE, self._on_image, SENSOR_QOS)
        self.readings = 0
        self.get_logger().info('display reader ready (waiting for a device description)')

    def _on_description(self, msg: DeviceDescription) -> None:
        if sum(msg.indicator_rows) != len(msg.indicator_labels) or not msg.indicator_labels:
            self.get_logger().error(
                f'device description rejected: {len(msg.indicator_labels)} lamp labels but rows '
                f'{list(msg.indicator_rows)}')
            return
        self._labels = list(msg.indicator_labels)
        self._rows = [int(n) for n in msg.indicator_rows]
        self.get_logger().info(f'legend of {msg.device!r}: {self._labels} in rows {self._rows}')

    def _on_image(self, msg: Image) -> None:
        reading = DisplayReading(header=msg.header, labels=list(self._labels))
        if not self._labels:
            reading.message = 'no device description received yet'
        else:
            try:
                core = read_display(rgb_from_msg(msg), self._labels, self._rows)
            except (PerceptionError, ValueError) as exc:
                reading.message = f'image rejected: {exc}'
                self.get_logger().warning(reading.message)
            else:
                reading.valid = bool(core.valid)
                reading.message = core.message
                reading.lit = [bool(v) for v in core.lit]
                reading.brightness = [float(v) for v in core.brightness]
                reading.lit_labels = list(core.lit_labels)
        self.readings += 1
        self._pub.publish(reading)


def main(args: list[str] | None = None) -> None:
    run_node(DisplayNode, args)


if __name__ == '__main__':
    main()
