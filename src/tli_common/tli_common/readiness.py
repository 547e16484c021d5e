"""The start-up handshake: a node reports whether its endpoints have matched their peers.

Discovery shows an endpoint before the middleware has matched it, and a volatile message
published in between reaches nobody: an episode presented then is lost. Each node of the
episode path (the simulator's sensors, perception, memory) offers ``~/ready``
(std_srvs/Trigger): success once every endpoint it names has matched as many peers as the graph
shows (a publisher every subscription discovered on its topic, a subscription every publisher)
and each required one at least one, the message one line per endpoint. Drivers ask it before the
first episode (`tli_bringup.driver.GraphDriver.wait_ready`); so can a user's launch file or
`ros2 service call /memory_node/ready std_srvs/srv/Trigger`.
"""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from std_srvs.srv import Trigger

READY_SERVICE = '~/ready'


def endpoint_state(node: Node, endpoint: Publisher | Subscription,
                   required: bool = True) -> tuple[bool, str]:
    """(matched, a line saying so) of one publisher or subscription of `node`; an optional one
    (`required` False) is matched with no peer at all too (0 of 0), as long as every peer the
    graph shows has matched."""
    topic = endpoint.topic_name
    if isinstance(endpoint, Publisher):
        matched, known, peers = (endpoint.get_subscription_count(),
                                 node.count_subscribers(topic), 'subscription')
        role = 'publisher'
    else:
        matched, known, peers = (endpoint.get_publisher_count(),
                                 node.count_publishers(topic), 'publisher')
        role = 'subscription'
    ok = matched >= known and (matched >= 1 or not required)
    return ok, f'{role} {topic}: {matched} of {known} {peers}(s) matched'


class Readiness:
    """A node's ``~/ready`` service over the endpoints it must have matched to do its job."""

    def __init__(self, node: Node, endpoints: Iterable[Publisher | Subscription],
                 optional: Iterable[Publisher | Subscription] = ()) -> None:
        self._node = node
        self.endpoints = [(e, True) for e in endpoints] + [(e, False) for e in optional]
        self.service = node.create_service(Trigger, READY_SERVICE, self._answer)

    def state(self) -> tuple[bool, list[str]]:
        lines, ready = [], True
        for endpoint, required in self.endpoints:
            ok, line = endpoint_state(self._node, endpoint, required)
            ready = ready and ok
            lines.append(('ok  ' if ok else 'wait ') + line)
        return ready, lines

    def _answer(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, lines = self.state()
        response.message = '\n'.join(lines)
        return response
