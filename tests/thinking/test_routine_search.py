"""The two search baselines (no ROS): random action sequences and tabular Q-learning."""

import numpy as np
import pytest

from tli_common.routines import parse_routine
from tli_thinking.routine_search import LEAVE, QLearningSearch, RandomActionSearch, REPEAT

NAMES = ('press:power', 'press:program', 'press:start')


def reactive(names=NAMES, most=8):
    power, program, start = names
    return parse_routine('A_0', [power, {'loop': [program, 'wait', 'observe', 'judge'],
                                         'max': most}, start, 'wait', 'observe', 'judge'])


def machine(k, names=NAMES):
    """Success iff the loop's action is repeated exactly k times between the other two."""
    power, program, start = names
    good = (power,) + (program,) * k + (start,)
    return lambda sequence: tuple(sequence) == good


def search(agent, works):
    while not agent.converged and not agent.exhausted:
        sequence = agent.propose()
        agent.observe(sequence, works(sequence))
    return agent


# -- random actions ---------------------------------------------------------------------------

def test_random_search_is_deterministic_per_seed():
    def trials(seed):
        agent = RandomActionSearch(NAMES, np.random.default_rng(seed), budget=5)
        out = []
        while not agent.exhausted:
            out.append(agent.propose())
            agent.observe(out[-1], False)
        return out
    assert trials(3) == trials(3)
    assert trials(3) != trials(4)


def test_random_search_respects_lengths_and_budget():
    agent = RandomActionSearch(['a', 'b', 'c'], np.random.default_rng(0), min_length=2,
                               max_length=4, budget=200)
    lengths = set()
    while not agent.exhausted:
        sequence = agent.propose()
        assert 2 <= len(sequence) <= 4 and set(sequence) <= {'a', 'b', 'c'}
        lengths.add(len(sequence))
        agent.observe(sequence, False)
    assert lengths == {2, 3, 4}
    assert agent.trials == agent.failures == 200 and agent.found is None
    with pytest.raises(RuntimeError):
        agent.propose()


def test_random_search_keeps_the_first_success():
    works = machine(1)
    agent = RandomActionSearch(NAMES, np.random.default_rng(1), min_length=3, max_length=3,
                               budget=500)
    while agent.found is None and not agent.exhausted:
        sequence = agent.propose()
        agent.observe(sequence, works(sequence))
    assert agent.found == ('press:power', 'press:program', 'press:start')
    assert agent.failures == agent.trials - 1
    agent.observe(('press:start',), True)
    assert agent.found == ('press:power', 'press:program', 'press:start')


def test_random_search_checks_its_arguments():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError):
        RandomActionSearch([], rng)
    with pytest.raises(ValueError):
        RandomActionSearch(['a'], rng, min_length=3, max_length=2)


# -- Q-learning --------------------------------------------------------------------------------

@pytest.mark.parametrize('k', [1, 2, 3])
def test_q_learning_converges_to_k_repetitions(k):
    routine = reactive()
    failed = 0
    for seed in range(10):
        agent = search(QLearningSearch(routine, np.random.default_rng(seed)), machine(k))
        assert agent.converged, (k, seed, agent.history)
        expected = ('press:power',) + ('press:program',) * k + ('press:start',)
        assert agent.found == agent.greedy() == expected
        assert len(agent.found) == 1 + k * 1 + 1
        assert agent.repetitions(agent.found) == (k,)
        assert agent.trials <= agent.budget and agent.trials >= agent.confirm_runs
        failed += agent.failures > 0
    assert failed > 0


def test_q_learning_is_deterministic_per_seed():
    def history(seed):
        return search(QLearningSearch(reactive(), np.random.default_rng(seed)),
                      machine(2)).history
    assert history(7) == history(7)
    assert len({tuple(history(seed)) for seed in range(6)}) > 1


def test_q_learning_statistics_over_seeds():
    trials, fractions = [], []
    for seed in range(30):
        agent = search(QLearningSearch(reactive(), np.random.default_rng(seed)), machine(2))
        assert agent.converged
        trials.append(agent.trials)
        fractions.append(agent.failures / agent.trials)
    print(f'Q-learning k=2, 30 seeds: mean trials {np.mean(trials):.2f}, '
          f'mean failure fraction {np.mean(fractions):.3f}')
    assert 2 <= np.mean(trials) <= 8
    assert 0.0 < np.mean(fractions) < 0.8


def test_q_learning_with_other_names_and_a_longer_skeleton():
    names = ('press:a', 'press:b', 'press:c')
    routine = parse_routine('R', ['press:x', 'press:a',
                                  {'loop': ['press:b', 'press:c', 'observe', 'judge'], 'max': 5},
                                  'press:d', 'observe', 'judge'])
    good = ('press:x', 'press:a') + ('press:b', 'press:c') * 2 + ('press:d',)
    agent = search(QLearningSearch(routine, np.random.default_rng(0)), lambda s: s == good)
    assert agent.found == good and len(good) == 2 + 2 * 2 + 1
    assert set(agent.q_table()) <= {(r,) for r in range(6)}
    assert names and agent.repetitions(good) == (2,)


def test_q_learning_with_two_loops():
    routine = parse_routine('R', ['p', {'loop': ['a', 'observe', 'judge'], 'max': 4}, 'q',
                                  {'loop': ['b', 'observe', 'judge'], 'max': 4}, 's'])
    good = ('p', 'a', 'q', 'b', 'b', 'b', 's')
    agent = search(QLearningSearch(routine, np.random.default_rng(2), budget=60),
                   lambda s: s == good)
    assert agent.converged and agent.found == good
    assert agent.repetitions(good) == (1, 3)
    assert (1, 3) in agent.q_table()                  # loop 1 after one repetition of loop 0


def test_q_table_and_greedy_ties():
    agent = QLearningSearch(reactive(most=3), np.random.default_rng(0))
    table = agent.q_table()
    assert table == {}                                            # nothing visited yet
    assert agent.greedy() == ('press:power', 'press:start')      # ties: leave
    assert agent.q_table()[(0,)] == {REPEAT: 0.0, LEAVE: 0.0}
    assert not agent.converged and agent.found is None
    agent.observe(('press:power', 'press:start'), False)
    q = agent.q_table()
    assert q[(0,)][LEAVE] == pytest.approx(0.5 * (-0.05 - 1.0))
    assert agent.greedy() == ('press:power', 'press:program', 'press:start')
    agent.observe(('press:power', 'press:program', 'press:start'), True)
    q = agent.q_table()
    assert q[(1,)][LEAVE] == pytest.approx(0.5 * (1.0 - 0.05))
    assert q[(0,)][REPEAT] == pytest.approx(0.5 * (-0.05 + q[(1,)][LEAVE]))
    q[(0,)][REPEAT] = 9.0                                         # a copy
    assert agent.q_table()[(0,)][REPEAT] != 9.0
    agent.observe(('press:power',) + ('press:program',) * 3 + ('press:start',), False)
    assert agent.q_table()[(3,)] == {LEAVE: pytest.approx(0.5 * (-1.05))}   # at loop_max
    with pytest.raises(ValueError):
        agent.observe(('press:start',), True)                     # not of the skeleton


def test_q_learning_budget():
    agent = search(QLearningSearch(reactive(), np.random.default_rng(0), budget=3),
                   lambda s: False)
    assert agent.exhausted and not agent.converged and agent.found is None
    assert agent.failures == agent.trials == 3
    with pytest.raises(RuntimeError):
        agent.propose()
