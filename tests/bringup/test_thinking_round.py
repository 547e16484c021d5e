"""A short experiment-4 round on the real worlds (tabletop renders, perception, the device):
deterministic for a seed, every selection a real retrieval judged by learning and verification,
and the same problems for every method (the world's draws do not depend on the method)."""

from tli_bringup.experiments import thinking_adaptation as exp4
from tli_thinking.evidence_policy import ThinkingMemory

SHORT = {'per_kind': 2, 'adaptation': 1, 'cache_dir': ''}


def _selections(result):
    return [(p['kind'], s['source'], s['scope'], s['useful'], s['reason'])
            for p in result['problems'] for s in p['selections']]


def test_round_is_deterministic_and_records_what_it_did():
    first = exp4.run_round('proposed', 3, **SHORT)
    again = exp4.run_round('proposed', 3, **SHORT)
    assert _selections(first) == _selections(again)
    assert first['phi'] == again['phi']
    kinds = [p['kind'] for p in first['problems']]
    assert sorted(kinds) == sorted(exp4.KINDS * 2)
    for problem in first['problems']:
        assert 1 <= len(problem['selections']) <= exp4.BUDGET or problem['solved'] is False
        assert problem['cost'] == sum(1.0 for _ in problem['selections'])
        for s in problem['selections']:
            assert s['reason']          # learning/verification said why
    # Phi_t learned from the outcomes: every solved problem's source has a success on record
    counts = first['phi']['sources']['counts']
    for problem in first['problems']:
        if problem['solved']:
            last = problem['selections'][-1]
            context = next(c for c in counts if c.startswith(problem['kind']))
            assert counts[context][last['source']][0] >= 1


def test_every_method_meets_the_same_problems():
    tiny = {**SHORT, 'per_kind': 1}
    a = exp4.run_round('no_improvement', 4, **tiny)
    b = exp4.run_round('memory_only', 4, **tiny)
    assert [(p['kind'], p['short'], p['direct_records']) for p in a['problems']] == \
        [(p['kind'], p['short'], p['direct_records']) for p in b['problems']]
    assert a['phi'] == b['phi'] == ThinkingMemory().to_dict()   # baselines learn nothing
