"""`ros2 param set` on every node: through the node's parameter service (as the CLI calls it),
a parameter that may change while running is applied to what the node does, a read-only one
or a bad value is refused with the reason, and the node keeps its value."""

from __future__ import annotations

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from tli_bringup.graph import node_classes


@pytest.fixture
def graph(tmp_path):
    """start(name, **overrides) -> the node, and set(node, name, value) -> (ok, reason) through
    the node's set_parameters service."""
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    caller = rclpy.create_node('param_caller', context=context)
    executor.add_node(caller)
    nodes = []

    def start(name: str, **overrides):
        node = node_classes()[name](context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()])
        executor.add_node(node)
        nodes.append(node)
        return node

    def set_(node, name: str, value):
        client = AsyncParameterClient(caller, node.get_fully_qualified_name())
        assert client.wait_for_services(timeout_sec=10.0)
        future = client.set_parameters([Parameter(name, value=value)])
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done(), 'no answer from the parameter service'
        result = future.result().results[0]
        return result.successful, result.reason

    try:
        yield start, set_
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        caller.destroy_node()
        executor.shutdown()
        context.try_shutdown()


def test_thinking_takes_verification_thresholds_and_refuses_its_strategy(graph):
    start, set_ = graph
    node = start('thinking_node')
    assert set_(node, 'verify.min_improvement', 0.1) == (True, '')
    assert node.core.config.verify.min_improvement == pytest.approx(0.1)   # idle: at once
    assert set_(node, 'category.min_instances', 8)[0]
    assert node.core.config.category.min_instances == 8
    ok, reason = set_(node, 'strategy', 'random')
    assert not ok and 'read-only' in reason and node.core.config.strategy == 'proposed'
    ok, _ = set_(node, 'evidence_budget', 0)                # below its range
    assert not ok and node.core.config.evidence_budget == 3
    # an old name still works, with a deprecation warning
    assert set_(node, 'min_improvement', 0.05)[0]
    assert node.core.config.verify.min_improvement == pytest.approx(0.05)


def test_perception_takes_a_new_slop_and_lag_and_refuses_a_new_transport(graph):
    start, set_ = graph
    node = start('perception_node')
    assert set_(node, 'sync_slop', 0.02)[0] and node._sync.slop_ns == 20_000_000
    assert set_(node, 'max_lag', 0.5)[0] and node._max_lag == pytest.approx(0.5)
    ok, reason = set_(node, 'sensor_qos', 'reliable')
    assert not ok and 'read-only' in reason
    ok, _ = set_(node, 'sync_slop', 5.0)                    # beyond its range
    assert not ok and node._sync.slop_ns == 20_000_000


def test_memory_recognition_learning_sim_and_live_view_apply_what_may_change(graph, tmp_path):
    start, set_ = graph
    memory = start('memory_node')
    assert set_(memory, 'snapshot_every', 50)[0] and memory.snapshot_every == 50
    assert not set_(memory, 'store', str(tmp_path / 'k.sqlite'))[0]
    recognition = start('recognition_node')
    assert set_(recognition, 'batch', 8)[0] and recognition._batch == 8
    learning = start('learning_node')
    ok, reason = set_(learning, 'novelty_look_min', 1)
    assert not ok and 'one far member is a glitch' in reason
    assert set_(learning, 'n_estimators', 20)[0] and learning._hyper() == {'n_estimators': 20}
    sim = start('sim_node')
    assert set_(sim, 'step_timeout', 3.0)[0]
    assert sim.get_parameter('step_timeout').value == pytest.approx(3.0)
    assert not set_(sim, 'seed', 4)[0]
    device = start('device_sim_node')
    assert set_(device, 'step_timeout', 2.0)[0] and not set_(device, 'device', 'x')[0]
    view = start('live_view', port=0)
    assert set_(view, 'max_image_rate', 5.0)[0] and view._image_period_ns == int(0.9e9 / 5.0)
    recorder = start('recorder_node', output=str(tmp_path / 'bag'))
    ok, reason = set_(recorder, 'flush_period', 2.0)
    assert not ok and 'read-only' in reason
