"""Thinking about action routines (no ROS): Evaluate, IdentifyNeed and Verify for A_t.

Evaluate: how efficient the routine serving a goal is, from its executions (acting steps per
executed step, executions within the time limit). IdentifyNeed: a reactive routine that reaches
the goal but spends most of its steps sensing and deciding, or misses the time limit, is a need
on A_t. Verify: a candidate routine replaces A_t only after a run of successful repeated
executions; any failure rejects it (kept, with the evidence it failed on). Monitor: when an
adopted routine fails a task, its whole record is weighed against the fallback's
(`weigh_failed_routine`): it stays only while the evidence says it does the job better.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from scipy import stats

from tli_common.routines import ACT, Execution, Routine

from tli_thinking.reasoning import COMPONENT_ACTIONS, Need


@dataclass(frozen=True)
class RoutineEvaluation:
    executions: int           # of this routine for this goal
    reaching: int             # that reached the goal
    in_time: int              # that reached it within the time limit
    efficiency: float         # acting steps / executed steps, mean over the executions
    mean_length: float        # executed steps per execution


def evaluate_routine(routine: Routine, executions: Sequence[Execution]) -> RoutineEvaluation:
    own = [e for e in executions if e.routine == routine.name]
    if not own:
        return RoutineEvaluation(0, 0, 0, float('nan'), float('nan'))
    efficiency = [sum(s.kind == ACT for s in e.steps) / max(1, len(e.steps)) for e in own]
    return RoutineEvaluation(
        executions=len(own), reaching=sum(e.goal_reached for e in own),
        in_time=sum(e.success for e in own),
        efficiency=sum(efficiency) / len(own),
        mean_length=sum(len(e.steps) for e in own) / len(own))


def identify_routine_need(routine: Routine, evaluation: RoutineEvaluation,
                          min_efficiency: float) -> Need | None:
    """A need on A_t when the goal is reached, but inefficiently or too slowly."""
    if not routine.reactive or evaluation.reaching == 0:
        return None
    late = evaluation.reaching - evaluation.in_time
    if evaluation.efficiency >= min_efficiency and late == 0:
        return None
    reasons = []
    if evaluation.efficiency < min_efficiency:
        reasons.append(f'only {evaluation.efficiency:.0%} of its {evaluation.mean_length:.1f} '
                       f'steps act on the world')
    if late:
        reasons.append(f'{late} of {evaluation.reaching} executions reaching the goal missed '
                       'the time limit')
    return Need(COMPONENT_ACTIONS, 'inefficient_routine',
                f'routine {routine.name!r} reaches its goal, but ' + ' and '.join(reasons),
                score=float(evaluation.efficiency), threshold=float(min_efficiency))


@dataclass(frozen=True)
class RoutineVerdict:
    accepted: bool | None      # None: more verification runs needed
    runs: int
    successes: int
    reason: str
    criteria: tuple[tuple[str, float, float, bool], ...] = ()   # (name, value, threshold, passed)


def routine_verdict(candidate: Routine, current_length: float, runs: Sequence[Execution],
                    required_runs: int) -> RoutineVerdict:
    """Verdict on a candidate after its verification executions so far."""
    successes = sum(e.success for e in runs)
    failures = len(runs) - successes
    lengths = [len(e.steps) for e in runs]
    mean_length = sum(lengths) / len(lengths) if lengths else float('nan')
    criteria = (
        ('verification_runs', float(len(runs)), float(required_runs), len(runs) >= required_runs),
        ('failed_runs', float(failures), 0.0, failures == 0),
        ('success_rate', successes / len(runs) if runs else 0.0, 1.0,
         bool(runs) and failures == 0),
        ('length', mean_length, float(current_length),
         bool(lengths) and mean_length < current_length),
    )
    if failures:
        failed = next(e for e in runs if not e.success)
        why = 'goal not reached' if not failed.goal_reached else (
            f'{failed.duration:.2f} s over the {failed.time_limit:.2f} s limit')
        return RoutineVerdict(False, len(runs), successes,
                              f'verification run {len(runs)} of {candidate.name!r} failed: {why}',
                              criteria)
    if len(runs) < required_runs:
        return RoutineVerdict(None, len(runs), successes,
                              f'{len(runs)} of {required_runs} verification runs succeeded',
                              criteria)
    if not mean_length < current_length:
        return RoutineVerdict(False, len(runs), successes,
                              f'{candidate.name!r} is not shorter ({mean_length:.1f} steps vs '
                              f'{current_length:.1f})', criteria)
    return RoutineVerdict(True, len(runs), successes,
                          f'{candidate.name!r} reached the goal in time in all {len(runs)} '
                          f'verification runs with {mean_length:.1f} steps instead of '
                          f'{current_length:.1f}', criteria)


@dataclass(frozen=True)
class RecordComparison:
    """An adopted routine that failed a task, weighed against the routine it would fall back
    to; successes are executions that reached the goal in time."""

    keep: bool
    successes: int
    runs: int
    fallback_successes: int
    fallback_runs: int
    p_value: float            # one-sided: the adopted routine does no better than the fallback
    reason: str


def weigh_failed_routine(record: Sequence[Execution], fallback: Sequence[Execution],
                         confidence: float) -> RecordComparison:
    """Keep an adopted routine after a failed task only when its record (every execution of it
    for the goal: verification runs, earlier candidates of the same sequence, tasks, the
    failure) succeeds more often than the fallback's record by a one-sided Fisher exact test at
    1 - `confidence`. Without a fallback record, or at `confidence` 1, it is dropped."""
    if not 0.0 <= confidence <= 1.0:
        raise ValueError(f'confidence must lie in [0, 1], got {confidence}')
    s, n = sum(e.success for e in record), len(record)
    fs, fn = sum(e.success for e in fallback), len(fallback)
    if n == 0 or fn == 0:
        p = 1.0
    else:
        p = float(stats.fisher_exact([[s, n - s], [fs, fn - fs]], alternative='greater').pvalue)
    keep = n > 0 and fn > 0 and p <= 1.0 - confidence
    verdict = ('kept: it does the job more often than the fallback' if keep else
               'dropped: no evidence that it does better than the fallback' if fn else
               'dropped: no record of the fallback to weigh it against')
    return RecordComparison(keep, s, n, fs, fn, p,
                            f'{s} of {n} executions in time against {fs} of {fn} of the '
                            f'fallback (Fisher p = {p:.3g}, level {1.0 - confidence:.3g}); '
                            + verdict)
