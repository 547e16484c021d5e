"""The evaluator-side driver of a device world (demo and experiment 3; not the robot).

It resets the device between tasks (a new load of laundry), asks thinking to perform tasks
(PerformTask), and reads the device's ground truth (DeviceTruth) to judge them. It collects
the executions, steps, verifications and O_t revisions the graph publishes. It owns no
learning state.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math

from rclpy.action import ActionClient
from tli_common import topics
from tli_common.qos import EVENT_QOS
from tli_msgs.action import PerformTask
from tli_msgs.msg import ActionStep, RoutineExecution
from tli_msgs.srv import DeviceTruth, Recall, ResetWorld

from tli_bringup.driver import DriverError, GraphDriver


class DeviceDriver(GraphDriver):
    """Drives device tasks against a running TLI graph, with bounded waits."""

    def __init__(self, spin_once: Callable[[float], None] | None = None, **kwargs) -> None:
        super().__init__('tli_device_driver', spin_once, **kwargs)
        self.executions: list[RoutineExecution] = []
        self.steps: list[ActionStep] = []
        self.create_subscription(RoutineExecution, topics.EXECUTIONS, self.executions.append,
                                 EVENT_QOS)
        self.create_subscription(ActionStep, topics.ACTION_STEPS, self.steps.append, EVENT_QOS)
        self._reset = self.create_client(ResetWorld, topics.RESET_WORLD)
        self._truth = self.create_client(DeviceTruth, topics.DEVICE_TRUTH)
        self._perform = ActionClient(self, PerformTask, topics.PERFORM_TASK)
        self._recall = self.create_client(Recall, topics.RECALL)

    def wait_for_graph(self, timeout: float = 60.0) -> None:
        for client in (self._reset, self._truth):
            self.spin_until(client.service_is_ready, timeout, f'service {client.srv_name}')
        self.spin_until(self._perform.server_is_ready, timeout, 'the PerformTask action server')
        self.spin_until(lambda: bool(self.objects), timeout, 'the latched learning objects')
        # Readings and executions published before their subscribers listen would be lost.
        self.wait_for_subscribers(((topics.COLOR_IMAGE, 1), (topics.DISPLAY_READINGS, 1),
                                   (topics.EXECUTIONS, 2), (topics.ACTION_STEPS, 2),
                                   (topics.DEVICE_DESCRIPTION, 2)), timeout)
        self.spin_until(lambda: self.count_publishers(topics.DISPLAY_READINGS) >= 1, timeout,
                        'the display reader')
        self.settle()

    def reset(self, seed: int) -> None:
        self.call(self._reset, ResetWorld.Request(seed=int(seed)))

    def device_truth(self) -> DeviceTruth.Response:
        return self.call(self._truth, DeviceTruth.Request())

    def recall_executions(self, routine: str = '', goal: str = '') -> list:
        """The executions memory holds (oldest first)."""
        return list(self.call(self._recall, Recall.Request(
            kind=Recall.Request.KIND_EXECUTIONS, routine=routine, goal=goal)).executions)

    def perform(self, target: str, done_labels: Sequence[str] = (), time_limit: float = 0.0,
                timeout: float = 300.0) -> PerformTask.Result:
        self.spin_until(self._perform.server_is_ready, 60.0, 'the PerformTask action server')
        sent = self._perform.send_goal_async(PerformTask.Goal(
            target=target, done_labels=list(done_labels), time_limit=float(time_limit)))
        self.spin_until(sent.done, 60.0, 'the PerformTask goal to be accepted')
        handle = sent.result()
        if not handle.accepted:
            raise DriverError('thinking rejected the PerformTask goal')
        result_future = handle.get_result_async()
        self.spin_until(result_future.done, timeout, 'the PerformTask result')
        result = result_future.result().result
        if not result.execution_id:
            raise DriverError(f'task failed: {result.message}')
        self.spin_until(lambda: any(e.execution_id == result.execution_id
                                    for e in self.executions), 30.0,
                        f'execution {result.execution_id}')
        self.spin_until(lambda: self.objects and self.objects[-1].revision >= result.revision,
                        30.0, f'learning objects revision {result.revision}')
        return result


def task_succeeded(truth: DeviceTruth.Response, target: str, time_limit: float) -> bool:
    """The evaluator's verdict on a task from the device's ground truth."""
    return (bool(truth.running) and truth.running_mode == target
            and math.isfinite(truth.start_time)
            and (time_limit <= 0 or truth.start_time <= time_limit))
