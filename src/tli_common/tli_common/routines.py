"""Action routines (entries of A_t) and their executions as plain data (no ROS).

A routine is a sequence of steps of three kinds: ACT steps change the world (a button press),
SENSE steps look at it ('wait', 'observe') and DECIDE steps ('judge') compare the latest
reading with the task's goal. Consecutive steps with the same loop index form a loop block that
repeats until its judge sees the task's target (at most loop_max times). A routine without
SENSE or DECIDE steps is open-loop.

Routines are written in scenario/config files as a list whose items are action names or
`{loop: [names...], max: n}`; the kind of a step follows from its name ('judge' decides,
'wait'/'observe' sense, everything else acts). Nothing here knows a device, button or mode.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

ACT = 'act'
SENSE = 'sense'
DECIDE = 'decide'
KINDS = (ACT, SENSE, DECIDE)
SENSE_ACTIONS = ('wait', 'observe')
JUDGE = 'judge'

# DECIDE outcomes
CONTINUE = 'continue'   # in a loop: target not seen, repeat the block
EXIT = 'exit'           # in a loop: target seen, leave the block
PASS = 'pass'           # outside loops: every done label is lit
FAIL = 'fail'           # outside loops: not every done label is lit

ORIGIN_INITIAL = 'initial'
ORIGIN_RECONSTRUCTED = 'reconstructed'
ORIGIN_SEARCHED = 'searched'


class RoutineError(ValueError):
    """A routine specification or execution record that does not make sense."""


def kind_of(action: str) -> str:
    if action == JUDGE:
        return DECIDE
    if action in SENSE_ACTIONS:
        return SENSE
    return ACT


@dataclass(frozen=True)
class Step:
    action: str
    kind: str
    loop: int = -1       # -1: not in a loop
    loop_max: int = 0

    def __post_init__(self) -> None:
        if not self.action or not isinstance(self.action, str):
            raise RoutineError(f'a step needs an action name, got {self.action!r}')
        if self.kind not in KINDS:
            raise RoutineError(f'step {self.action!r}: kind {self.kind!r} is not one of {KINDS}')
        if self.loop >= 0 and self.loop_max < 1:
            raise RoutineError(f'step {self.action!r} in loop {self.loop} needs loop_max >= 1')


@dataclass(frozen=True)
class Routine:
    name: str
    steps: tuple[Step, ...]
    origin: str = ORIGIN_INITIAL
    goal: str = ''

    def __post_init__(self) -> None:
        if not self.steps:
            raise RoutineError(f'routine {self.name!r} has no steps')
        seen: list[int] = []
        for step in self.steps:
            if step.loop >= 0 and (not seen or seen[-1] != step.loop):
                if step.loop in seen:
                    raise RoutineError(f'routine {self.name!r}: loop {step.loop} is split')
                seen.append(step.loop)
        for loop, block in self.loop_blocks():
            if loop >= 0 and not any(s.kind == DECIDE for s in block):
                raise RoutineError(f'routine {self.name!r}: loop {loop} has no judge step, '
                                   'it could never end early')
            if loop >= 0 and len({s.loop_max for s in block}) != 1:
                raise RoutineError(f'routine {self.name!r}: loop {loop} has mixed loop_max')

    @property
    def reactive(self) -> bool:
        return any(s.kind != ACT for s in self.steps)

    @property
    def acting_actions(self) -> tuple[str, ...]:
        return tuple(s.action for s in self.steps if s.kind == ACT)

    def loop_blocks(self) -> list[tuple[int, tuple[Step, ...]]]:
        """Consecutive runs of steps: (loop index or -1, steps)."""
        blocks: list[tuple[int, list[Step]]] = []
        for step in self.steps:
            if blocks and blocks[-1][0] == step.loop and step.loop >= 0:
                blocks[-1][1].append(step)
            else:
                blocks.append((step.loop, [step]))
        return [(loop, tuple(steps)) for loop, steps in blocks]


def parse_routine(name: str, spec: Sequence[Any], origin: str = ORIGIN_INITIAL,
                  goal: str = '') -> Routine:
    """A routine from its list form: names and {loop: [names], max: n} items."""
    if isinstance(spec, (str, bytes)) or not isinstance(spec, Sequence):
        raise RoutineError(f'routine {name!r}: expected a list of steps, '
                           f'got {type(spec).__name__}')
    steps: list[Step] = []
    loops = 0
    for index, item in enumerate(spec):
        if isinstance(item, str):
            steps.append(Step(item, kind_of(item)))
            continue
        if not isinstance(item, dict) or set(item) != {'loop', 'max'}:
            raise RoutineError(f'routine {name!r} step {index}: expected an action name or '
                               f'{{loop: [...], max: n}}, got {item!r}')
        body, most = item['loop'], item['max']
        if (not isinstance(body, list) or not body
                or not all(isinstance(a, str) for a in body)):
            raise RoutineError(f'routine {name!r} step {index}: loop must be a list of names')
        if not isinstance(most, int) or isinstance(most, bool) or most < 1:
            raise RoutineError(f'routine {name!r} step {index}: max must be an integer >= 1')
        steps.extend(Step(a, kind_of(a), loops, most) for a in body)
        loops += 1
    return Routine(name, tuple(steps), origin, goal)


def routine_spec(routine: Routine) -> list[Any]:
    """The list form of a routine (inverse of parse_routine)."""
    spec: list[Any] = []
    for loop, block in routine.loop_blocks():
        if loop < 0:
            spec.extend(s.action for s in block)
        else:
            spec.append({'loop': [s.action for s in block], 'max': block[0].loop_max})
    return spec


def open_loop(name: str, actions: Iterable[str], origin: str, goal: str = '') -> Routine:
    return Routine(name, tuple(Step(a, ACT) for a in actions), origin, goal)


def goal_key(target: str, done_labels: Sequence[str]) -> str:
    """One string naming a task goal (the key of the action relation routine -> goal)."""
    return f'target={target};done={",".join(sorted(done_labels or [target]))}'


@dataclass(frozen=True)
class ExecutedStep:
    action: str
    kind: str
    outcome: str = ''
    success: bool = True
    loop: int = -1
    iteration: int = 0
    attempts: int = 1
    stamp: float = 0.0     # [s] sim time at its end


@dataclass(frozen=True)
class Execution:
    execution_id: str
    routine: str
    steps: tuple[ExecutedStep, ...]
    goal_reached: bool
    in_time: bool
    duration: float = 0.0
    time_limit: float = 0.0
    purpose: str = 'task'
    origin: str = ORIGIN_INITIAL
    goal: str = ''
    target: str = ''
    done_labels: tuple[str, ...] = field(default_factory=tuple)

    @property
    def success(self) -> bool:
        return self.goal_reached and self.in_time

    @property
    def acting_actions(self) -> tuple[str, ...]:
        return tuple(s.action for s in self.steps if s.kind == ACT)

    def loop_counts(self) -> dict[int, int]:
        """Repetitions each loop block ran."""
        counts: dict[int, int] = {}
        for step in self.steps:
            if step.loop >= 0:
                counts[step.loop] = max(counts.get(step.loop, 0), step.iteration + 1)
        return counts


def judge(outcome_lit: Iterable[str], target: str, done_labels: Sequence[str],
          in_loop: bool) -> str:
    """The decision of a judge step on a reading's lit labels."""
    lit = set(outcome_lit)
    if in_loop:
        return EXIT if target in lit else CONTINUE
    return PASS if set(done_labels or [target]) <= lit else FAIL


def lit_labels(outcome: str) -> list[str]:
    """Lit labels of an observe step's outcome (see ExecutedStep.outcome)."""
    if outcome.startswith('invalid'):
        return []
    return [label for label in outcome.split(',') if label]
