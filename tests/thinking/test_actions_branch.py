"""The actions branch after a failed task of an adopted routine (no ROS): memory's record of
the goal decides whether the routine stays or the goal falls back to the reactive routine."""

import asyncio

import pytest

from tli_common.routines import ACT, ExecutedStep, Execution, open_loop, parse_routine, SENSE
from tli_thinking import loop
from tli_thinking.evidence_preferences import ThinkingMemory

from fake_port import FakePort

GOAL = 'target=quick'
REACTIVE = parse_routine('a0', ['press:x', {'loop': ['press:y', 'observe', 'judge'], 'max': 5},
                                'press:z'])
FAST = open_loop('a0_open_loop', ['press:x', 'press:y', 'press:z'], 'reconstructed', GOAL)


class RecordPort(FakePort):
    """Memory holds a scripted execution history of the goal."""

    def __init__(self, history) -> None:
        super().__init__()
        self.history = list(history)
        self.lines: list[tuple[str, str]] = []

    async def executions(self, routine='', goal=''):
        return [e for e in self.history if (not goal or e.goal == goal)
                and (not routine or e.routine == routine)]

    def log(self, level, text):
        self.lines.append((level, text))


def run(routine, in_time, number, purpose='task', actions=None):
    if routine.reactive:
        steps = (ExecutedStep('press:x', ACT), ExecutedStep('observe', SENSE),
                 ExecutedStep('press:z', ACT))
    else:
        steps = tuple(ExecutedStep(a, ACT) for a in (actions or routine.acting_actions))
    return Execution(f'x{number:03d}', routine.name, steps, True, in_time, 1.0, 2.0, purpose,
                     routine.origin, GOAL)


def history(fallback_in_time, fast_in_time, fast_late):
    """Four reactive tasks, then the fast routine's verification runs and tasks."""
    runs = [run(REACTIVE, fallback_in_time, i) for i in range(4)]
    runs += [run(FAST, True, 4 + i, 'verification' if i < 2 else 'task')
             for i in range(fast_in_time)]
    runs += [run(FAST, False, 100 + i) for i in range(fast_late)]
    return runs


def after_failure(port, confidence=0.95):
    core = loop.ThinkingCore(loop.Config(initial_features=('weak',),
                                         routine_keep_confidence=confidence),
                             port, ThinkingMemory())
    core.replace_objects(core.objects.with_initial_routine(REACTIVE)
                         .with_routine(FAST, GOAL, 1.0, 'c1'))
    failed = port.history[-1]
    asyncio.run(core.after_task(GOAL, FAST, failed))
    return core


def test_a_fast_routine_that_fails_now_and_then_stays_when_the_fallback_is_never_in_time():
    port = RecordPort(history(fallback_in_time=False, fast_in_time=8, fast_late=2))
    core = after_failure(port)
    assert core.objects.routine_for(GOAL) == FAST
    relation = next(a for a in core.objects.action_relations if a.goal == GOAL)
    assert relation.reliability == pytest.approx(8 / 10)
    assert not core.actions.rejected_
    assert any('kept' in text and '8 of 10' in text for _, text in port.lines)


def test_it_falls_back_when_the_record_is_short_or_the_fallback_does_the_job():
    for record in (history(False, 2, 1),      # 2 of 3 against 0 of 4: no evidence yet
                   history(True, 8, 2)):      # the reactive routine is always in time
        port = RecordPort(record)
        core = after_failure(port)
        assert core.objects.routine_for(GOAL) == REACTIVE
        (why, _), = core.actions.rejected_.values()
        assert 'fell back to the reactive routine' in why and 'Fisher p' in why


def test_confidence_one_is_the_strict_rule_and_other_sequences_are_not_its_record():
    port = RecordPort(history(False, 8, 2))
    assert after_failure(port, confidence=1.0).objects.routine_for(GOAL) == REACTIVE
    # executions of another sequence under the same name do not count for this one
    other = [run(FAST, True, 200 + i, actions=['press:z', 'press:x', 'press:y'])
             for i in range(20)]
    port = RecordPort(history(False, 0, 0)[:4] + other + [run(FAST, False, 300)])
    assert after_failure(port).objects.routine_for(GOAL) == REACTIVE
    with pytest.raises(ValueError, match='routine_keep_confidence'):
        loop.Config(routine_keep_confidence=1.5)
