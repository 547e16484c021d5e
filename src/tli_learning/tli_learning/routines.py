"""Routine reconstruction from execution history (no ROS): a shorter candidate routine.

The learning side analyses the recorded executions of a reactive routine that reached the goal
and asks whether its observations ever mattered. If every such execution pressed the same
actions in the same order (its loops always ran the same number of times, so every judge
decided the same way at the same place), the observations changed nothing and the action
sequence alone is a candidate: an open-loop routine without the SENSE and DECIDE steps. The
candidate is only proposed, never trusted: the caller verifies it by executing it.

An execution that reached the goal too slowly still counts as reaching: it shows which actions
reach the goal. A failed execution that pressed exactly the candidate's actions contradicts
the candidate (the same actions did not always work, so the observations must have mattered).
Nothing here knows a device: actions are opaque names.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

from tli_common.routines import DECIDE, Execution, open_loop, ORIGIN_RECONSTRUCTED, Routine


@dataclass(frozen=True)
class Proposal:
    candidate: Routine | None     # None: nothing to propose (see reason)
    support: int                  # executions of the routine that reached the goal
    contradicting: int            # failed executions with the candidate's action sequence
    findings: tuple[str, ...]     # what the history shows, one sentence each
    reason: str                   # why there is (no) candidate


def _times(n: int) -> str:
    return f'{n} execution' + ('' if n == 1 else 's')


def _decisions(execution: Execution) -> dict[tuple[int, int, int], str]:
    """Judge decisions by position (loop index or -1, iteration, ordinal in that place)."""
    ordinal: Counter[tuple[int, int]] = Counter()
    out: dict[tuple[int, int, int], str] = {}
    for step in execution.steps:
        if step.kind != DECIDE:
            continue
        place = (step.loop, step.iteration if step.loop >= 0 else 0)
        out[place + (ordinal[place],)] = step.outcome
        ordinal[place] += 1
    return out


def _position_name(position: tuple[int, int, int], several: bool) -> str:
    loop, iteration, ordinal = position
    judge = f'judge {ordinal + 1}' if several else 'judge'
    if loop < 0:
        return f'{judge} outside loops' if several else 'judge outside loops'
    return f'{judge} in loop {loop}, repetition {iteration + 1}'


def reconstruct(current: Routine, executions: Sequence[Execution], min_support: int = 2,
                name: str = '') -> Proposal:
    """Propose an open-loop routine from the executions of `current` (see the module docstring).

    Only executions of `current` (Execution.routine == current.name) are used; they must share
    one goal (ValueError otherwise). The candidate is named `name` or '<current>_open_loop'.
    """
    if min_support < 1:
        raise ValueError(f'min_support must be >= 1, got {min_support}')
    own = [e for e in executions if e.routine == current.name]
    goals = sorted({e.goal for e in own})
    if len(goals) > 1:
        raise ValueError(f'executions of {current.name!r} have mixed goals: {goals}')
    goal = goals[0] if goals and goals[0] else current.goal
    reaching = [e for e in own if e.goal_reached]
    failed = [e for e in own if not e.goal_reached]
    findings: list[str] = []
    n = len(reaching)
    slow = sum(1 for e in reaching if not e.in_time)
    findings.append(f'{_times(len(own))} of {current.name!r}: {n} reached the goal '
                    f'({slow} too slowly), {len(failed)} did not')

    # loop repetitions over the executions reaching the goal
    loops = sorted({step.loop for step in current.steps if step.loop >= 0})
    varying: dict[int, list[int]] = {}
    for loop in loops:
        counts = Counter(e.loop_counts().get(loop, 0) for e in reaching)
        for count, times in sorted(counts.items()):
            findings.append(f'loop {loop}: {count} repetitions in {times}/{n} executions')
        if len(counts) > 1:
            varying[loop] = sorted(counts)

    # judge decisions by position over the executions reaching the goal
    by_position: dict[tuple[int, int, int], Counter[str]] = defaultdict(Counter)
    for execution in reaching:
        for position, decision in _decisions(execution).items():
            by_position[position][decision] += 1
    judges_per_place = Counter(s.loop for s in current.steps if s.kind == DECIDE)
    changed = []
    for position in sorted(by_position, key=lambda p: (p[0] < 0, p)):
        decisions = by_position[position]
        label = _position_name(position, judges_per_place[position[0]] > 1)
        if len(decisions) == 1:
            (decision, times), = decisions.items()
            findings.append(f'{label}: always {decision} ({_times(times)})')
        else:
            split = ', '.join(f'{d} in {_times(t)}' for d, t in sorted(decisions.items()))
            findings.append(f'{label}: {split}')
            changed.append(label)
    if by_position:
        findings.append('observations never changed a decision' if not changed else
                        'observations changed decisions at: ' + '; '.join(changed))

    def no(reason: str, contradicting: int = 0) -> Proposal:
        return Proposal(None, n, contradicting, tuple(findings), reason)

    if not current.reactive:
        return no(f'{current.name!r} is already open-loop: there are no observations to drop '
                  'and nothing shorter to propose')
    if n < min_support:
        return no(f'needs {min_support} executions reaching the goal, has {n}')
    sequences = Counter(e.acting_actions for e in reaching)
    if len(sequences) > 1:
        if varying:
            detail = '; '.join(f'loop {loop} ran {", ".join(map(str, counts))} times'
                               for loop, counts in varying.items())
            return no(f'the action sequences differ: {detail}, so the observations inform '
                      'the decisions')
        return no(f'the executions reaching the goal pressed {len(sequences)} different '
                  'action sequences')
    (sequence, _), = sequences.items()
    if not sequence:
        return no('the executions reaching the goal executed no actions')
    contradicting = sum(1 for e in failed if e.acting_actions == sequence)
    if contradicting:
        return no(f'the same actions also failed in {_times(contradicting)}: the observations '
                  'must have mattered', contradicting)
    candidate = open_loop(name or f'{current.name}_open_loop', sequence, ORIGIN_RECONSTRUCTED,
                          goal)
    return Proposal(candidate, n, 0, tuple(findings),
                    f'all {_times(n)} reaching the goal executed the same {len(sequence)} '
                    f'actions; the {len(current.steps) - len(current.acting_actions)} observation '
                    'and decision steps of the routine never changed them')
