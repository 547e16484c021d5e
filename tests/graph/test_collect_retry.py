"""Collected episodes that never reach memory are asked of the world again (thinking_node).

A stand-in world answers `PlaceObject` and publishes each episode's observation and label
straight to memory, but loses the first one (as a perception that rejected its frames would).
thinking_node's port, with real memory_node, asks again for what memory does not hold in
`collect_timeout`, up to `collect_retries` times; nothing it keeps is missing from memory and
every request counts in the cost. Episodes that reach memory late because memory itself was
out of reach are waited for, not asked again.
"""

import numpy as np
import pytest
from rclpy.logging import LoggingSeverity
from tli_msgs.msg import LabelFeedback, Observation
from tli_msgs.srv import PlaceObject

from tli_common import topics
from tli_common.conversions import observation_to_msg
from tli_common.features import FeatureSet
from tli_common.qos import EVENT_QOS
from tli_memory.memory_node import MemoryNode
from tli_thinking.thinking_node import ThinkingNode


class LossyWorld:
    """PlaceObject answers with a fresh episode id; the first `lose` episodes never arrive."""

    def __init__(self, node, lose: int) -> None:
        self.node = node
        self.lose = lose
        self.asked: list[str] = []
        self.observations = node.create_publisher(Observation, topics.OBSERVATIONS, EVENT_QOS)
        self.labels = node.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)
        node.create_service(PlaceObject, topics.PLACE_OBJECT, self.place)

    def place(self, request, response):
        episode = f'world-{len(self.asked) + 1:03d}'
        self.asked.append(episode)
        response.success, response.episode_id = True, episode
        response.labelled = request.provide_label
        if len(self.asked) > self.lose:
            fs = FeatureSet(episode, len(self.asked), {'f': np.array([float(len(self.asked))])})
            self.observations.publish(observation_to_msg(fs))
            if request.provide_label:
                self.labels.publish(LabelFeedback(episode_id=episode, label='a'))
        return response


@pytest.mark.parametrize('retries, kept, asked', [(2, 3, 4), (0, 2, 3)])
def test_lost_episodes_are_asked_again_and_none_kept_is_missing(ros_graph, retries, kept,
                                                                 asked):
    ros_graph.add(MemoryNode)
    thinking = ros_graph.add(ThinkingNode, collect_timeout=1.0, collect_retries=retries)
    world = LossyWorld(ros_graph.node('lossy_world'), lose=1)
    # memory and thinking hear the world's observations, memory its labels
    assert ros_graph.spin_until(
        lambda: world.observations.get_subscription_count() >= 2
        and world.labels.get_subscription_count() >= 1, 20.0)
    ros_graph.spin_for(0.5)
    task = ros_graph.executor.create_task(thinking.port.collect_episodes(3, labelled=True))
    assert ros_graph.spin_until(task.done, 30.0), 'collect_episodes did not return'
    got = task.result()
    assert len(world.asked) == asked and got.requested == asked
    assert len(got.episode_ids) == kept and 'world-001' not in got.episode_ids
    held = ros_graph.executor.create_task(thinking.port.labels(list(got.episode_ids)))
    assert ros_graph.spin_until(held.done, 10.0)
    assert held.result() == {e: 'a' for e in got.episode_ids}   # everything kept is in memory


class LateWorld:
    """PlaceObject answers at once, but the episodes reach memory only `delay` s after memory
    has come up (the backlog of a link that was down arriving after it is back)."""

    def __init__(self, node, delay: float) -> None:
        self.node = node
        self.delay = delay
        self.asked: list[str] = []
        self.sent = 0
        self.memory_seen: float | None = None
        self.observations = node.create_publisher(Observation, topics.OBSERVATIONS, EVENT_QOS)
        node.create_service(PlaceObject, topics.PLACE_OBJECT, self.place)
        node.create_timer(0.05, self.deliver)

    def place(self, request, response):
        episode = f'late-{len(self.asked) + 1:03d}'
        self.asked.append(episode)
        response.success, response.episode_id, response.labelled = True, episode, False
        return response

    def deliver(self):
        # thinking's port reads observations too: memory is the second reader
        if self.observations.get_subscription_count() < 2:
            return
        now = self.node.get_clock().now().nanoseconds * 1e-9
        if self.memory_seen is None:
            self.memory_seen = now
        if now - self.memory_seen < self.delay:
            return
        for i, episode in enumerate(self.asked[self.sent:], start=self.sent + 1):
            self.observations.publish(observation_to_msg(
                FeatureSet(episode, i, {'f': np.array([float(i)])})))
        self.sent = len(self.asked)


def test_episodes_sent_while_memory_was_out_of_reach_are_waited_for_not_asked_again(
        ros_graph):
    """Memory is away for longer than `collect_timeout` and a Recall's retry period (a link
    to its host down); when it is back, thinking waits `collect_timeout` again for what was
    published meanwhile instead of asking the world for new episodes."""
    from tli_thinking import ros_port
    thinking = ros_graph.add(ThinkingNode, collect_timeout=2.0, collect_retries=1)
    world = LateWorld(ros_graph.node('late_world'), delay=0.5)
    assert ros_graph.spin_until(lambda: world.observations.get_subscription_count() >= 1, 20.0)
    task = ros_graph.executor.create_task(thinking.port.collect_episodes(3, labelled=False))
    ros_graph.spin_for(ros_port._RETRY_AFTER + 1.0)
    assert not task.done() and world.sent == 0
    ros_graph.add(MemoryNode)
    assert ros_graph.spin_until(task.done, 30.0), 'collect_episodes did not return'
    got = task.result()
    assert world.asked == ['late-001', 'late-002', 'late-003'] and got.requested == 3
    assert got.episode_ids == ('late-001', 'late-002', 'late-003')


def test_the_port_logs_every_severity_from_one_method(ros_graph, capfd):
    """The loop logs through port.log with any severity; rclpy refuses one call site logging
    with two ('Logger severity cannot be changed between calls'), which once failed a whole
    adaptation cycle of the demo."""
    thinking = ros_graph.add(ThinkingNode)
    # Levels are process-wide by logger name; another test may have quietened this name.
    thinking.get_logger().set_level(LoggingSeverity.DEBUG)
    try:
        for level in ('info', 'warning', 'info', 'debug', 'error', 'warning'):
            thinking.port.log(level, f'a {level} line')
    finally:
        thinking.get_logger().set_level(LoggingSeverity.UNSET)
    err = capfd.readouterr().err
    assert 'a warning line' in err and 'a error line' in err and 'a info line' in err
