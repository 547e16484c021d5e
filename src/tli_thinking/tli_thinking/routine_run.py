"""The routine interpreter (no ROS): which step comes next, and what the outcomes mean.

A RoutineRun is a pure state machine over one Routine. The caller executes the step that
`next_step()` returns and reports its outcome with `record()`; judge (DECIDE) steps are not
executed by the caller but evaluated here with `decide()` on the latest observe reading. The
run knows nothing about devices: actions are opaque names and readings are lit display labels.

Semantics:

* a loop block repeats until one of its judges says EXIT, at most loop_max times; a block that
  ends its loop_max-th repetition without EXIT ends the run failed (reason 'loop limit');
* a judge outside loops that says FAIL ends the run failed; the last judge outside loops
  decides `goal_reached`;
* an ACT step recorded with success False ends the run failed; a failed SENSE step counts as a
  reading with nothing lit;
* a routine without judges outside loops (e.g. an open-loop one) does not know whether the goal
  was reached: `goal_reached` stays None until the caller reports its own final reading with
  `set_final_reading()`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from tli_common.routines import (ACT, DECIDE, EXIT, ExecutedStep, Execution, FAIL,
                                 goal_key, judge, lit_labels, PASS, Routine, RoutineError, Step)

OBSERVE = 'observe'     # the SENSE action whose outcome is a reading (see ExecutedStep.outcome)

REASON_LOOP_LIMIT = 'loop limit'


def _check_observations(routine: Routine) -> None:
    """Every judge needs an observe step before it (earlier in the routine or its block)."""
    seen = False
    for step in routine.steps:
        if step.action == OBSERVE:
            seen = True
        elif step.kind == DECIDE and not seen:
            raise RoutineError(f'routine {routine.name!r}: judge step in '
                               f'{"loop " + str(step.loop) if step.loop >= 0 else "the main line"}'
                               ' has no observation before it')


class RoutineRun:
    """One execution of a routine towards a target (see the module docstring)."""

    def __init__(self, routine: Routine, target: str, done_labels: Sequence[str] = ()) -> None:
        if not target:
            raise RoutineError('a routine run needs a target label')
        _check_observations(routine)
        self.routine = routine
        self.target = target
        self.done_labels = tuple(done_labels)
        self._blocks = routine.loop_blocks()
        self._block = 0          # index into _blocks
        self._index = 0          # index into the current block's steps
        self._iteration = 0      # repetition of the current loop block (0-based)
        self._executed: list[ExecutedStep] = []
        self._reading: list[str] | None = None
        self._finished = False
        self._failed = False
        self._reason = ''
        self._judged: bool | None = None       # last judge outside loops passed?
        self._final: bool | None = None        # caller's own final check
        self._judges_outside = any(s.kind == DECIDE and s.loop < 0 for s in routine.steps)

    # -- state ---------------------------------------------------------------------------------

    @property
    def finished(self) -> bool:
        return self._finished

    @property
    def failed(self) -> bool:
        return self._failed

    @property
    def reason(self) -> str:
        return self._reason

    @property
    def executed(self) -> tuple[ExecutedStep, ...]:
        return tuple(self._executed)

    @property
    def reading(self) -> list[str] | None:
        """Lit labels of the latest observe step (None before the first)."""
        return None if self._reading is None else list(self._reading)

    @property
    def goal_reached(self) -> bool | None:
        """True/False once known; None while unknown (no judge outside loops, no final reading).

        A caller's final reading (set_final_reading) takes precedence over the routine's judges.
        A run that failed before any final judge or reading did not reach the goal.
        """
        if self._final is not None:
            return self._final
        if self._failed:
            return False
        if self._judges_outside:
            return self._judged if self._finished else None
        return None

    # -- stepping ------------------------------------------------------------------------------

    def next_step(self) -> Step | None:
        """The step to execute (or decide) next; None when the run is finished."""
        if self._finished:
            return None
        return self._blocks[self._block][1][self._index]

    def record(self, outcome: str = '', success: bool = True, attempts: int = 1,
               stamp: float = 0.0) -> ExecutedStep:
        """Record the outcome of the step next_step() returned and move on.

        For a judge step the outcome is ignored: the decision is evaluated as by decide().
        """
        step = self._current()
        if step.kind == DECIDE:
            return self._decide(step, stamp)
        done = self._append(step, outcome, success, attempts, stamp)
        if step.action == OBSERVE:
            self._reading = lit_labels(outcome) if success else []
        if step.kind == ACT and not success:
            self._end(failed=True, reason=f'{step.action} failed')
            return done
        self._advance()
        return done

    def decide(self, stamp: float = 0.0) -> str:
        """Evaluate the current judge step on the latest reading, record it; the decision."""
        step = self._current()
        if step.kind != DECIDE:
            raise RoutineError(f'decide() on {step.kind} step {step.action!r}: use record()')
        return self._decide(step, stamp).outcome

    def abort(self, reason: str) -> None:
        """End the run failed from outside (a timeout, a lost connection)."""
        if not self._finished:
            self._end(failed=True, reason=reason or 'aborted')

    def set_final_reading(self, lit: Iterable[str]) -> bool:
        """The caller's own final check of the display after the run; returns goal_reached."""
        if not self._finished:
            raise RoutineError('set_final_reading() before the run finished')
        verdict = judge(lit, self.target, self.done_labels, in_loop=False)
        self._final = verdict == PASS
        if not self._final and not self._failed:
            self._failed = True
            self._reason = 'final check failed'
        return self._final

    def to_execution(self, execution_id: str, duration: float = 0.0, time_limit: float = 0.0,
                     in_time: bool = True, purpose: str = 'task', origin: str | None = None,
                     goal: str | None = None) -> Execution:
        """The record of this run; origin and goal default to the routine's (or the task's)."""
        if origin is None:
            origin = self.routine.origin
        if goal is None:
            goal = self.routine.goal or goal_key(self.target, self.done_labels)
        return Execution(execution_id=execution_id, routine=self.routine.name,
                         steps=self.executed, goal_reached=bool(self.goal_reached),
                         in_time=in_time, duration=duration, time_limit=time_limit,
                         purpose=purpose, origin=origin, goal=goal, target=self.target,
                         done_labels=self.done_labels)

    # -- internals -----------------------------------------------------------------------------

    def _current(self) -> Step:
        step = self.next_step()
        if step is None:
            raise RoutineError(f'routine {self.routine.name!r}: the run is finished '
                               f'({self._reason or "done"})')
        return step

    def _append(self, step: Step, outcome: str, success: bool, attempts: int,
                stamp: float) -> ExecutedStep:
        done = ExecutedStep(action=step.action, kind=step.kind, outcome=outcome, success=success,
                            loop=step.loop, iteration=self._iteration if step.loop >= 0 else 0,
                            attempts=attempts, stamp=stamp)
        self._executed.append(done)
        return done

    def _decide(self, step: Step, stamp: float) -> ExecutedStep:
        if self._reading is None:
            raise RoutineError(f'routine {self.routine.name!r}: judge with no observation '
                               'before it')
        in_loop = step.loop >= 0
        decision = judge(self._reading, self.target, self.done_labels, in_loop)
        done = self._append(step, decision, True, 1, stamp)
        if decision == EXIT:
            self._next_block()
        elif decision == FAIL:
            self._judged = False
            self._end(failed=True, reason='judge failed')
        else:
            if decision == PASS:
                self._judged = True
            self._advance()
        return done

    def _advance(self) -> None:
        loop, block = self._blocks[self._block]
        self._index += 1
        if self._index < len(block):
            return
        if loop < 0:
            self._next_block()
            return
        # the end of a loop block without EXIT
        if self._iteration + 1 >= block[0].loop_max:
            self._end(failed=True, reason=REASON_LOOP_LIMIT)
            return
        self._iteration += 1
        self._index = 0

    def _next_block(self) -> None:
        self._block += 1
        self._index = 0
        self._iteration = 0
        if self._block >= len(self._blocks):
            self._end(failed=False, reason='')

    def _end(self, failed: bool, reason: str) -> None:
        self._finished = True
        self._failed = failed
        self._reason = reason
