"""Evidence selection per learning problem (no ROS): the proposed strategy learns which source
helps which kind of need and when to widen the scope; the baselines learn nothing."""

import pytest

from tli_thinking.evidence_preferences import ThinkingMemory
from tli_thinking.port import DIRECT, PastPlan, RELATIONS
from tli_thinking.evidence_selection import (Choice, make_selection, MemoryOnlySelection, Problem,
                                    ProposedSelection, UniformSelection)

SOURCES = [f's{i:02d}' for i in range(12)]
USEFUL = {'inputs/a': 's03', 'outputs/b': 's09'}


def problem(number, context, direct=30, budget=3):
    return Problem(f'p{number}', context, direct, budget, relations=RELATIONS)


def run_problem(strategy, p, sources, judge, inconclusive, screening=None):
    """One problem to its end: the strategy chooses until a choice verifies (`judge(source,
    scope)`) or the budget is spent; `inconclusive(source, ok)` says which verdicts were."""
    strategy.opened(p)
    while not p.spent:
        pick = strategy.choose(p, sources, screening or {}, [])
        if pick is None:
            break
        source, scope, _ = pick
        p.tried[(source, scope)] = p.direct_records
        ok = judge(source, scope)
        choice = Choice(source, scope, useful=ok, inconclusive=inconclusive(source, ok))
        p.choices.append(choice)
        strategy.selected(p, choice)
        if ok:
            p.solved = True
            break
    strategy.closed(p)
    return p


def solve(strategy, p, useful, widen_needed=False, screening=None):
    """Run one problem: a selection is useful when it is the context's useful source (and, if
    widen_needed, only when widened); a direct try of it is then inconclusive."""
    return run_problem(strategy, p, SOURCES,
                       lambda source, scope: source == useful and (scope != DIRECT
                                                                   or not widen_needed),
                       lambda source, ok: source == useful and not ok, screening)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_proposed_learns_the_useful_source_per_kind_of_need(seed):
    strategy = ProposedSelection(ThinkingMemory(), seed, screening=False)
    for n in range(12):
        for context, useful in USEFUL.items():
            solve(strategy, problem(n, context), useful)
    late = [solve(strategy, problem(100 + n, c), u) for n in range(6) for c, u in USEFUL.items()]
    firsts = [p.choices[0] for p in late]
    assert all(c.useful for c in firsts), [(c.source, c.useful) for c in firsts]


def test_proposed_never_repeats_a_source_within_a_problem():
    strategy = ProposedSelection(ThinkingMemory(), 0, screening=False)
    for n in range(10):
        p = solve(strategy, problem(n, 'inputs/a', budget=5), useful='none')
        picked = [(c.source, c.scope) for c in p.choices]
        assert len(picked) == len(set(picked)) == 5


def test_inconclusive_evidence_is_widened_and_the_amount_is_learned():
    """Short problems fail direct and succeed widened: the same source is widened at once
    after an inconclusive verdict, and later problems of that amount widen from the start."""
    strategy = ProposedSelection(ThinkingMemory(), 1, screening=False)
    for n in range(8):   # learn the useful source on normal problems
        solve(strategy, problem(n, 'inputs/a', direct=30), 's03')
    p = solve(strategy, problem(50, 'inputs/a', direct=6), 's03', widen_needed=True)
    assert p.solved and [c.scope == DIRECT for c in p.choices] == [True, False]
    assert p.choices[0].source == p.choices[1].source == 's03'
    later = solve(strategy, problem(51, 'inputs/a', direct=6), 's03', widen_needed=True)
    assert later.solved and len(later.choices) == 1 and later.choices[0].scope != DIRECT
    normal = solve(strategy, problem(52, 'inputs/a', direct=30), 's03')
    assert normal.choices[0].scope == DIRECT


def test_a_kind_whose_direct_evidence_fails_more_often_than_widened_widens_at_once():
    """Not the amount: direct evidence of the useful source fails verification (inconclusive)
    in every third problem, widened evidence never; the same amount was enough twice as often
    as too little. Once both scopes have outcomes, problems of that kind widen from the start;
    another kind whose direct evidence holds stays direct."""
    strategy = ProposedSelection(ThinkingMemory(), 4, screening=False)
    flaky = iter([True, True, False] * 20)

    def verdict(source, scope):
        return source == 's09' and (scope != DIRECT or next(flaky))

    def run(n, context, judge):
        return run_problem(strategy, problem(n, context, direct=20, budget=4), SOURCES, judge,
                      lambda source, ok: source == 's09')

    for n in range(16):
        run(n, 'outputs/b', verdict)
        run(100 + n, 'inputs/a', lambda source, scope: source == 's03')
    late = [run(200 + n, 'outputs/b', verdict).choices[0] for n in range(4)]
    assert all(c.source == 's09' and c.scope != DIRECT and c.useful for c in late), late
    steady = [run(300 + n, 'inputs/a', lambda source, scope: source == 's03').choices[0]
              for n in range(4)]
    assert all(c.scope == DIRECT for c in steady), steady


def test_the_scope_is_learned_per_source_within_a_kind():
    """In one kind of need, s01's direct evidence always verifies and s02's only widened (its
    direct evidence falls short). In the kind as a whole direct evidence verifies almost
    always (s01's problems are three in four); still s02 widens from the start, and s01 stays
    direct."""
    strategy = ProposedSelection(ThinkingMemory(), 5, screening=False)

    def run(n, source):
        return run_problem(strategy, problem(n, 'outputs/b', direct=20, budget=4), [source],
                      lambda chosen, scope: source == 's01' or scope != DIRECT,
                      lambda chosen, ok: not ok)

    for n in range(8):
        run(n, 's01')
        run(100 + n, 's01')
        run(200 + n, 's01')
        run(300 + n, 's02')
    assert [run(500 + n, 's01').choices[0].scope for n in range(3)] == [DIRECT] * 3
    late = [run(400 + n, 's02').choices for n in range(3)]
    assert all(len(c) == 1 and c[0].scope != DIRECT and c[0].useful for c in late), late


@pytest.mark.parametrize('inconclusive, failures', [(True, 0.5), (False, 1.0)])
def test_a_source_that_only_fell_short_of_evidence_is_blamed_half(inconclusive, failures):
    memory = ThinkingMemory()
    strategy = ProposedSelection(memory, 0, screening=False)
    p = problem(0, 'inputs/a', budget=1)
    strategy.opened(p)
    source, scope, _ = strategy.choose(p, ['s01'], {}, [])
    p.tried[(source, scope)] = p.direct_records
    p.choices.append(Choice(source, scope, inconclusive=inconclusive))
    strategy.selected(p, p.choices[-1])
    strategy.closed(p)
    assert memory.sources.outcomes('inputs/a', 's01') == (0.0, failures)


def test_screening_decides_where_nothing_is_learned_and_learning_wins_later():
    strategy = ProposedSelection(ThinkingMemory(), 2, screening=True)
    p = solve(strategy, problem(0, 'inputs/a'), 's03', screening={'s03': 0.9, 's04': 0.3})
    assert p.choices[0].source == 's03'
    # what verification taught beats a screening that points elsewhere
    for n in range(1, 6):
        solve(strategy, problem(n, 'inputs/a'), 's03', screening={'s03': 0.9})
    p = solve(strategy, problem(9, 'inputs/a'), 's03', screening={'s05': 1.0})
    assert p.choices[0].source == 's03'


def test_empty_recalls_are_no_selections_and_teach_the_relation():
    memory = ThinkingMemory()
    strategy = ProposedSelection(memory, 3, screening=False)
    p = problem(0, 'actions/x', direct=1)
    strategy.opened(p)
    p.widen = 's01'
    source, scope, _ = strategy.choose(p, SOURCES, {}, [])
    assert source == 's01' and scope in RELATIONS
    p.empty_at[(source, scope)] = p.direct_records
    strategy.found_nothing(p, source, scope)
    assert memory.scopes.outcomes('actions/x', scope) == (0.0, 1.0)
    assert p.widen == 's01' and not p.choices   # the next relation for the same source


def test_uniform_selection_learns_nothing_and_may_repeat():
    memory = ThinkingMemory()
    strategy = UniformSelection(memory, 0)
    repeats = 0
    for n in range(30):
        p = solve(strategy, problem(n, 'inputs/a'), 's03')
        picked = [(c.source, c.scope) for c in p.choices]
        repeats += len(picked) - len(set(picked))
    assert memory.sources.counts_ == {} and memory.scopes.counts_ == {}
    assert repeats > 0
    assert make_selection('no_improvement', memory, 0).learns is False


def test_memory_only_prefers_what_past_problems_used_and_learns_nothing():
    memory = ThinkingMemory()
    strategy = MemoryOnlySelection(memory, 0)
    past = [PastPlan(f'x{k}', 'old', 'inputs/a', 's07', DIRECT) for k in range(60)]
    picks = []
    for n in range(40):
        p = problem(n, 'inputs/a')
        source, scope, _ = strategy.choose(p, SOURCES, {}, past)
        picks.append((source, scope))
    share = picks.count(('s07', DIRECT)) / len(picks)
    assert share > 0.3   # 61 of 120 weight; uniform would give 1/60
    p = solve(strategy, problem(99, 'inputs/a', budget=8), 'none')
    picked = [(c.source, c.scope) for c in p.choices]
    assert len(picked) == len(set(picked))
    assert memory.sources.counts_ == {}


def test_tried_sources_come_back_when_the_direct_evidence_grew():
    p = problem(0, 'actions/x', direct=1)
    p.tried[('s01', DIRECT)] = 1
    assert not p.untried('s01') and not p.source_untried('s01')
    p.grow(2)
    assert p.untried('s01')


def test_make_selection_refuses_unknown_names():
    with pytest.raises(ValueError, match='unknown evidence selection'):
        make_selection('clairvoyant', ThinkingMemory(), 0)
