"""device_sim_node over real rclpy: the ExecuteActions server (steps, feedback, events, a
cancelled goal, unknown actions), camera frames of observe steps, the latched description,
reset and the evaluator's DeviceTruth."""

import math

from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from sensor_msgs.msg import Image

from tli_common import topics
from tli_common.conversions import stamp_to_ns
from tli_common.qos import EVENT_QOS, LATCHED_QOS, SENSOR_QOS
from tli_msgs.action import ExecuteActions
from tli_msgs.msg import ActionStep, DeviceDescription
from tli_msgs.srv import DeviceTruth, ResetWorld
from tli_sim.device_sim_node import DeviceSimNode


class DeviceProbe:
    """Records what the device sim publishes; runs goals and calls its services."""

    def __init__(self, graph) -> None:
        self.graph = graph
        self.node = graph.node('device_probe')
        self.images: list[Image] = []
        self.steps: list[ActionStep] = []
        self.descriptions: list[DeviceDescription] = []
        self.node.create_subscription(Image, topics.COLOR_IMAGE, self.images.append, SENSOR_QOS)
        self.node.create_subscription(ActionStep, topics.ACTION_STEPS, self.steps.append,
                                      EVENT_QOS)
        self.node.create_subscription(DeviceDescription, topics.DEVICE_DESCRIPTION,
                                      self.descriptions.append, LATCHED_QOS)
        self.actions = ActionClient(self.node, ExecuteActions, topics.EXECUTE_ACTIONS)
        self.reset = self.node.create_client(ResetWorld, topics.RESET_WORLD)
        self.truth = self.node.create_client(DeviceTruth, topics.DEVICE_TRUTH)

    def run_goal(self, actions, cancel_after: int = -1, execution_id: str = 'x1'):
        assert self.actions.wait_for_server(timeout_sec=5.0)
        feedback = []
        sent = self.actions.send_goal_async(
            ExecuteActions.Goal(execution_id=execution_id, routine_name='test',
                                actions=list(actions)),
            feedback_callback=lambda msg: feedback.append(msg.feedback))
        assert self.graph.spin_until(sent.done, 10.0)
        handle = sent.result()
        assert handle.accepted
        if cancel_after >= 0:
            assert self.graph.spin_until(lambda: len(feedback) > cancel_after, 30.0)
            cancelled = handle.cancel_goal_async()
            assert self.graph.spin_until(cancelled.done, 10.0)
        result = handle.get_result_async()
        assert self.graph.spin_until(result.done, 60.0), 'goal did not finish'
        return result.result().status, result.result().result, feedback


def start(ros_graph, device='washing_machine'):
    node = ros_graph.add(DeviceSimNode, device=device, seed=5)
    probe = DeviceProbe(ros_graph)
    assert ros_graph.spin_until(
        lambda: node._pub_steps.get_subscription_count() > 0
        and node._pub_color.get_subscription_count() > 0 and probe.descriptions, 10.0)
    return node, probe


def test_description_is_latched_and_names_controls_not_behaviour(ros_graph):
    node, probe = start(ros_graph)
    description = probe.descriptions[-1]
    assert description.device == 'washing_machine'
    assert sum(description.indicator_rows) == len(description.indicator_labels) > 1
    assert {f'press:{b}' for b in description.buttons} <= set(description.actions)
    assert {'wait', 'observe'} <= set(description.actions)
    # The legend is what is printed on the panel; the mode order is not published anywhere.
    assert not hasattr(description, 'modes')


def test_routine_steps_press_by_contact_and_start_the_machine(ros_graph):
    node, probe = start(ros_graph)
    buttons = probe.descriptions[-1].buttons
    assert probe.graph.call(probe.reset, ResetWorld.Request(seed=1)).success
    actions = [f'press:{buttons[0]}', 'wait', 'observe']
    status, result, feedback = probe.run_goal(actions)
    assert status == GoalStatus.STATUS_SUCCEEDED and result.success
    assert result.executed_steps == 3 and list(result.step_success) == [True] * 3
    assert [f.action for f in feedback] == actions
    stamps = [stamp_to_ns(f.stamp) for f in feedback]
    assert stamps == sorted(stamps) and stamps[0] > stamp_to_ns(result.start_stamp)
    assert stamp_to_ns(result.end_stamp) == stamps[-1]
    # a press took effect when the fingertip felt the button go in, before its retract ended;
    # waiting and looking take effect at their end
    effects = [stamp_to_ns(f.effect_stamp) for f in feedback]
    assert stamp_to_ns(result.start_stamp) < effects[0] < stamps[0]
    assert effects[1:] == stamps[1:]
    assert [stamp_to_ns(e) for e in result.effect_stamps] == effects
    # observe publishes the frame its feedback stamp names
    assert ros_graph.spin_until(lambda: any(stamp_to_ns(i.header.stamp) == stamps[-1]
                                            for i in probe.images), 5.0)
    # every step is an ActionStep event with the caller's execution id
    assert ros_graph.spin_until(lambda: len(probe.steps) >= 3, 5.0)
    assert [(s.execution_id, s.index, s.action) for s in probe.steps[-3:]] == [
        ('x1', i, a) for i, a in enumerate(actions)]
    assert all(s.duration > 0 for s in probe.steps[-3:])
    truth = probe.graph.call(probe.truth, DeviceTruth.Request())
    assert truth.success and truth.presses >= 1 and truth.sim_time > 0


def test_unknown_action_aborts_with_the_supported_ones(ros_graph):
    node, probe = start(ros_graph)
    status, result, feedback = probe.run_goal(['observe', 'press:teleport'])
    assert status == GoalStatus.STATUS_ABORTED and not result.success
    assert 'press:teleport' in result.message and 'observe' in result.message
    assert feedback == [] and result.executed_steps == 0
    status, result, _ = probe.run_goal([])
    assert status == GoalStatus.STATUS_ABORTED and 'no actions' in result.message
    # the server keeps working
    status, result, _ = probe.run_goal(['wait'])
    assert status == GoalStatus.STATUS_SUCCEEDED


def test_cancelled_goal_stops_between_steps(ros_graph):
    node, probe = start(ros_graph)
    status, result, feedback = probe.run_goal(['wait'] * 50, cancel_after=0)
    assert status == GoalStatus.STATUS_CANCELED and not result.success
    assert 1 <= len(feedback) < 50 and 'cancelled' in result.message


def test_reset_restarts_the_device_with_monotonic_stamps(ros_graph):
    node, probe = start(ros_graph)
    buttons = probe.descriptions[-1].buttons
    _, first, _ = probe.run_goal([f'press:{b}' for b in buttons])
    before = probe.graph.call(probe.truth, DeviceTruth.Request())
    assert before.presses >= 1
    assert probe.graph.call(probe.reset, ResetWorld.Request(seed=2)).success
    after = probe.graph.call(probe.truth, DeviceTruth.Request())
    assert after.presses == 0 and not after.powered and not after.running
    assert math.isnan(after.start_time) and after.sim_time < before.sim_time
    _, second, _ = probe.run_goal(['wait'])
    assert stamp_to_ns(second.start_stamp) > stamp_to_ns(first.end_stamp)
