"""Thinking's task runner when the display reading of an observed image never arrives (the image
travels best effort; a display reader may start late): the step counts as unreadable, the loss
is counted and logged, and it looks again instead of failing the task."""

from builtin_interfaces.msg import Time
from rclpy.action import ActionServer
from std_msgs.msg import Header
from tli_msgs.action import ExecuteActions
from tli_msgs.msg import DisplayReading

from tli_common import topics
from tli_common.qos import EVENT_QOS
from tli_common.routines import parse_routine
from tli_thinking.task_runner import TaskRunner


class Handle:
    """The PerformTask goal handle the runner reports to."""

    is_cancel_requested = False

    def publish_feedback(self, feedback) -> None:
        pass


def test_an_observe_whose_reading_is_lost_looks_again(ros_graph):
    node = ros_graph.node('runner')
    node.declare_parameter('action_timeout', 30.0)
    node.declare_parameter('reading_timeout', 0.5)
    device = ros_graph.node('device')
    readings = device.create_publisher(DisplayReading, topics.DISPLAY_READINGS, EVENT_QOS)
    observed = []

    def execute(goal_handle):
        observed.append(list(goal_handle.request.actions))
        stamp = Time(sec=len(observed))
        if len(observed) > 1:            # the first image's reading is lost
            readings.publish(DisplayReading(header=Header(stamp=stamp), valid=True,
                                            labels=['quick', 'running'], lit=[True, True],
                                            lit_labels=['quick', 'running']))
        goal_handle.succeed()
        n = len(goal_handle.request.actions)
        return ExecuteActions.Result(success=True, executed_steps=n, outcomes=['seen'] * n,
                                     step_success=[True] * n, attempts=[1] * n,
                                     effect_stamps=[stamp] * n, start_stamp=stamp,
                                     end_stamp=stamp)

    ActionServer(device, ExecuteActions, topics.EXECUTE_ACTIONS, execute)
    runner = TaskRunner(node)
    assert ros_graph.spin_until(lambda: readings.get_subscription_count() > 0, 10.0)
    routine = parse_routine('look', ['observe', 'judge'])
    task = ros_graph.executor.create_task(runner.run(routine, 'quick', ('quick', 'running'),
                                                     0.0, 'task', '', Handle()))
    assert ros_graph.spin_until(task.done, 20.0), 'the run did not end'
    execution = task.result()
    assert observed == [['observe'], ['observe']]      # looked again once
    assert runner.missing_readings == 1
    assert execution.goal_reached, [s.outcome for s in execution.steps]
