"""Experiment 4 through the node graph (memory, learning and thinking nodes, the tabletop and the
device simulators): short rounds are deterministic for a seed and recorded in a bag; Phi_t's
choice of evidence source changes after verification outcomes for a category need and for a
routine need; a widened scope brings related history through memory; the baselines learn
nothing; every method meets the same problems."""

import json

import pytest
from rosbags.rosbag2 import Reader
from tli_bringup.experiments import thinking_adaptation as exp4
from tli_common import topics

SHORT = {'per_kind': 2, 'adaptation': 1}


def _selections(result):
    return [(p['kind'], s['source'], s['scope'], s['useful'], s['reason'])
            for p in result['problems'] for s in p['selections']]


def test_a_short_round_is_deterministic_and_recorded(tmp_path):
    first = exp4.run_round('proposed', 3, bag_dir=str(tmp_path / 'bags'), **SHORT)
    again = exp4.run_round('proposed', 3, **SHORT)
    assert _selections(first) == _selections(again)
    assert first['phi'] == again['phi']
    assert sorted(p['kind'] for p in first['problems']) == sorted(exp4.KINDS * 2)
    for problem in first['problems']:
        assert len(problem['selections']) <= exp4.BUDGET
        assert problem['cost'] == len(problem['selections'])
        assert all(s['reason'] for s in problem['selections'])   # verification said why
    # Phi_t learned from the outcomes: in each kind of need, a source that led to a verified
    # update ranks above every source that never did
    phi = first['phi']
    for kind in exp4.KINDS:
        picks = [s for p in first['problems'] if p['kind'] == kind for s in p['selections']]
        good = {s['source'] for s in picks if s['useful']}
        bad = {s['source'] for s in picks} - good
        context = next((k.split(':')[0] for k in phi if k.startswith(kind)), None)
        for g in good:
            for b in bad:
                assert phi[f'{context}:{g}'] > phi[f'{context}:{b}'], (kind, g, b, phi)
    # the round's evidence and update events are in its bag, which the round file names
    plans = {s_plan for p in first['problems'] for s_plan in
             (s['plan_id'] for s in p['selections'])}
    with Reader(first['bag']) as bag:
        counts = {topics.relative(c.topic): c.msgcount for c in bag.connections}
        assert counts[topics.PLANS] >= len(plans)
        for topic in (topics.EVIDENCE, topics.VERIFICATIONS, topics.CANDIDATES,
                      topics.LEARNING_OBJECTS, topics.EXECUTIONS, topics.OBSERVATIONS):
            assert counts.get(topic, 0) > 0, topic
        assert topics.COLOR_IMAGE not in counts   # events, not the sensors
    json.dumps(first)   # a round is a plain JSON record


def _choice_changed(problems, kind):
    """Phi_t first chose a source that verification rejected, and a later problem of the kind
    started from another source, one that had led to a verified update before."""
    rows = [p for p in problems if p['kind'] == kind and p['selections']]
    failed_first: set[str] = set()
    verified: set[str] = set()
    for row in rows:
        pick = row['selections'][0]
        if failed_first and pick['source'] in verified - failed_first:
            return True
        if not pick['useful']:
            failed_first.add(pick['source'])
        verified |= {s['source'] for s in row['selections'] if s['useful']}
    return False


# A round (its seed) in which Phi_t's first choice for the kind fails: in round 2, where both
# did, the category world's first choice no longer fails since perception corrects colour casts.
@pytest.mark.parametrize('kind, index', [('outputs', 1), ('actions', 0)])
def test_phi_t_changes_its_choice_and_widens_through_memory(kind, index):
    result = exp4.run_round('proposed', index, per_kind=4, adaptation=4)
    problems = result['problems']
    assert _choice_changed(problems, kind), [
        [(s['source'], s['scope'], s['useful']) for s in p['selections']]
        for p in problems if p['kind'] == kind]
    # widened selections brought records of earlier problems that only memory holds
    widened = [(p, s) for p in problems for s in p['selections'] if s['scope']]
    assert any(s['useful'] for _, s in widened)
    for problem, s in widened:
        # not the problem's own situation: history only K_t (memory_node) could give thinking
        assert s['related_ids'] and not set(s['related_ids']) & set(problem['direct'])


def test_the_baselines_learn_nothing_and_meet_the_same_problems():
    tiny = {'per_kind': 1, 'adaptation': 1}
    a = exp4.run_round('no_improvement', 4, **tiny)
    b = exp4.run_round('memory_only', 4, **tiny)
    assert a['phi'] == b['phi'] == {}

    def posed(p):
        # a routine problem's direct evidence is every task run while it was open (how many
        # depends on the method); what the evaluator poses is its first executions
        if p['kind'] == 'actions':
            return exp4.SIZES['routine_short' if p['short'] else 'routine_executions']
        return len(p['direct'])

    assert [(p['kind'], p['short'], posed(p)) for p in a['problems']] == \
        [(p['kind'], p['short'], posed(p)) for p in b['problems']]
    for p in a['problems'] + b['problems']:
        assert len(p['direct']) >= posed(p)
        if p['kind'] != 'actions':    # the same episodes, whatever the method did before
            assert p['direct'] == next(q for q in (a if p in b['problems'] else b)['problems']
                                       if q['problem'] == p['problem'])['direct']
