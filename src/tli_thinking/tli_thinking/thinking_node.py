"""Thinking node: the ROS adapter of the thinking core (`tli_thinking.loop`).

The core runs Algorithm 1 for every learning object (inputs X_t, outputs and model Y_t / M_t,
action routines A_t / R_t^act) and owns O_t and Phi_t; this node declares the parameters
(`tli_thinking.parameters`), wires the core's port over ROS (`tli_thinking.ros_port`), the
device tasks (`tli_thinking.task_runner`) and the autonomous mode (`tli_thinking.autonomous`),
serves the Adapt and PerformTask actions, publishes O_t (latched) and the thinking state, and
keeps Phi_t, O_t and the kept rejections in its state file. Every plan, evidence batch,
candidate, open-set check and verification is published, so that memory and the recorder keep
it.

With an ``initial_routine`` parameter the node also runs device tasks (PerformTask): each task
executes the routine A_t holds for its goal through an ExecuteActions server (judge steps here,
on the display readings perception publishes), records the execution in memory, and hands it
to the core, which may adapt A_t.
"""

from __future__ import annotations

import base64
import json
import math
import time

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from tli_common import ros_async, topics
from tli_common.conversions import execution_to_msg
from tli_common.node_main import destroy_actions, run_node
from tli_common.qos import EVENT_QOS, LATCHED_QOS, LATCHED_WRITER_QOS
from tli_common.routines import ACT, goal_key, kind_of, parse_routine, Routine, RoutineError
from tli_msgs.action import Adapt, PerformTask
from tli_msgs.msg import DeviceDescription, LearningObjects, RoutineExecution, ThinkingState

from tli_thinking import convert
from tli_thinking.evidence_preferences import ThinkingMemory
from tli_thinking.loop import ThinkingCore
from tli_thinking.parameters import config_from, config_problem, PARAMETERS
from tli_thinking.port import PortError
from tli_thinking.autonomous import AutonomousCheck
from tli_thinking.ros_port import POLL, RosPort
from tli_thinking.task_runner import TaskRunner
from tli_thinking.vocabulary import (ACCEPTED, COLLECT, COLLECTED, CycleError, EVALUATE, IDLE,
                                     REJECTED, ROUTINE_STRATEGIES, Situation, STRATEGIES)

__all__ = ['STRATEGIES', 'ROUTINE_STRATEGIES', 'ThinkingNode', 'main']


def parse_routine_parameter(text: str, name: str = 'initial') -> Routine:
    """The initial routine from its parameter: JSON of the list form (see tli_common.routines)."""
    try:
        spec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RoutineError(f'initial_routine is not valid JSON: {exc}') from exc
    return parse_routine(name, spec)


class ThinkingNode(Node):
    """Runs the thinking-learning loop and owns the learning objects O_t."""

    def __init__(self, **kwargs) -> None:
        super().__init__('thinking_node', **kwargs)
        config = config_from(PARAMETERS.declare(self))
        self._state_file = str(self.get_parameter('state_file').value)
        memory = ThinkingMemory.load(self._state_file) if self._state_file else ThinkingMemory()
        if not memory.sources.counts_:   # a fresh Phi_0: its satisficing level from the parameter
            memory.sources.aspiration = float(self.get_parameter('evidence_aspiration').value)
        self.port = RosPort(self, lambda: self.core.objects.model.model_type)
        self.core = ThinkingCore(config, self.port, memory, on_objects=self._publish_objects,
                                 on_phase=self._on_phase, on_state=self._save_state)
        restored = self._restore()
        self._busy = False
        self._checking = False     # the autonomous check is looking
        self._check = AutonomousCheck(self.port, lambda: self.core.objects.model.model_id,
                                      lambda name: self.get_parameter(name).value,
                                      lambda: self.core.config.sufficient_accuracy)

        self._pub_objects = self.create_publisher(
            LearningObjects, topics.LEARNING_OBJECTS, LATCHED_WRITER_QOS)
        self._pub_state = self.create_publisher(ThinkingState, topics.THINKING_STATE,
                                                LATCHED_WRITER_QOS)
        self._goal_handle = None
        self._adapt_server = ActionServer(
            self, Adapt, topics.ADAPT, execute_callback=self._execute_adapt,
            goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT)
        self.runner: TaskRunner | None = None
        if self.get_parameter('initial_routine').value:
            initial = parse_routine_parameter(self.get_parameter('initial_routine').value)
            self.core.set_initial_routine(initial, restored)
            self.runner = TaskRunner(self)
            self._pub_execution = self.create_publisher(RoutineExecution, topics.EXECUTIONS,
                                                        EVENT_QOS)
            self.create_subscription(DeviceDescription, topics.DEVICE_DESCRIPTION,
                                     self._on_description, LATCHED_QOS)
            self._task_server = ActionServer(
                self, PerformTask, topics.PERFORM_TASK, execute_callback=self._perform,
                goal_callback=self._on_task_goal,
                cancel_callback=lambda _: CancelResponse.ACCEPT)
        if self.get_parameter('autonomous').value:
            self._timer = self.create_timer(float(self.get_parameter('autonomous_period').value),
                                            self._on_timer)
        PARAMETERS.on_change(self, self._on_parameters, check=config_problem)
        self._publish_objects()
        self._publish_state()
        self.get_logger().info(
            f'thinking with strategy {config.strategy!r}, '
            f'X_0={list(self.core.objects.input_features)}'
            + (f'; restored O_t revision {self.core.objects.revision} and Phi_t '
               f'({len(memory.sources.preferences())} preferences) from '
               f'{self._state_file}' if restored else ''))

    def destroy_node(self) -> None:
        destroy_actions(self)
        super().destroy_node()

    def _on_parameters(self, changes: dict) -> None:
        """Parameters set at run time: the core's take effect from its next cycle or task."""
        self.core.reconfigure(config_from(PARAMETERS.values(self)))

    # ------------------------------------------------------------------ state
    def stamp(self):
        return self.get_clock().now().to_msg()

    def _publish_objects(self) -> None:
        msg = convert.objects_to_msg(self.core.objects)
        msg.header.stamp = self.stamp()
        self._save_state()
        self._pub_objects.publish(msg)

    def _restore(self) -> bool:
        """O_t and the kept rejections from the state file's last save (False: nothing)."""
        extra = self.core.memory.extra
        saved = extra.get('objects')
        if not saved:
            return False
        msg = deserialize_message(base64.b64decode(saved), LearningObjects)
        self.core.restore(convert.objects_from_msg(msg), extra)
        return True

    def _save_state(self) -> None:
        """Phi_t, O_t and the kept rejections, written atomically before O_t is published and
        after every verification: what the graph has been told survives a kill."""
        if not self._state_file:
            return
        core = self.core
        extra = core.memory.extra
        extra['objects'] = base64.b64encode(
            serialize_message(convert.objects_to_msg(core.objects))).decode()
        extra.update(core.kept())
        core.memory.save(self._state_file)

    def _on_phase(self, phase: int, detail: str) -> None:
        self._publish_state()
        if self._goal_handle is not None:
            self._goal_handle.publish_feedback(Adapt.Feedback(
                phase=phase, plan_id=self.core.plan_id, detail=detail))

    def _publish_state(self) -> None:
        core = self.core
        prefs = core.memory.sources.preferences()
        rejected_at = core.rejected_at()
        rejected = sorted(rejected_at)
        msg = ThinkingState(
            phase=core.phase, strategy=core.config.strategy, active_plan_id=core.plan_id,
            need=convert.need_to_msg(core.need), evaluated_score=float(core.score),
            cycles=core.cycles, accepted_updates=core.accepted, rejected_updates=core.rejected,
            evidence_cost=float(core.cost), pending_candidates=list(core.pending),
            rejected_candidates=rejected,
            rejected_at_evidence=[int(rejected_at[n]) for n in rejected],
            preference_keys=list(prefs), preference_values=[float(v) for v in prefs.values()])
        msg.header.stamp = self.stamp()
        self._pub_state.publish(msg)

    # ------------------------------------------------------------------ Adapt
    def _on_goal(self, goal) -> GoalResponse:
        if self._busy:
            self.get_logger().warning('Adapt goal rejected: a cycle is already in progress')
            return GoalResponse.REJECT
        if goal.initial_features and not goal.restart:
            self.get_logger().warning('Adapt goal rejected: initial_features without restart '
                                      '(X_0 is set only when a new task starts)')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute_adapt(self, goal_handle) -> Adapt.Result:
        request = goal_handle.request
        result = Adapt.Result()
        if self._busy:
            goal_handle.abort()
            result.message = 'a cycle is already in progress'
            return result
        max_cycles = request.max_cycles or int(self.get_parameter('max_cycles').value)
        self._busy = True
        self._goal_handle = goal_handle
        core = self.core
        try:
            self.port.take_collected()
            outcome = await core.adapt(
                Situation(list(request.episode_ids) or None), max_cycles,
                request.max_problems, request.restart, tuple(request.initial_features),
                cancelled=lambda: goal_handle.is_cancel_requested,
                collected=self.port.take_collected)
            if outcome == 'cancelled':
                goal_handle.canceled()
                result.message = 'cancelled'
                return self._fill_result(result)
            goal_handle.succeed()
            result.success = True
            result.need_open = core.need is not None
            result.message = 'objects sufficient' if core.need is None else (
                'stopped with an open need: ' + core.need.description)
        except (CycleError, PortError, TimeoutError, ValueError) as exc:
            self.get_logger().error(f'adaptation cycle failed: {exc}')
            goal_handle.abort()
            result.message = str(exc)
        finally:
            self._busy = False
            self._goal_handle = None
            core.set_phase(IDLE)
        return self._fill_result(result)

    def _fill_result(self, result: Adapt.Result) -> Adapt.Result:
        core = self.core
        result.cycles = core.cycles
        result.accepted_updates = core.accepted
        result.rejected_updates = core.rejected
        result.revision = core.objects.revision
        result.evaluated_score = float(core.score)
        result.problem_ids = list(core.problem_ids)
        return result

    def _on_timer(self) -> None:
        # The check awaits services, so it runs as an executor task: a coroutine callback would
        # hold this node's callback group, and with it the service responses it waits for.
        # Looking (counts, the accuracy watch) does not hold thinking: an Adapt goal may start
        # meanwhile, and the check then leaves the cycles to it.
        if not self._busy and not self._checking:
            self._checking = True
            self.executor.create_task(self._autonomous_check())

    async def _autonomous_check(self) -> None:
        ran = False
        try:
            if not await self._check.due() or self._busy:   # or a goal started while we looked
                return
            self._busy = ran = True
            self._check.started()
            situation = Situation()
            for _ in range(int(self.get_parameter('max_cycles').value)):
                if await self.core.cycle(situation) not in (ACCEPTED, REJECTED, COLLECTED):
                    break
        except (CycleError, PortError, TimeoutError, ValueError) as exc:
            self.get_logger().error(f'autonomous cycle failed: {exc}')
        finally:
            self._checking = False
            if ran:
                self._busy = False
                self.core.set_phase(IDLE)

    # ------------------------------------------------------------------ PerformTask
    def _on_description(self, msg: DeviceDescription) -> None:
        self.core.device_offers(tuple(a for a in msg.actions if kind_of(a) == ACT))

    def _on_task_goal(self, goal) -> GoalResponse:
        if self._busy:
            self.get_logger().warning('PerformTask goal rejected: a task is in progress')
            return GoalResponse.REJECT
        if not goal.target:
            self.get_logger().warning('PerformTask goal rejected: no target label')
            return GoalResponse.REJECT
        if not math.isfinite(goal.time_limit) or goal.time_limit < 0:
            self.get_logger().warning(
                f'PerformTask goal rejected: time_limit {goal.time_limit} is not a finite '
                'number >= 0')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _perform(self, goal_handle) -> PerformTask.Result:
        request = goal_handle.request
        result = PerformTask.Result()
        done = tuple(request.done_labels) or (request.target,)
        goal = goal_key(request.target, done)
        core = self.core
        self._busy = True
        try:
            routine, purpose = core.routine_for_task(goal, request.restart)
            revision = core.objects.revision
            core.set_phase(COLLECT if purpose != 'task' else EVALUATE)
            execution = await self.runner.run(routine, request.target, done,
                                              request.time_limit, purpose, goal, goal_handle)
            self._pub_execution.publish(execution_to_msg(
                execution, self.get_clock().now().nanoseconds, revision))
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                result.execution_id = execution.execution_id
                result.message = f'cancelled after {len(execution.steps)} steps'
                return result
            await self._stored(execution.execution_id, routine.name, goal)
            outcome = await core.after_task(goal, routine, execution,
                                            learn=not request.skip_learning)
        except (CycleError, PortError, TimeoutError, RuntimeError, RoutineError,
                ValueError) as exc:
            result.message = f'{type(exc).__name__}: {exc}'.rstrip(': ')
            self.get_logger().error(f'task failed: {result.message}')
            goal_handle.abort()
            return result
        finally:
            self._busy = False
            core.set_phase(IDLE)
        result.success = execution.success
        result.goal_reached = execution.goal_reached
        result.in_time = execution.in_time
        result.duration = execution.duration
        result.routine = routine.name
        result.routine_length = len(execution.steps)
        result.execution_id = execution.execution_id
        result.revision = core.objects.revision
        result.adapted = outcome.adapted
        result.problem_id = outcome.problem_id
        result.problem_open = outcome.problem_open
        result.message = (f'{purpose} with {routine.name!r}: '
                          + ('goal reached' if execution.goal_reached else 'goal not reached')
                          + (' in time' if execution.in_time else ' too late'))
        # a task whose goal was not reached in time ends aborted (its result says why), as
        # a ROS action client expects; the execution is recorded and learned from either way
        if execution.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    async def _stored(self, execution_id: str, routine: str, goal: str) -> None:
        """Until memory holds the execution just published (the evaluation recalls it)."""
        deadline = time.monotonic() + float(self.get_parameter('collect_timeout').value)
        while time.monotonic() < deadline:
            if any(e.execution_id == execution_id
                   for e in await self.port.executions(routine=routine, goal=goal)):
                return
            await ros_async.sleep(self, POLL)
        self.get_logger().warning(f'execution {execution_id} not in memory yet')


def main(args=None) -> None:
    run_node(ThinkingNode, args)


if __name__ == '__main__':
    main()

