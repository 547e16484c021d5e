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

import collections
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


def unmatched(nodes: Iterable[Node]) -> list[str]:
    """The endpoints of `nodes` (all in one process, e.g. a composed graph) that have not yet
    matched every peer among them: a publisher fewer subscriptions of its topic than these
    nodes hold, a subscription fewer publishers. Peers elsewhere may only add to the counts, so
    an empty list means every in-process pair has matched (pairs whose QoS cannot match never
    do: a caller bounds its wait)."""
    nodes = list(nodes)
    publishers = [p for node in nodes for p in node.publishers]
    subscriptions = [s for node in nodes for s in node.subscriptions]
    readers = collections.Counter(s.topic_name for s in subscriptions)
    writers = collections.Counter(p.topic_name for p in publishers)
    waiting = []
    for pub in publishers:
        matched = pub.get_subscription_count()
        if matched < readers[pub.topic_name]:
            waiting.append(f'publisher {pub.topic_name}: {matched} of '
                           f'{readers[pub.topic_name]} subscription(s) matched')
    for sub in subscriptions:
        matched = sub.get_publisher_count()
        if matched < writers[sub.topic_name]:
            waiting.append(f'subscription {sub.topic_name}: {matched} of '
                           f'{writers[sub.topic_name]} publisher(s) matched')
    return waiting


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
