"""Evaluate / IdentifyNeed / Verify for action routines, and A_t, R_t^act in O_t (no ROS)."""

import pytest

from tli_common.routines import (ACT, DECIDE, ExecutedStep, Execution, open_loop,
                                 parse_routine, SENSE)
from tli_thinking.objects import LearningObjectSet
from tli_thinking.reasoning import COMPONENT_ACTIONS
from tli_thinking.routine_reasoning import (evaluate_routine, identify_routine_need,
                                            routine_verdict, weigh_failed_routine)

REACTIVE = parse_routine('a0', ['press:x', {'loop': ['press:y', 'observe', 'judge'], 'max': 5},
                                'press:z'])
SHORT = open_loop('a0_open_loop', ['press:x', 'press:y', 'press:z'], 'reconstructed', 'g')


def execution(routine, kinds, reached=True, in_time=True, name='e'):
    steps = tuple(ExecutedStep(f'step{i}', k) for i, k in enumerate(kinds))
    return Execution(name, routine.name, steps, reached, in_time, duration=1.0, time_limit=2.0)


def test_a_reactive_routine_that_mostly_looks_is_a_need_on_a_t():
    runs = [execution(REACTIVE, [ACT, ACT, SENSE, DECIDE, ACT, SENSE, DECIDE, ACT])] * 2
    evaluation = evaluate_routine(REACTIVE, runs)
    assert evaluation.executions == evaluation.reaching == evaluation.in_time == 2
    assert evaluation.efficiency == 0.5 and evaluation.mean_length == 8
    assert identify_routine_need(REACTIVE, evaluation, 0.5) is None     # efficient enough
    need = identify_routine_need(REACTIVE, evaluation, 0.6)
    assert need.component == COMPONENT_ACTIONS and need.kind == 'inefficient_routine'
    # too slow is a need even when efficient
    late = [execution(REACTIVE, [ACT, ACT, SENSE, DECIDE, ACT], in_time=False)]
    need = identify_routine_need(REACTIVE, evaluate_routine(REACTIVE, late), 0.5)
    assert need is not None and 'missed the time limit' in need.description


def test_no_need_without_a_reached_goal_or_for_an_open_loop_routine():
    failed = [execution(REACTIVE, [ACT, SENSE, DECIDE], reached=False)]
    assert identify_routine_need(REACTIVE, evaluate_routine(REACTIVE, failed), 0.9) is None
    runs = [execution(SHORT, [ACT, ACT, ACT], in_time=False)]
    assert identify_routine_need(SHORT, evaluate_routine(SHORT, runs), 0.9) is None
    assert evaluate_routine(REACTIVE, runs).executions == 0    # other routines' runs ignored


def test_verdict_waits_for_every_run_and_rejects_on_any_failure():
    ok = execution(SHORT, [ACT] * 3)
    assert routine_verdict(SHORT, 8.0, [ok], 2).accepted is None
    accepted = routine_verdict(SHORT, 8.0, [ok, ok], 2)
    assert accepted.accepted and accepted.successes == 2
    assert all(passed for _, _, _, passed in accepted.criteria)
    late = execution(SHORT, [ACT] * 3, in_time=False)
    rejected = routine_verdict(SHORT, 8.0, [ok, late], 2)
    assert rejected.accepted is False and 'over the' in rejected.reason
    missed = execution(SHORT, [ACT] * 3, reached=False)
    assert routine_verdict(SHORT, 8.0, [missed], 2).accepted is False
    assert routine_verdict(SHORT, 3.0, [ok, ok], 2).accepted is False   # not shorter


def runs_of(routine, successes, failures):
    """`successes` executions in time, then `failures` that reached the goal too late."""
    return ([execution(routine, [ACT] * 3) for _ in range(successes)]
            + [execution(routine, [ACT] * 3, in_time=False) for _ in range(failures)])


def test_a_failed_routine_stays_only_while_its_record_beats_the_fallback():
    never_in_time = runs_of(REACTIVE, 0, 5)
    # 6 of 9 against 0 of 5: Fisher one-sided p = C(9,6) / C(14,6) = 84 / 3003
    kept = weigh_failed_routine(runs_of(SHORT, 6, 3), never_in_time, 0.95)
    assert kept.keep and (kept.successes, kept.runs) == (6, 9)
    assert (kept.fallback_successes, kept.fallback_runs) == (0, 5)
    assert kept.p_value == pytest.approx(84 / 3003) and 'kept' in kept.reason
    # the first failure after two verification runs: 2 of 3 against 0 of 2 is no evidence
    early = weigh_failed_routine(runs_of(SHORT, 2, 1), runs_of(REACTIVE, 0, 2), 0.95)
    assert not early.keep and early.p_value == pytest.approx(3 / 10)
    # a fallback that does the job: any failure of the faster routine loses
    assert not weigh_failed_routine(runs_of(SHORT, 8, 1), runs_of(REACTIVE, 5, 0), 0.95).keep
    # nothing to weigh against, or confidence 1 (the strict rule): dropped
    alone = weigh_failed_routine(runs_of(SHORT, 9, 1), [], 0.95)
    assert not alone.keep and 'no record of the fallback' in alone.reason
    assert not weigh_failed_routine(runs_of(SHORT, 9, 1), runs_of(REACTIVE, 0, 10), 1.0).keep
    assert weigh_failed_routine(runs_of(SHORT, 9, 1), runs_of(REACTIVE, 0, 10), 0.99).keep
    with pytest.raises(ValueError, match='confidence'):
        weigh_failed_routine(runs_of(SHORT, 1, 1), never_in_time, 1.5)


def test_a_t_and_the_action_relation_change_together_and_fall_back():
    objects = LearningObjectSet().with_initial_routine(REACTIVE)
    assert objects.revision == 0 and objects.routine_for('g') == REACTIVE
    adopted = objects.with_routine(SHORT, 'g', 1.0, 'c1')
    assert adopted.revision == 1 and adopted.last_candidate_id == 'c1'
    assert adopted.routine_for('g') == SHORT and adopted.routine_for('other') == REACTIVE
    assert [(a.routine, a.goal) for a in adopted.action_relations] == [(SHORT.name, 'g')]
    back = adopted.without_routine_for('g')
    assert back.revision == 2 and back.routine_for('g') == REACTIVE
    assert back.action_relations == () and back.routines == (REACTIVE,)
