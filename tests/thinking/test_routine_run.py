"""The routine interpreter (no ROS): loop semantics, failures, open-loop routines."""

import pytest

from tli_common.routines import (ACT, CONTINUE, DECIDE, EXIT, FAIL, goal_key, open_loop,
                                 ORIGIN_SEARCHED, parse_routine, PASS, RoutineError, SENSE)
from tli_thinking.routine_run import REASON_LOOP_LIMIT, RoutineRun

SPEC = ['press:power', {'loop': ['press:program', 'wait', 'observe', 'judge'], 'max': 8},
        'press:start', 'wait', 'observe', 'judge']


class Machine:
    """A display of modes: power lights the default mode, program lights the next one."""

    def __init__(self, modes, default, power='press:power', program='press:program',
                 start='press:start', broken=()):
        self.modes, self.mode, self.on = list(modes), default, False
        self.default, self.names = default, (power, program, start)
        self.broken = set(broken)
        self.presses = []

    def press(self, action):
        self.presses.append(action)
        if action in self.broken:
            return False
        power, program, start = self.names
        if action == power:
            self.on, self.mode = True, self.default
        elif action == program and self.on:
            self.mode = self.modes[(self.modes.index(self.mode) + 1) % len(self.modes)]
        return True

    def lit(self):
        return [self.mode] if self.on else []


def drive(run, machine):
    while (step := run.next_step()) is not None:
        if step.kind == ACT:
            run.record('pressed', success=machine.press(step.action))
        elif step.kind == SENSE:
            run.record(','.join(machine.lit()) if step.action == 'observe' else '')
        else:
            assert step.kind == DECIDE
            run.decide()
    return run


def test_two_program_presses_take_thirteen_steps():
    routine = parse_routine('A_0', SPEC)
    machine = Machine(['m0', 'm1', 'm2', 'm3'], 'm0')
    run = drive(RoutineRun(routine, 'm2', ['m2']), machine)
    assert run.finished and not run.failed and run.reason == ''
    assert run.goal_reached is True
    assert len(run.executed) == 13
    assert machine.presses == ['press:power', 'press:program', 'press:program', 'press:start']
    judges = [(s.loop, s.iteration, s.outcome) for s in run.executed if s.kind == DECIDE]
    assert judges == [(0, 0, CONTINUE), (0, 1, EXIT), (-1, 0, PASS)]
    observed = [s.outcome for s in run.executed if s.action == 'observe']
    assert observed == ['m1', 'm2', 'm2']
    execution = run.to_execution('e1', duration=12.0, time_limit=20.0, in_time=True)
    assert execution.goal_reached and execution.success
    assert execution.routine == 'A_0' and execution.target == 'm2'
    assert execution.goal == goal_key('m2', ['m2'])
    assert execution.loop_counts() == {0: 2}
    assert execution.acting_actions == tuple(machine.presses)


def test_loop_limit_ends_the_run_failed():
    routine = parse_routine('A_0', ['press:power', {'loop': ['press:program', 'observe', 'judge'],
                                                    'max': 3}, 'press:start'])
    machine = Machine(['m0', 'm1', 'm2', 'm3', 'm4'], 'm0')
    run = drive(RoutineRun(routine, 'm4'), machine)
    assert run.finished and run.failed and run.reason == REASON_LOOP_LIMIT
    assert run.goal_reached is False
    assert machine.presses == ['press:power'] + ['press:program'] * 3   # never started
    assert [s.outcome for s in run.executed if s.kind == DECIDE] == [CONTINUE] * 3
    assert not run.to_execution('e').goal_reached


def test_act_failure_ends_the_run_failed():
    routine = parse_routine('A_0', SPEC)
    machine = Machine(['m0', 'm1', 'm2'], 'm0', broken={'press:program'})
    run = drive(RoutineRun(routine, 'm2'), machine)
    assert run.failed and 'press:program' in run.reason
    assert run.goal_reached is False
    assert [s.action for s in run.executed] == ['press:power', 'press:program']
    assert run.executed[-1].success is False
    assert run.next_step() is None
    with pytest.raises(RoutineError):
        run.record('again')


def test_final_judge_fail_ends_the_run_failed():
    routine = parse_routine('A_0', ['press:a', 'observe', 'judge', 'press:b'])
    run = drive(RoutineRun(routine, 'x', ['x', 'y']), Machine(['x', 'y'], 'x', power='press:a'))
    assert run.failed and run.reason == 'judge failed' and run.goal_reached is False
    assert run.executed[-1].outcome == FAIL
    assert [s.action for s in run.executed] == ['press:a', 'observe', 'judge']


def test_open_loop_routine_goes_straight_through():
    routine = open_loop('A_1', ['press:a', 'press:b', 'press:b', 'press:c'], ORIGIN_SEARCHED)
    machine = Machine(['m0', 'm1', 'm2'], 'm0', power='press:a', program='press:b',
                      start='press:c')
    run = drive(RoutineRun(routine, 'm2'), machine)
    assert run.finished and not run.failed
    assert run.goal_reached is None                 # nothing judged: unknown
    assert len(run.executed) == 4 and machine.presses == list(routine.acting_actions)
    assert run.set_final_reading(machine.lit()) is True
    assert run.goal_reached is True
    assert run.to_execution('e', origin=None).origin == ORIGIN_SEARCHED


def test_open_loop_final_reading_can_fail():
    routine = open_loop('A_1', ['press:a', 'press:b'], ORIGIN_SEARCHED)
    run = drive(RoutineRun(routine, 'm2'), Machine(['m0', 'm1', 'm2'], 'm0', power='press:a',
                                                   program='press:b'))
    with pytest.raises(RoutineError):
        RoutineRun(routine, 'm2').set_final_reading(['m2'])   # not finished yet
    assert run.set_final_reading(['m1']) is False
    assert run.failed and run.goal_reached is False


def test_judge_without_observation_is_an_error():
    with pytest.raises(RoutineError):
        RoutineRun(parse_routine('bad', ['press:a', 'wait', 'judge']), 't')
    run = RoutineRun(parse_routine('ok', ['press:a', 'observe', 'judge']), 't')
    with pytest.raises(RoutineError):
        run.decide()                                  # an ACT step is next
    run.record('pressed')
    run.record('t')
    assert run.decide() == PASS and run.goal_reached is True


def test_failed_observation_reads_nothing_lit():
    routine = parse_routine('A', ['press:a', {'loop': ['observe', 'judge'], 'max': 2}])
    run = RoutineRun(routine, 't')
    run.record('pressed')
    run.record('t', success=False)
    assert run.reading == [] and run.decide() == CONTINUE
    run.record('t')
    assert run.decide() == EXIT and run.finished and not run.failed
    assert run.goal_reached is None


def test_record_on_a_judge_decides():
    routine = parse_routine('A', ['press:a', 'observe', 'judge'])
    run = RoutineRun(routine, 't')
    run.record('pressed')
    run.record('t,u')
    assert run.record('ignored').outcome == PASS
