"""Device tasks over ROS: a routine's acting and sensing steps on an ExecuteActions server,
its judge steps on the display readings of the images its observe steps took."""

from __future__ import annotations

from rclpy.action import ActionClient
from rclpy.node import Node
from tli_common import ros_async, topics
from tli_common.conversions import stamp_to_ns
from tli_common.qos import EVENT_LIVE_QOS
from tli_common.routines import ACT, DECIDE, Execution, Routine
from tli_msgs.action import ExecuteActions, PerformTask
from tli_msgs.msg import DisplayReading

from tli_thinking.routine_run import RoutineRun

MONITOR = ('wait', 'observe')   # the outcome check after an open-loop routine (not part of it)
OBSERVE_RETRIES = 2             # looks again when a reading is invalid (lamps hidden)
NO_READING = 'no reading of this image arrived'
_READINGS_KEPT = 64


class TaskRunner:
    """Runs one routine on the device: acting and sensing steps on the ExecuteActions server,
    judge steps here on the display readings of the images the observe steps took."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.count = 0
        self.missing_readings = 0     # observe steps whose image never got a reading in time
        self._readings: dict[int, DisplayReading] = {}
        self._execute = ActionClient(node, ExecuteActions, topics.EXECUTE_ACTIONS)
        node.create_subscription(DisplayReading, topics.DISPLAY_READINGS, self._on_reading,
                                 EVENT_LIVE_QOS)

    def _timeout(self) -> float:
        return float(self.node.get_parameter('action_timeout').value)

    def _on_reading(self, msg: DisplayReading) -> None:
        self._readings[stamp_to_ns(msg.header.stamp)] = msg
        while len(self._readings) > _READINGS_KEPT:
            self._readings.pop(next(iter(self._readings)))

    async def run(self, routine: Routine, target: str, done: tuple[str, ...], time_limit: float,
                  purpose: str, goal: str, goal_handle) -> Execution:
        """Execute a routine (open-loop: one goal, then an outcome check)."""
        self.count += 1
        execution_id = f'{self.node.get_name()}_x{self.count:04d}'
        run = RoutineRun(routine, target, done)
        began = last_act = None
        if not routine.reactive:
            actions = [s.action for s in routine.steps]
            result = await self._actions(execution_id, routine.name, actions)
            began = stamp_to_ns(result.start_stamp)
            for index, action in enumerate(actions):
                run.next_step()
                if index < len(result.outcomes):
                    run.record(result.outcomes[index], bool(result.step_success[index]),
                               int(result.attempts[index]), stamp_to_ns(result.end_stamp) / 1e9)
                else:
                    run.record(f'not executed: {result.message}', False)
                    break
                last_act = stamp_to_ns(result.effect_stamps[index])
            if not run.failed:
                run.set_final_reading(await self._check_outcome(execution_id, routine.name))
        else:
            while (step := run.next_step()) is not None:
                if goal_handle.is_cancel_requested:
                    run.abort('cancelled')
                    break
                if step.kind == DECIDE:
                    run.decide()
                    continue
                result = await self._actions(execution_id, routine.name, [step.action])
                began = stamp_to_ns(result.start_stamp) if began is None else began
                end = stamp_to_ns(result.end_stamp)
                if not result.outcomes:
                    run.record(f'not executed: {result.message}', False)
                    continue
                success, outcome = bool(result.step_success[0]), result.outcomes[0]
                if step.action == 'observe' and success:
                    reading = await self._reading(end)
                    for _ in range(OBSERVE_RETRIES):   # hidden lamps: look once more
                        if reading.valid:
                            break
                        again = await self._actions(execution_id, routine.name, ['observe'])
                        end = stamp_to_ns(again.end_stamp)
                        reading = (await self._reading(end) if all(again.step_success)
                                   else reading)
                    success = reading.valid
                    outcome = (','.join(sorted(reading.lit_labels)) if reading.valid
                               else f'invalid: {reading.message}')
                run.record(outcome, success, int(result.attempts[0]), end / 1e9)
                if step.kind == ACT:
                    last_act = stamp_to_ns(result.effect_stamps[0])
                goal_handle.publish_feedback(PerformTask.Feedback(
                    execution_id=execution_id, step=len(run.executed) - 1,
                    action=step.action, outcome=outcome))
        # until the last acting step took effect (a press: when the finger felt it go in)
        duration = ((last_act - began) / 1e9) if began is not None and last_act else 0.0
        in_time = time_limit <= 0 or duration <= time_limit
        return run.to_execution(execution_id, duration, time_limit, in_time, purpose,
                                routine.origin, goal)

    async def _actions(self, execution_id: str, routine: str, actions: list[str]):
        goal = ExecuteActions.Goal(execution_id=execution_id, routine_name=routine,
                                   actions=list(actions))
        response = await ros_async.run_action(self.node, self._execute, goal, self._timeout())
        return response.result

    async def _reading(self, stamp_ns: int) -> DisplayReading:
        """The display reading of the image taken at stamp_ns; an invalid one when none came
        within `reading_timeout` (the image travels best effort, a reader may start late):
        counted and logged, and the observe step looks again as for hidden lamps."""
        timeout = float(self.node.get_parameter('reading_timeout').value)
        arrived = await ros_async.wait_until(self.node, lambda: stamp_ns in self._readings,
                                             timeout)
        if not arrived:
            self.missing_readings += 1
            self.node.get_logger().warning(
                f'no display reading for the image of {stamp_ns} ns within {timeout:.1f} s '
                f'(the image or its reading was lost; {self.missing_readings} so far): '
                'looking again')
            return DisplayReading(valid=False, message=NO_READING)
        return self._readings.pop(stamp_ns)

    async def _check_outcome(self, execution_id: str, routine: str) -> list[str]:
        """Look at the display after an open-loop routine: the lit labels ([] if unreadable)."""
        result = await self._actions(execution_id, f'{routine}/outcome_check', list(MONITOR))
        if len(result.outcomes) < len(MONITOR) or not all(result.step_success):
            return []
        reading = await self._reading(stamp_to_ns(result.end_stamp))
        if reading.message == NO_READING:     # lost on the way, not unreadable: look again
            again = await self._actions(execution_id, f'{routine}/outcome_check', ['observe'])
            if all(again.step_success):
                reading = await self._reading(stamp_to_ns(again.end_stamp))
        return list(reading.lit_labels) if reading.valid else []
