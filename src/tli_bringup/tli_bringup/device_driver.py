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
from tli_common.qos import EVENT_LIVE_QOS
from tli_msgs.action import PerformTask
from tli_msgs.msg import ActionStep, RoutineExecution
from tli_msgs.srv import DeviceTruth, Recall, ResetWorld, SelectWorld

from tli_bringup.driver import DriverError, GraphDriver, WorldDriver


class DeviceTasks:
    """What a driver of device tasks does (mixed into a GraphDriver): reset the device, read
    its truth, perform tasks, and keep the executions and steps the graph publishes."""

    def _setup_device(self, reset_service: str = topics.RESET_WORLD) -> None:
        self.executions: list[RoutineExecution] = []
        self.steps: list[ActionStep] = []
        self.create_subscription(RoutineExecution, topics.EXECUTIONS, self.executions.append,
                                 EVENT_LIVE_QOS)
        self.create_subscription(ActionStep, topics.ACTION_STEPS, self.steps.append,
                                 EVENT_LIVE_QOS)
        self._reset = self.create_client(ResetWorld, reset_service)
        self._device_truth = self.create_client(DeviceTruth, topics.DEVICE_TRUTH)
        self._perform = ActionClient(self, PerformTask, topics.PERFORM_TASK)
        self._executions_recall = self.create_client(Recall, topics.RECALL)

    def wait_for_device(self, timeout: float = 60.0) -> None:
        for client in (self._reset, self._device_truth):
            self.spin_until(client.service_is_ready, timeout, f'service {client.srv_name}')
        self.wait_for_action_server(self._perform, 'the PerformTask action server', timeout)
        # Readings and executions published before their subscribers listen would be lost.
        self.wait_for_subscribers(((topics.DISPLAY_READINGS, 1), (topics.EXECUTIONS, 2),
                                   (topics.ACTION_STEPS, 2), (topics.DEVICE_DESCRIPTION, 2)),
                                  timeout)
        self.spin_until(lambda: self.count_publishers(topics.DISPLAY_READINGS) >= 1, timeout,
                        'the display reader')

    def reset(self, seed: int) -> None:
        self.call(self._reset, ResetWorld.Request(seed=int(seed)))

    def device_truth(self) -> DeviceTruth.Response:
        return self.call(self._device_truth, DeviceTruth.Request())

    def recall_executions(self, routine: str = '', goal: str = '') -> list:
        """The executions memory holds (oldest first)."""
        return list(self.call(self._executions_recall, Recall.Request(
            kind=Recall.Request.KIND_EXECUTIONS, routine=routine, goal=goal)).executions)

    def perform(self, target: str, done_labels: Sequence[str] = (), time_limit: float = 0.0,
                timeout: float = 300.0, restart: bool = False,
                skip_learning: bool = False) -> PerformTask.Result:
        self.wait_for_action_server(self._perform, 'the PerformTask action server')
        sent = self._perform.send_goal_async(PerformTask.Goal(
            target=target, done_labels=list(done_labels), time_limit=float(time_limit),
            restart=bool(restart), skip_learning=bool(skip_learning)))
        self.spin_until(sent.done, 60.0, 'the PerformTask goal to be accepted')
        handle = sent.result()
        if not handle.accepted:
            raise DriverError('thinking rejected the PerformTask goal')
        result_future = handle.get_result_async()
        self.spin_until(result_future.done, timeout, 'the PerformTask result')
        result = result_future.result().result
        self.last_status = result_future.result().status    # GoalStatus.STATUS_*
        if not result.execution_id:
            raise DriverError(f'task failed: {result.message}')
        self.spin_until(lambda: any(e.execution_id == result.execution_id
                                    for e in self.executions), 30.0,
                        f'execution {result.execution_id}')
        self.spin_until(lambda: self.objects and self.objects[-1].revision >= result.revision,
                        30.0, f'learning objects revision {result.revision}')
        return result


class DeviceDriver(GraphDriver, DeviceTasks):
    """Drives device tasks against a running TLI graph, with bounded waits."""

    # the nodes wait_for_graph waits for
    GRAPH_NODES = ('device_sim_node', 'display_node', 'thinking_node', 'learning_node',
                   'memory_node')

    def __init__(self, spin_once: Callable[[float], None] | None = None, **kwargs) -> None:
        super().__init__('tli_device_driver', spin_once, **kwargs)
        self._setup_device()

    def wait_for_graph(self, timeout: float = 60.0) -> None:
        self.wait_for_device(timeout)
        self.spin_until(lambda: bool(self.objects), timeout, 'the latched learning objects')
        self.wait_for_subscribers(((topics.COLOR_IMAGE, 1),), timeout)
        self.settle()


class WorldDeviceDriver(WorldDriver, DeviceTasks):
    """Drives a tabletop world and a device beside it (experiment 4's graph)."""

    def __init__(self, spin_once: Callable[[float], None] | None = None, **kwargs) -> None:
        super().__init__(spin_once, **kwargs)
        self._setup_device(topics.DEVICE_RESET)
        self._select = self.create_client(SelectWorld, topics.SELECT_WORLD)
        self._reseed = self.create_client(ResetWorld, topics.RESET_WORLD)

    def wait_for_graph(self, timeout: float = 60.0) -> None:
        self.wait_for_device(timeout)
        super().wait_for_graph(timeout)

    def reseed_world(self, seed: int) -> None:
        """The tabletop's next draws from `seed`, whatever was presented before."""
        self.call(self._reseed, ResetWorld.Request(seed=int(seed), reseed_only=True))

    def select_world(self, scenario: str, seed: int) -> bool:
        """Present from this scenario's world from now on; True when it was built now."""
        return bool(self.call(self._select, SelectWorld.Request(scenario=scenario,
                                                                seed=int(seed))).built)


def task_succeeded(truth: DeviceTruth.Response, target: str, time_limit: float) -> bool:
    """The evaluator's verdict on a task from the device's ground truth."""
    return (bool(truth.running) and truth.running_mode == target
            and math.isfinite(truth.start_time)
            and (time_limit <= 0 or truth.start_time <= time_limit))
