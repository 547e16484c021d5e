"""Learning-enhanced thinking on synthetic learning problems (no world, no ROS)."""

from dataclasses import dataclass

import numpy as np
import pytest

from tli_thinking.evidence_loop import (DIRECT, EvidenceThinking, METHODS, Outcome, Retrieval)
from tli_thinking.evidence_policy import ThinkingMemory

SOURCES = ('a', 'b', 'c', 'd', 'e', 'f')
RELATIONS = ('r1', 'r2')
USEFUL = {'inputs/insufficient_accuracy': 'c', 'outputs/unexplained': 'e'}
USEFUL_RELATION = 'r1'
ENOUGH, SHORT, THRESHOLD = 20, 3, 10


@dataclass
class Problem:
    """A need whose evidence helps only from the context's useful source; when the direct
    evidence is short, only widening by the useful relation gives enough of it."""

    context: str
    useful: str
    records: int = ENOUGH
    source_names: tuple = SOURCES
    relation_names: tuple = RELATIONS

    def sources(self):
        return list(self.source_names)

    def relations(self):
        return list(self.relation_names)

    def direct_records(self):
        return self.records

    def collect(self, source, scope=DIRECT):
        related = 12 if scope == USEFUL_RELATION else 0
        return Retrieval(source=source, scope=scope, records=self.records + related, cost=1.0,
                         payload=(source, scope), related=related)

    def learn_and_verify(self, evidence):
        if evidence.source != self.useful:
            return Outcome(False, 'no gain')
        if self.records >= THRESHOLD or evidence.scope == USEFUL_RELATION:
            return Outcome(True, 'verified', update=evidence.payload)
        return Outcome(False, 'too few samples', inconclusive=True)


def problems(n=80, seed=7):
    """n problems alternating over the contexts, a third of them short, in a seeded order."""
    rng = np.random.default_rng(seed)
    contexts = list(USEFUL)
    short = set(rng.permutation(n)[:n // 3].tolist())
    return [Problem(contexts[i % 2], USEFUL[contexts[i % 2]], SHORT if i in short else ENOUGH)
            for i in range(n)]


def run(method, seed=0, budget=3, items=None, memory=None):
    thinking = EvidenceThinking(method, seed=seed, budget=budget,
                                memory=memory if memory is not None else ThinkingMemory())
    items = problems() if items is None else items
    return thinking, [thinking.solve(p) for p in items]


def useful_rate(results):
    selections = [s for r in results for s in r.selections]
    return float(np.mean([s.useful for s in selections]))


# -- what each method learns ------------------------------------------------------------------

@pytest.mark.parametrize('seed', [0, 1, 2])
def test_proposed_learns_the_useful_source_per_context(seed):
    thinking, results = run('proposed', seed)
    assert useful_rate(results[-20:]) >= 0.9
    assert all(r.solved for r in results[-20:])
    assert useful_rate(results[-20:]) > useful_rate(results[:20])
    for context, useful in USEFUL.items():
        means = {s: thinking.memory.sources.mean(context, s) for s in SOURCES}
        assert max(means, key=means.get) == useful


@pytest.mark.parametrize('method', ['no_improvement', 'memory_only'])
def test_baselines_stay_near_the_share_of_useful_sources(method):
    _, results = run(method, seed=3)
    # a uniform pick is useful with the useful source (1 in 6), and on short problems only
    # with the useful relation too (1 in 3 scopes)
    share = (2 / 3) / len(SOURCES) + (1 / 3) / (len(SOURCES) * (1 + len(RELATIONS)))
    assert useful_rate(results[-20:]) < 0.4
    assert useful_rate(results) == pytest.approx(share, abs=0.07)


@pytest.mark.parametrize('seed', [0, 1])
def test_proposed_widens_short_problems_at_once(seed):
    thinking, results = run('proposed', seed)
    items = problems()
    late_short = [r for p, r in zip(items[40:], results[40:]) if p.records == SHORT]
    assert len(late_short) >= 8
    assert all(r.selections[0].scope == USEFUL_RELATION for r in late_short)
    late_enough = [r for p, r in zip(items[40:], results[40:]) if p.records == ENOUGH]
    assert all(r.selections[0].scope == DIRECT for r in late_enough)
    for context in USEFUL:
        assert thinking.memory.scope_knowledge.too_little(context, SHORT)
        assert not thinking.memory.scope_knowledge.too_little(context, ENOUGH)
        assert thinking.memory.scopes.mean(context, 'r1') > \
            thinking.memory.scopes.mean(context, 'r2')


def test_proposed_widens_the_same_source_after_an_inconclusive_result():
    """A short problem met first: the useful source's direct evidence is inconclusive, and the
    next selection widens that source (an expansion) instead of trying another one."""
    thinking = EvidenceThinking('proposed', seed=0, budget=3)
    problem = Problem('k/short', 'a', SHORT, source_names=('a',))
    result = thinking.solve(problem)
    first, second = result.selections[:2]
    assert (first.source, first.scope, first.useful) == ('a', DIRECT, False)
    assert second.source == 'a' and second.scope in RELATIONS and second.expansion
    assert result.solved and result.selections[-1].scope == USEFUL_RELATION
    assert result.selections[-1].widening_helped and result.selections[-1].related == 12
    assert thinking.memory.scope_knowledge.too_little('k/short', SHORT)
    assert thinking.memory.sources.outcomes('k/short', 'a') == (1.0, 0.0)


def test_memory_only_never_repeats_inside_a_problem():
    _, results = run('memory_only', seed=5)
    for r in results:
        picks = [(s.source, s.scope) for s in r.selections]
        assert len(picks) == len(set(picks))
    # the check can fail: the memoryless baseline does repeat itself
    _, results = run('no_improvement', seed=5)
    assert any(len({(s.source, s.scope) for s in r.selections}) < len(r.selections)
               for r in results)


def test_memory_only_stops_when_everything_was_tried():
    problem = Problem('k/x', 'z', ENOUGH, source_names=('a',), relation_names=())
    thinking = EvidenceThinking('memory_only', seed=0, budget=3)
    result = thinking.solve(problem)
    assert [(s.source, s.scope) for s in result.selections] == [('a', DIRECT)]
    assert not result.solved


@pytest.mark.parametrize('method', ['no_improvement', 'memory_only'])
def test_baselines_never_update_memory(method):
    memory = ThinkingMemory()
    memory.sources.update('inputs/insufficient_accuracy', 'a', False)
    before = memory.to_dict()
    thinking, _ = run(method, seed=1, memory=memory)
    assert thinking.memory.to_dict() == before
    assert not thinking.learns


def test_proposed_updates_memory():
    thinking, _ = run('proposed', seed=1, items=problems(6))
    assert thinking.learns
    assert thinking.memory.to_dict() != ThinkingMemory().to_dict()
    assert set(thinking.memory.sources.counts_) == set(USEFUL)


def test_repeated_errors_are_marked():
    thinking = EvidenceThinking('no_improvement', seed=2, budget=3)
    seen = set()
    for problem in problems(30):
        for s in thinking.solve(problem).selections:
            key = (s.context, s.source, s.scope)
            assert s.repeated_error == (not s.useful and key in seen)
            if not s.useful:
                seen.add(key)
    assert seen


# -- determinism, budget, arguments -----------------------------------------------------------

@pytest.mark.parametrize('method', METHODS)
def test_same_seed_same_selections(method):
    items = problems(30)
    _, first = run(method, seed=11, items=items)
    _, again = run(method, seed=11, items=items)
    assert [r.selections for r in first] == [r.selections for r in again]
    _, other = run(method, seed=12, items=items)
    if method != 'proposed':   # the learner may converge to the same choices
        assert [r.selections for r in first] != [r.selections for r in other]


@pytest.mark.parametrize('method', METHODS)
@pytest.mark.parametrize('budget', [1, 2, 5])
def test_budget_is_respected(method, budget):
    _, results = run(method, budget=budget, items=problems(30))
    for r in results:
        assert 1 <= len(r.selections) <= budget
        assert r.cost == pytest.approx(len(r.selections))
        # a verified update ends the problem
        assert r.solved == any(s.useful for s in r.selections)
        assert all(not s.useful for s in r.selections[:-1])
        assert r.solved or len(r.selections) == budget or method == 'memory_only'
    if budget == 1:
        assert all(len(r.selections) == 1 for r in results)


def test_bad_arguments():
    with pytest.raises(ValueError, match='unknown method'):
        EvidenceThinking('random')
    for budget in (0, -1):
        with pytest.raises(ValueError, match='budget'):
            EvidenceThinking('proposed', budget=budget)


@pytest.mark.parametrize('method', METHODS)
def test_problem_without_sources(method):
    thinking = EvidenceThinking(method)
    with pytest.raises(ValueError, match='no evidence source'):
        thinking.solve(Problem('k/x', 'a', source_names=()))
