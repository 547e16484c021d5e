"""Routine reconstruction from execution history (no ROS)."""

import pytest

from tli_common.routines import (ACT, CONTINUE, DECIDE, EXIT, ExecutedStep, Execution, FAIL,
                                 goal_key, judge, open_loop, ORIGIN_RECONSTRUCTED,
                                 parse_routine, PASS, SENSE)
from tli_learning.routines import reconstruct

NAMES = ('press:power', 'press:program', 'press:start')


def reactive(names=NAMES, name='A_0', most=8):
    power, program, start = names
    return parse_routine(name, [power, {'loop': [program, 'wait', 'observe', 'judge'],
                                        'max': most}, start, 'wait', 'observe', 'judge'])


def simulate(routine, modes, default, target, execution_id='e', names=NAMES, in_time=True,
             start_works=True):
    """Run the reactive routine on a machine: power lights `default`, program the next mode.

    start_works=False: the machine drops its display when started (the final judge fails).
    """
    power, program, start = names
    on, mode, started = False, default, False
    steps = []
    blocks = routine.loop_blocks()
    reached = False
    for loop, block in blocks:
        iteration = 0
        while True:
            leave = False
            for step in block:
                outcome = ''
                if step.kind == ACT:
                    if step.action == power:
                        on, mode = True, default
                    elif step.action == program and on:
                        mode = modes[(modes.index(mode) + 1) % len(modes)]
                    elif step.action == start:
                        started = True
                    outcome = 'pressed'
                elif step.kind == SENSE and step.action == 'observe':
                    lit = [mode] if on and (start_works or not started) else []
                    outcome = ','.join(lit)
                elif step.kind == DECIDE:
                    outcome = judge(lit, target, [target], loop >= 0)
                    reached = outcome == PASS
                steps.append(ExecutedStep(step.action, step.kind, outcome, loop=loop,
                                          iteration=iteration if loop >= 0 else 0))
                if outcome == EXIT:
                    leave = True
                    break
                if outcome == FAIL:
                    return finish(routine, steps, False, execution_id, target, in_time)
            if loop < 0 or leave:
                break
            iteration += 1
            if iteration >= block[0].loop_max:
                return finish(routine, steps, False, execution_id, target, in_time)
    return finish(routine, steps, reached, execution_id, target, in_time)


def finish(routine, steps, reached, execution_id, target, in_time):
    return Execution(execution_id, routine.name, tuple(steps), reached, in_time,
                     goal=goal_key(target, [target]), target=target, done_labels=(target,))


MODES = ['m0', 'm1', 'm2', 'm3', 'm4']


def test_simulator_gives_the_thirteen_steps_of_the_reactive_routine():
    execution = simulate(reactive(), MODES, 'm0', 'm2')
    assert len(execution.steps) == 13 and execution.goal_reached
    assert execution.loop_counts() == {0: 2}


def test_constant_loop_counts_give_an_open_loop_candidate():
    routine = reactive()
    history = [simulate(routine, MODES, 'm0', 'm2', f'e{i}', in_time=i != 1) for i in range(3)]
    proposal = reconstruct(routine, history)
    candidate = proposal.candidate
    assert candidate is not None, proposal.reason
    assert candidate.acting_actions == ('press:power', 'press:program', 'press:program',
                                        'press:start')
    assert len(candidate.steps) == 4 and not candidate.reactive
    assert candidate.origin == ORIGIN_RECONSTRUCTED and candidate.name == 'A_0_open_loop'
    assert candidate.goal == goal_key('m2', ['m2'])
    assert proposal.support == 3 and proposal.contradicting == 0     # the slow one counts
    assert 'loop 0: 2 repetitions in 3/3 executions' in proposal.findings
    assert 'judge in loop 0, repetition 1: always continue (3 executions)' in proposal.findings
    assert 'judge in loop 0, repetition 2: always exit (3 executions)' in proposal.findings
    assert 'judge outside loops: always pass (3 executions)' in proposal.findings
    assert 'observations never changed a decision' in proposal.findings
    named = reconstruct(routine, history, name='A_1')
    assert named.candidate == open_loop('A_1', candidate.acting_actions, ORIGIN_RECONSTRUCTED,
                                        candidate.goal)


def test_other_mode_order_gives_a_three_step_candidate():
    routine = reactive()
    modes = ['m0', 'm2', 'm1', 'm3', 'm4']      # the target is one press away
    history = [simulate(routine, modes, 'm0', 'm2', f'e{i}') for i in range(2)]
    proposal = reconstruct(routine, history)
    assert proposal.candidate.acting_actions == ('press:power', 'press:program', 'press:start')
    assert 'loop 0: 1 repetitions in 2/2 executions' in proposal.findings


def test_varying_default_mode_gives_no_candidate():
    routine = reactive()
    history = [simulate(routine, MODES, default, 'm3', f'e{i}')
               for i, default in enumerate(['m0', 'm1', 'm0', 'm2'])]
    proposal = reconstruct(routine, history)
    assert proposal.candidate is None and proposal.support == 4
    assert 'loop 0' in proposal.reason and '1, 2, 3' in proposal.reason
    assert 'observations inform' in proposal.reason
    assert 'loop 0: 3 repetitions in 2/4 executions' in proposal.findings
    assert 'loop 0: 2 repetitions in 1/4 executions' in proposal.findings
    assert 'loop 0: 1 repetitions in 1/4 executions' in proposal.findings
    assert 'judge in loop 0, repetition 1: continue in 3 executions, exit in 1 execution' \
        in proposal.findings
    assert any(f.startswith('observations changed decisions at') for f in proposal.findings)


def test_failed_execution_with_the_same_actions_blocks_the_candidate():
    routine = reactive()
    history = [simulate(routine, MODES, 'm0', 'm2', f'e{i}') for i in range(3)]
    broken = simulate(routine, MODES, 'm0', 'm2', 'bad', start_works=False)
    assert not broken.goal_reached and broken.acting_actions == history[0].acting_actions
    proposal = reconstruct(routine, history + [broken])
    assert proposal.candidate is None
    assert proposal.contradicting == 1 and proposal.support == 3
    assert 'also failed' in proposal.reason


def test_failed_execution_with_other_actions_does_not_block():
    routine = reactive(most=2)
    history = [simulate(routine, MODES, 'm0', 'm2', f'e{i}') for i in range(2)]
    limit = simulate(routine, MODES, 'm4', 'm2', 'limit')     # loop limit: other actions
    assert not limit.goal_reached
    proposal = reconstruct(routine, history + [limit])
    assert proposal.candidate is not None and proposal.contradicting == 0


def test_min_support_is_respected():
    routine = reactive()
    history = [simulate(routine, MODES, 'm0', 'm2', f'e{i}') for i in range(2)]
    proposal = reconstruct(routine, history, min_support=3)
    assert proposal.candidate is None
    assert proposal.reason == 'needs 3 executions reaching the goal, has 2'
    assert reconstruct(routine, history[:1], min_support=1).candidate is not None
    assert reconstruct(routine, [], min_support=1).candidate is None


def test_executions_of_other_routines_are_ignored():
    routine = reactive()
    other = reactive(name='B')
    mine = [simulate(routine, MODES, 'm0', 'm2', f'e{i}') for i in range(2)]
    theirs = [simulate(other, MODES, d, 'm2', f'o{i}') for i, d in enumerate(['m1', 'm0'])]
    theirs.append(simulate(other, MODES, 'm0', 'm3', 'other-goal'))     # no mixed-goal error
    proposal = reconstruct(routine, mine + theirs)
    assert proposal.candidate is not None and proposal.support == 2


def test_mixed_goals_are_an_error():
    routine = reactive()
    history = [simulate(routine, MODES, 'm0', 'm2', 'a'), simulate(routine, MODES, 'm0', 'm3')]
    with pytest.raises(ValueError):
        reconstruct(routine, history)


def test_open_loop_routine_gives_no_candidate():
    routine = open_loop('A_1', NAMES, ORIGIN_RECONSTRUCTED)
    steps = tuple(ExecutedStep(a, ACT, 'pressed') for a in NAMES)
    history = [Execution(f'e{i}', 'A_1', steps, True, True) for i in range(3)]
    proposal = reconstruct(routine, history)
    assert proposal.candidate is None and 'already open-loop' in proposal.reason
    assert proposal.support == 3


def test_action_names_are_opaque():
    names = ('press:a', 'press:b', 'press:c')
    routine = reactive(names)
    history = [simulate(routine, MODES, 'm1', 'm4', f'e{i}', names=names) for i in range(2)]
    proposal = reconstruct(routine, history)
    assert proposal.candidate.acting_actions == ('press:a',) + ('press:b',) * 3 + ('press:c',)
    varying = [simulate(routine, MODES, d, 'm4', d, names=names) for d in ['m1', 'm3']]
    assert reconstruct(routine, varying).candidate is None
    assert [s.outcome for s in history[0].steps if s.kind == DECIDE] == [CONTINUE] * 2 + \
        [EXIT, PASS]
