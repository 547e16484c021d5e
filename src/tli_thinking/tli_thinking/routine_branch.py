"""The action-routine side of the thinking node: PerformTask, and the adaptation of A_t.

Each PerformTask goal runs one routine on the device through an ExecuteActions server: acting
and sensing steps there, judge steps here on the display readings perception publishes. Every
execution goes to memory and the bag as a RoutineExecution. After a task, thinking evaluates
the routine from its history in memory and, by strategy:

- proposed: IdentifyNeed (a reactive routine that reaches its goal inefficiently) ->
  PlanEvidence (successful and failed executions from memory, repeated executions to verify) ->
  Learn (ProposeRoutine: learning infers a shorter routine from the history) -> Verify (the
  candidate runs the next tasks; it replaces A_t only after `routine_verify_runs` successes, and
  is rejected on any failure) -> UpdateObject (A_t, R_t^act). An adopted routine that ever
  fails is dropped: the goal falls back to the reactive routine.
- random: random action search: random open-loop sequences tried as tasks, no verification;
  it stops at the first success, or keeps the last sequence once its budget is spent.
- rl: tabular Q-learning over the device's actions (trial and error) until its greedy
  sequence succeeded on consecutive trials.
- fixed: A_0 is never changed.

Nothing here knows a device, a button or a mode: actions come from the routine and from the
device description, labels from the task.
"""

from __future__ import annotations

from collections.abc import Callable
import json
import math
from typing import Any

import numpy as np
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from tli_common import ros_async, topics
from tli_common.conversions import (execution_from_msg, execution_to_msg, routine_from_msg,
                                    routine_to_msg, stamp_to_ns)
from tli_common.qos import EVENT_QOS, LATCHED_QOS
from tli_common.routines import (ACT, DECIDE, Execution, goal_key, kind_of, open_loop,
                                 ORIGIN_SEARCHED, parse_routine, Routine, RoutineError)
from tli_msgs.action import ExecuteActions, PerformTask
from tli_msgs.msg import (CandidateUpdate, DeviceDescription, DisplayReading, Evidence,
                          EvidenceRequest, LearningNeed, LearningPlan, RoutineExecution,
                          ThinkingState, VerificationResult)
from tli_msgs.srv import ProposeRoutine, Recall

from tli_thinking.convert import need_to_msg
from tli_thinking.routine_reasoning import (evaluate_routine, identify_routine_need,
                                            routine_verdict)
from tli_thinking.routine_run import RoutineRun
from tli_thinking.routine_search import QLearningSearch, RandomActionSearch

ROUTINE_STRATEGIES = ('proposed', 'fixed', 'random', 'rl')
MONITOR = ('wait', 'observe')   # the outcome check after an open-loop routine (not part of it)
OBSERVE_RETRIES = 2             # looks again when a reading is invalid (lamps hidden)
_READINGS_KEPT = 64


def parse_routine_parameter(text: str, name: str = 'initial') -> Routine:
    """The initial routine from its parameter: JSON of the list form (see tli_common.routines)."""
    try:
        spec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RoutineError(f'initial_routine is not valid JSON: {exc}') from exc
    return parse_routine(name, spec)


class RoutineBranch:
    """Owns the routine state of the thinking node (A_t itself lives in the node's O_t)."""

    def __init__(self, node: Node, initial: Routine, strategy: str, seed: int,
                 get_objects: Callable[[], Any], set_objects: Callable[[Any], None]) -> None:
        if strategy not in ROUTINE_STRATEGIES:
            raise ValueError(f'routine strategy {strategy!r} is not one of {ROUTINE_STRATEGIES}')
        self.node = node
        self.initial = initial
        self.strategy = strategy
        self._rng = np.random.default_rng([seed, 4])
        self._get_objects = get_objects
        self._set_objects = set_objects
        gp = node.get_parameter
        self.min_support = int(gp('routine_min_support').value)
        self.verify_runs = int(gp('routine_verify_runs').value)
        self.min_efficiency = float(gp('routine_min_efficiency').value)
        self.search_budget = int(gp('routine_search_budget').value)
        self.timeout = float(gp('action_timeout').value)
        self._count = 0
        self._busy = False
        self._readings: dict[int, DisplayReading] = {}
        self._device_actions: tuple[str, ...] = ()
        self._verifying: dict[str, dict[str, Any]] = {}   # goal -> candidate under verification
        self._searches: dict[str, Any] = {}               # goal -> search strategy state
        self._proposed_at: dict[str, int] = {}            # goal -> executions when last proposed
        # rejected candidates (kept): id -> (why, executions of the goal's history then)
        self.rejected: dict[str, tuple[str, int]] = {}

        self._execute = ActionClient(node, ExecuteActions, topics.EXECUTE_ACTIONS)
        self._propose = node.create_client(ProposeRoutine, topics.PROPOSE_ROUTINE)
        self._pub_execution = node.create_publisher(RoutineExecution, topics.EXECUTIONS,
                                                    EVENT_QOS)
        node.create_subscription(DisplayReading, topics.DISPLAY_READINGS, self._on_reading,
                                 EVENT_QOS)
        node.create_subscription(DeviceDescription, topics.DEVICE_DESCRIPTION,
                                 self._on_description, LATCHED_QOS)
        self._server = ActionServer(
            node, PerformTask, topics.PERFORM_TASK, execute_callback=self._perform,
            goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT)

    # ------------------------------------------------------------------ inputs
    def _on_reading(self, msg: DisplayReading) -> None:
        self._readings[stamp_to_ns(msg.header.stamp)] = msg
        while len(self._readings) > _READINGS_KEPT:
            self._readings.pop(next(iter(self._readings)))

    def _on_description(self, msg: DeviceDescription) -> None:
        self._device_actions = tuple(a for a in msg.actions if kind_of(a) == ACT)

    def _on_goal(self, goal) -> GoalResponse:
        if self._busy:
            self.node.get_logger().warning('PerformTask goal rejected: a task is in progress')
            return GoalResponse.REJECT
        if not goal.target:
            self.node.get_logger().warning('PerformTask goal rejected: no target label')
            return GoalResponse.REJECT
        if not math.isfinite(goal.time_limit) or goal.time_limit < 0:
            self.node.get_logger().warning(
                f'PerformTask goal rejected: time_limit {goal.time_limit} is not a finite '
                'number >= 0')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    # ------------------------------------------------------------------ the task
    async def _perform(self, goal_handle) -> PerformTask.Result:
        request = goal_handle.request
        result = PerformTask.Result()
        done = tuple(request.done_labels) or (request.target,)
        goal = goal_key(request.target, done)
        self._busy = True
        try:
            routine, purpose = self._choose(goal)
            revision = self._get_objects().revision
            execution = await self._run(routine, request.target, done, request.time_limit,
                                        purpose, goal, goal_handle)
            self._publish_execution(execution, revision)
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                result.execution_id = execution.execution_id
                result.message = f'cancelled after {len(execution.steps)} steps'
                return result
            adapted = await self._after(goal, routine, execution)
        except (TimeoutError, RuntimeError, RoutineError, ValueError) as exc:
            self.node.get_logger().error(f'task failed: {exc}')
            goal_handle.abort()
            result.message = str(exc)
            return result
        finally:
            self._busy = False
            self.node._set_phase(ThinkingState.PHASE_IDLE)
        result.success = execution.success
        result.goal_reached = execution.goal_reached
        result.in_time = execution.in_time
        result.duration = execution.duration
        result.routine = routine.name
        result.routine_length = len(execution.steps)
        result.execution_id = execution.execution_id
        result.revision = self._get_objects().revision
        result.adapted = adapted
        result.message = (f'{purpose} with {routine.name!r}: '
                          + ('goal reached' if execution.goal_reached else 'goal not reached')
                          + (' in time' if execution.in_time else ' too late'))
        goal_handle.succeed()
        return result

    def _choose(self, goal: str) -> tuple[Routine, str]:
        """The routine for this task, and what the execution is for."""
        if goal in self._verifying:
            return self._verifying[goal]['candidate'], RoutineExecution.PURPOSE_VERIFICATION
        search = self._searches.get(goal)
        if search is not None and not search['done']:
            sequence = search['agent'].propose()
            search['last'] = sequence
            name = f'{self.strategy}_trial_{search["agent"].trials + 1}'
            return (open_loop(name, sequence, ORIGIN_SEARCHED, goal),
                    RoutineExecution.PURPOSE_TRIAL)
        routine = self._get_objects().routine_for(goal)
        if routine is None:
            raise RoutineError('A_t holds no routine for this goal')
        return routine, RoutineExecution.PURPOSE_TASK

    async def _run(self, routine: Routine, target: str, done: tuple[str, ...],
                   time_limit: float, purpose: str, goal: str, goal_handle) -> Execution:
        """Execute a routine (open-loop: one goal, then an outcome check)."""
        self._count += 1
        execution_id = f'{self.node.get_name()}_x{self._count:04d}'
        self.node._set_phase(ThinkingState.PHASE_COLLECT if purpose != 'task'
                             else ThinkingState.PHASE_EVALUATE)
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
                lit = await self._check_outcome(execution_id, routine.name)
                run.set_final_reading(lit)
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
        response = await ros_async.run_action(self.node, self._execute, goal, self.timeout)
        return response.result

    async def _reading(self, stamp_ns: int) -> DisplayReading:
        """The display reading of the image taken at stamp_ns."""
        arrived = await ros_async.wait_until(self.node, lambda: stamp_ns in self._readings,
                                             self.timeout)
        if not arrived:
            raise TimeoutError(f'no display reading for the image of {stamp_ns} ns')
        return self._readings.pop(stamp_ns)

    async def _check_outcome(self, execution_id: str, routine: str) -> list[str]:
        """Look at the display after an open-loop routine: the lit labels ([] if unreadable)."""
        result = await self._actions(execution_id, f'{routine}/outcome_check', list(MONITOR))
        if len(result.outcomes) < len(MONITOR) or not all(result.step_success):
            return []
        reading = await self._reading(stamp_to_ns(result.end_stamp))
        return list(reading.lit_labels) if reading.valid else []

    def _publish_execution(self, execution: Execution, revision: int) -> None:
        now = self.node.get_clock().now().nanoseconds
        self._pub_execution.publish(execution_to_msg(execution, now, revision))

    # ------------------------------------------------------------------ adaptation
    async def _after(self, goal: str, routine: Routine, execution: Execution) -> bool:
        """Learn from one execution; True when A_t changed."""
        if execution.purpose == RoutineExecution.PURPOSE_VERIFICATION:
            return self._verify(goal, execution)
        if execution.purpose == RoutineExecution.PURPOSE_TRIAL:
            return self._search_step(goal, execution)
        if (self.strategy == 'proposed' and not routine.reactive and not execution.success
                and routine is not self.initial):
            # An adopted routine failed: fall back to the reactive routine, keep it as evidence.
            # (The search baselines keep what they adopted: they neither verify nor monitor.)
            self.rejected[f'{routine.name}@{execution.execution_id}'] = (
                f'failed in task {execution.execution_id}; fell back to {self.initial.name!r}',
                self._count)
            self._set_objects(self._get_objects().without_routine_for(goal))
            self.node.get_logger().warning(f'{routine.name!r} failed: back to the reactive '
                                           'routine')
            return True
        if self.strategy == 'fixed':
            return False
        executions = await self._history(routine, goal)
        need = identify_routine_need(routine, evaluate_routine(routine, executions),
                                     self.min_efficiency)
        self.node._need = need
        self.node._set_phase(ThinkingState.PHASE_IDENTIFY_NEED)
        if need is None:
            return False
        if self.strategy in ('random', 'rl'):
            if goal not in self._searches:
                agent = (RandomActionSearch(self._device_actions or routine.acting_actions,
                                            self._rng, budget=self.search_budget)
                         if self.strategy == 'random'
                         else QLearningSearch(routine, self._rng, budget=3 * self.search_budget))
                self._searches[goal] = {'agent': agent, 'done': False, 'last': ()}
            return False
        return await self._reconstruct(goal, routine, need, executions)

    async def _history(self, routine: Routine, goal: str) -> list[Execution]:
        response = await ros_async.call(self.node, self.node._recall, Recall.Request(
            kind=Recall.Request.KIND_EXECUTIONS, routine=routine.name, goal=goal),
            self.timeout)
        if not response.success:
            raise RuntimeError(f'memory refused the executions: {response.message}')
        return [execution_from_msg(m) for m in response.executions]

    async def _reconstruct(self, goal: str, routine: Routine, need, executions) -> bool:
        reaching = [e for e in executions if e.goal_reached]
        if len(reaching) < self.min_support or self._proposed_at.get(goal) == len(executions):
            return False
        self._proposed_at[goal] = len(executions)
        node = self.node
        node._cycles += 1
        node._plan_id = f'routine_plan_{node._cycles}'
        node._set_phase(ThinkingState.PHASE_PLAN_EVIDENCE)
        failed = [e for e in executions if not e.goal_reached]
        plan = LearningPlan(plan_id=node._plan_id, strategy=self.strategy,
                            need=need_to_msg(need), target=LearningNeed.COMPONENT_ACTIONS)
        plan.evidence = [
            EvidenceRequest(source=EvidenceRequest.SOURCE_SUCCESSFUL_EXECUTIONS,
                            count=len(reaching), purpose=EvidenceRequest.PURPOSE_TRAIN,
                            description='executions of the routine that reached the goal: '
                                        'which decisions and loop counts never varied'),
            EvidenceRequest(source=EvidenceRequest.SOURCE_FAILED_EXECUTIONS,
                            count=len(failed), purpose=EvidenceRequest.PURPOSE_TRAIN,
                            description='executions that did not reach it: the same actions '
                                        'must not have failed'),
            EvidenceRequest(source=EvidenceRequest.SOURCE_EXECUTION, count=self.verify_runs,
                            purpose=EvidenceRequest.PURPOSE_HOLDOUT,
                            description='repeated executions of the candidate on the next '
                                        'tasks before it may replace A_t')]
        plan.header.stamp = node._stamp()
        node._pub_plan.publish(plan)
        node._set_phase(ThinkingState.PHASE_COLLECT)
        evidence_ids = []
        for source, group in ((EvidenceRequest.SOURCE_SUCCESSFUL_EXECUTIONS, reaching),
                              (EvidenceRequest.SOURCE_FAILED_EXECUTIONS, failed)):
            evidence = Evidence(evidence_id=f'{node._plan_id}_{source}', plan_id=node._plan_id,
                                source=source, purpose=EvidenceRequest.PURPOSE_TRAIN,
                                episode_ids=[e.execution_id for e in group],
                                cost=0.1 * len(group))
            evidence.header.stamp = node._stamp()
            node._pub_evidence.publish(evidence)
            node._cost += evidence.cost
            evidence_ids.append(evidence.evidence_id)
        node._set_phase(ThinkingState.PHASE_LEARN)
        request = ProposeRoutine.Request(current=routine_to_msg(routine),
                                         min_support=self.min_support)
        request.executions = [execution_to_msg(e) for e in executions]
        response = await ros_async.call(node, self._propose, request, self.timeout)
        for finding in response.findings:
            node.get_logger().info(f'history of {routine.name!r}: {finding}')
        if not response.success:
            key = f'{node._plan_id}_none'
            self.rejected[key] = (response.message, len(executions))
            node.get_logger().info(f'no routine candidate: {response.message}')
            return False
        candidate = routine_from_msg(response.candidate)
        candidate_id = f'{node._plan_id}_routine'
        update = CandidateUpdate(candidate_id=candidate_id, plan_id=node._plan_id,
                                 operation=CandidateUpdate.OP_REPLACE_ROUTINE,
                                 routine=response.candidate, evidence_ids=evidence_ids,
                                 findings=list(response.findings))
        update.header.stamp = node._stamp()
        node._pub_candidate.publish(update)
        node._pending = [candidate_id]
        self._verifying[goal] = {'candidate': candidate, 'id': candidate_id, 'runs': [],
                                 'plan': node._plan_id, 'evidence': evidence_ids,
                                 'length': sum(len(e.steps) for e in reaching) / len(reaching)}
        node.get_logger().info(f'candidate {candidate.acting_actions} from {response.support} '
                               f'executions; verifying by {self.verify_runs} executions')
        node._set_phase(ThinkingState.PHASE_VERIFY)
        return False

    def _verify(self, goal: str, execution: Execution) -> bool:
        state = self._verifying[goal]
        state['runs'].append(execution)
        verdict = routine_verdict(state['candidate'], state['length'], state['runs'],
                                  self.verify_runs)
        if verdict.accepted is None:
            return False
        del self._verifying[goal]
        node = self.node
        node._pending = []
        msg = VerificationResult(candidate_id=state['id'], plan_id=state['plan'],
                                 accepted=bool(verdict.accepted), reason=verdict.reason,
                                 evidence_ids=[*state['evidence'],
                                               *(e.execution_id for e in state['runs'])],
                                 baseline_scores=[], candidate_scores=[
                                     float(e.success) for e in state['runs']],
                                 mean_improvement=float('nan'), lower_bound=float('nan'),
                                 win_fraction=verdict.successes / max(1, verdict.runs),
                                 holdout_baseline=float('nan'), holdout_candidate=float('nan'))
        msg.criteria = [c[0] for c in verdict.criteria]
        msg.criterion_values = [float(c[1]) for c in verdict.criteria]
        msg.criterion_thresholds = [float(c[2]) for c in verdict.criteria]
        msg.criterion_passed = [bool(c[3]) for c in verdict.criteria]
        msg.header.stamp = node._stamp()
        node._pub_verification.publish(msg)
        if not verdict.accepted:
            node._rejected += 1
            self.rejected[state['id']] = (verdict.reason, self._count)
            node.get_logger().info(f'routine candidate rejected: {verdict.reason}')
            return False
        node._accepted += 1
        node._set_phase(ThinkingState.PHASE_UPDATE)
        self._set_objects(self._get_objects().with_routine(
            state['candidate'], goal, verdict.successes / verdict.runs, state['id']))
        node._need = None
        node.get_logger().info(f'A_t updated: {verdict.reason}')
        return True

    def _search_step(self, goal: str, execution: Execution) -> bool:
        search = self._searches[goal]
        agent = search['agent']
        agent.observe(search['last'], execution.success)
        found = agent.found
        if found is None and not agent.exhausted:
            return False
        search['done'] = True
        sequence = found if found is not None else (
            agent.greedy() if self.strategy == 'rl' else search['last'])
        name = f'{self.strategy}_routine'
        routine = open_loop(name, sequence, ORIGIN_SEARCHED, goal)
        self.node._accepted += 1
        self._set_objects(self._get_objects().with_routine(
            routine, goal, 1.0 if found is not None else 0.0, f'{name}@{execution.execution_id}'))
        self.node.get_logger().info(f'{self.strategy} search adopted {sequence} after '
                                    f'{agent.trials} trials ({agent.failures} failed)')
        return True


def declare_routine_parameters(node: Node) -> None:
    def d(text: str, read_only: bool = True, low: int | None = None) -> ParameterDescriptor:
        desc = ParameterDescriptor(description=text, read_only=read_only)
        if low is not None:
            desc.integer_range = [IntegerRange(from_value=low, to_value=1000, step=1)]
        return desc

    node.declare_parameter('initial_routine', '', d(
        'A_0: the reactive routine as JSON of its list form (action names and {loop: [...], '
        "max: n}); '' disables the action-routine branch (no PerformTask server)"))
    node.declare_parameter('routine_strategy', '', d(
        f'how A_t adapts: {", ".join(ROUTINE_STRATEGIES)}; empty: the strategy parameter'))
    node.declare_parameter('routine_min_support', 2, d(
        'executions reaching the goal that must agree before learning proposes a routine',
        low=1))
    node.declare_parameter('routine_verify_runs', 2, d(
        'successful repeated executions a candidate routine needs before it replaces A_t',
        low=1))
    node.declare_parameter('routine_min_efficiency', 0.5, d(
        'a reactive routine whose acting steps are a smaller share of its steps is inefficient'))
    node.declare_parameter('routine_search_budget', 10, d(
        'trials of random action search (Q-learning gets three times as many)', low=1))
    node.declare_parameter('action_timeout', 60.0, d(
        '[s] wall time allowed for one ExecuteActions goal or display reading', read_only=False))
