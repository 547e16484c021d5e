"""Simulated robot at a device (washing machine): the pybullet DeviceWorld behind ROS interfaces.

Runs ExecuteActions goals step by step ('press:<button>', 'wait', 'observe'), publishing an
ActionStep event per step and, for 'observe', a camera frame set (colour, depth, camera info)
whose stamp the feedback carries. Publishes the device's description (controls and display
legend, latched) and /clock; resets on request; answers the evaluator's DeviceTruth queries.
The device's behaviour stays inside the world: nothing here publishes the mode order.
"""

from __future__ import annotations

import time

from builtin_interfaces.msg import Time
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from tli_common import topics
from tli_common.conversions import ns_to_stamp
from tli_common.node_main import destroy_actions, run_node
from tli_common.qos import EVENT_QOS, LATCHED_WRITER_QOS
from tli_common.ros_async import sleep
from tli_msgs.action import ExecuteActions
from tli_msgs.msg import ActionStep, DeviceDescription
from tli_msgs.srv import DeviceTruth, ResetWorld

from tli_sim.device import load_device_scenario
from tli_sim.device_world import DeviceWorld
from tli_sim.sim_node import SimulatorNode


def description_msg(description, stamp: Time) -> DeviceDescription:
    msg = DeviceDescription(device=description.name, buttons=list(description.buttons),
                            actions=list(description.actions),
                            indicator_labels=list(description.indicator_labels),
                            indicator_rows=[int(n) for n in description.indicator_rows])
    msg.header.stamp = stamp
    msg.header.frame_id = 'world'
    return msg


class DeviceSimNode(SimulatorNode):
    """Owns one DeviceWorld; executes robot actions on it and publishes what the camera sees."""

    def __init__(self, **kwargs) -> None:
        super().__init__(
            'device_sim_node', 'device', 'washing_machine',
            'device scenario file path, or a name in share/tli_sim/devices', 'missed presses',
            'frame of the camera images', 30.0, **kwargs)
        scenario = self._load_world(load_device_scenario, DeviceWorld)
        self._busy = False
        self._pub_steps = self.create_publisher(ActionStep, topics.ACTION_STEPS, EVENT_QOS)
        self._pub_description = self.create_publisher(DeviceDescription,
                                                      topics.DEVICE_DESCRIPTION,
                                                      LATCHED_WRITER_QOS)
        self.create_service(ResetWorld, topics.RESET_WORLD, self._on_reset)
        self.create_service(DeviceTruth, topics.DEVICE_TRUTH, self._on_truth)
        self._actions = ActionServer(
            self, ExecuteActions, topics.EXECUTE_ACTIONS, execute_callback=self._execute,
            goal_callback=lambda _: GoalResponse.ACCEPT,
            cancel_callback=lambda _: CancelResponse.ACCEPT)
        stamp = self._start_clock()
        self._pub_description.publish(description_msg(self.world.description(), stamp))
        self.get_logger().info(f'device {scenario.name!r} ready (seed {self.world.seed}, '
                               f'actions {list(self.world.actions())})')

    def _publish_frame(self) -> Time:
        stamp = self._publish_clock()
        self._publish_camera(stamp)
        return stamp

    # -- services ---------------------------------------------------------------------------

    def _on_reset(self, request: ResetWorld.Request,
                  response: ResetWorld.Response) -> ResetWorld.Response:
        if self._busy:
            response.success = False
            response.message = 'reset refused: an ExecuteActions goal is running'
            self.get_logger().warning(response.message)
            return response
        return self._reset_world(request, response)

    def _on_truth(self, _request: DeviceTruth.Request,
                  response: DeviceTruth.Response) -> DeviceTruth.Response:
        truth = self.world.truth()
        response.success = True
        response.powered = bool(truth.powered)
        response.selected_mode = truth.selected_mode or ''
        response.running = bool(truth.running)
        response.running_mode = truth.running_mode or ''
        response.start_time = float(truth.start_time)
        response.sim_time = float(truth.sim_time)
        response.presses = int(truth.presses)
        response.missed_presses = int(truth.missed_presses)
        response.dropped_presses = int(truth.dropped_presses)
        return response

    # -- actions ----------------------------------------------------------------------------

    async def _execute(self, goal_handle: ServerGoalHandle) -> ExecuteActions.Result:
        request = goal_handle.request
        result = ExecuteActions.Result()
        result.start_stamp = result.end_stamp = self._stamp()
        supported = self.world.actions()
        unknown = [a for a in request.actions if a not in supported]
        if unknown or not request.actions:
            result.message = (f'routine {request.routine_name!r}: unknown action(s) {unknown}; '
                              f'supported: {list(supported)}' if unknown
                              else f'routine {request.routine_name!r}: no actions given')
            self.get_logger().warning(result.message)
            goal_handle.abort()
            return result
        if self._busy:
            result.message = 'another ExecuteActions goal is running; one at a time'
            self.get_logger().warning(result.message)
            goal_handle.abort()
            return result
        self._busy = True
        try:
            return self._finish(goal_handle, result, await self._run_steps(goal_handle, result))
        finally:
            self._busy = False

    async def _run_steps(self, goal_handle: ServerGoalHandle,
                         result: ExecuteActions.Result) -> str:
        """Run the goal's steps; '' when all ran, else 'cancel' or 'abort' (message set)."""
        request = goal_handle.request
        timeout = request.step_timeout or float(self.get_parameter('step_timeout').value)
        for index, action in enumerate(request.actions):
            # Yield to the executor between steps, so cancel requests and services get through.
            await sleep(self, 0.0)
            if goal_handle.is_cancel_requested:
                result.message = f'cancelled after {index} of {len(request.actions)} steps'
                return 'cancel'
            started = time.monotonic()
            try:
                outcome = self.world.run(action)
            except (ValueError, RuntimeError) as exc:
                result.message = f'step {index} ({action}) failed: {exc}'
                self.get_logger().error(result.message)
                return 'abort'
            stamp = self._publish_frame() if action == 'observe' else self._publish_clock()
            effect = (ns_to_stamp(self._time_offset_ns + int(round(outcome.felt_at * 1e9)))
                      if outcome.felt_at is not None else stamp)
            self._report_step(request, index, action, outcome, stamp)
            result.outcomes.append(outcome.outcome)
            result.step_success.append(bool(outcome.success))
            result.attempts.append(int(outcome.attempts))
            result.effect_stamps.append(effect)
            result.executed_steps = index + 1
            result.end_stamp = stamp
            goal_handle.publish_feedback(ExecuteActions.Feedback(
                step=index, action=action, outcome=outcome.outcome,
                success=bool(outcome.success), attempts=int(outcome.attempts), stamp=stamp,
                effect_stamp=effect))
            if not outcome.success:
                result.message = f'step {index} ({action}) did not work: {outcome.outcome}'
                return 'abort'
            elapsed = time.monotonic() - started
            if elapsed > timeout:
                result.message = (f'step {index} ({action}) took {elapsed:.2f} s, over its '
                                  f'{timeout:.2f} s limit')
                self.get_logger().error(result.message)
                return 'abort'
        return ''

    def _report_step(self, request, index: int, action: str, outcome, stamp: Time) -> None:
        event = ActionStep(execution_id=request.execution_id, routine=request.routine_name,
                           index=index, action=action, success=bool(outcome.success),
                           outcome=outcome.outcome, attempts=int(outcome.attempts),
                           duration=float(outcome.duration))
        event.header.stamp = stamp
        event.header.frame_id = 'world'
        self._pub_steps.publish(event)

    def _finish(self, goal_handle: ServerGoalHandle, result: ExecuteActions.Result,
                status: str) -> ExecuteActions.Result:
        if status == 'cancel':
            goal_handle.canceled()
        elif status == 'abort':
            goal_handle.abort()
        else:
            result.success = True
            result.message = f'{result.executed_steps} action(s) executed'
            goal_handle.succeed()
        return result

    def destroy_node(self) -> None:
        destroy_actions(self)
        self.world.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(DeviceSimNode, args)


if __name__ == '__main__':
    main()
