"""Phi_t for evidence selection (no ROS): the per-context bandit, scope knowledge, persistence."""

import json

import numpy as np
import pytest

from tli_thinking.evidence_preferences import (context_key, EvidencePolicy, FORMAT, ScopeKnowledge,
                                          source_scope_context,
                                          ThinkingMemory)

ARMS = [f'arm{i:02d}' for i in range(12)]
USEFUL = {'inputs/insufficient_accuracy': 'arm03', 'outputs/unexplained': 'arm09'}


def bernoulli_bandit(policy, rng, rounds, contexts=USEFUL):
    """`rounds` choose+update steps per context; returns the picks per context."""
    picks = {c: [] for c in contexts}
    for _ in range(rounds):
        for context, useful in contexts.items():
            arm = policy.choose(context, ARMS, rng)
            p = 0.9 if arm == useful else 0.05
            policy.update(context, arm, bool(rng.random() < p))
            picks[context].append(arm)
    return picks


def trained(seed=0, rounds=25):
    policy = EvidencePolicy()
    bernoulli_bandit(policy, np.random.default_rng(seed), rounds)
    return policy


# -- learning per context ---------------------------------------------------------------------

@pytest.mark.parametrize('seed', [0, 1, 2])
def test_bandit_finds_the_useful_arm_of_each_context(seed):
    policy = trained(seed)
    rng = np.random.default_rng(100 + seed)
    late = bernoulli_bandit(policy, rng, 100)
    for context, useful in USEFUL.items():
        assert late[context].count(useful) >= 95, (context, late[context])
        assert policy.rank(context, ARMS, rng)[0] == useful
    best = {c: max(ARMS, key=lambda a: policy.mean(c, a)) for c in USEFUL}
    assert best == USEFUL   # learned per context: the useful arm differs by context


def test_learning_in_one_context_leaves_the_other_untouched():
    policy = EvidencePolicy()
    for _ in range(5):
        policy.update('a/k', 'arm00', True)
    assert policy.prior('b/k') == (1.0, 1.0) and policy.total('b/k') == 0.0
    assert policy.mean('b/k', 'arm00') == pytest.approx(0.5)
    assert policy.mean('a/k', 'arm00') > 0.8


# -- satisficing ------------------------------------------------------------------------------

def test_satisfied_context_ranks_by_posterior_mean_for_any_rng():
    policy = EvidencePolicy()
    for arm, outcomes in {'a': [True] * 3, 'b': [True, False], 'c': [False, False],
                          'd': [False]}.items():
        for useful in outcomes:
            policy.update('k', arm, useful)
    arms = ['a', 'b', 'c', 'd', 'e', 'f']
    assert policy.mean('k', 'a') >= policy.aspiration
    ranks = [policy.rank('k', arms, np.random.default_rng(seed)) for seed in range(20)]
    for ranked in ranks:
        means = [policy.mean('k', a) for a in ranked]
        assert means == sorted(means, reverse=True)
        assert ranked[0] == 'a' and ranked[-1] == 'c'
    assert {r[0] for r in ranks} == {'a'}


def test_unsatisfied_context_samples():
    policy = EvidencePolicy()
    arms = ['a', 'b', 'c', 'd', 'e', 'f']
    firsts = {policy.rank('k', arms, np.random.default_rng(seed))[0] for seed in range(20)}
    assert len(firsts) >= 3
    # an arm below the aspiration does not stop the search
    policy.update('k', 'a', True)
    policy.update('k', 'a', False)
    policy.update('k', 'a', False)
    assert policy.mean('k', 'a') < policy.aspiration
    firsts = {policy.rank('k', arms, np.random.default_rng(seed))[0] for seed in range(20)}
    assert len(firsts) >= 3


def test_rank_and_choose_edge_cases():
    policy = EvidencePolicy()
    rng = np.random.default_rng(0)
    assert policy.rank('k', [], rng) == []
    assert sorted(policy.rank('k', ['b', 'a', 'b', ''], rng)) == ['a', 'b']
    with pytest.raises(ValueError, match='no arm'):
        policy.choose('k', [], rng)
    with pytest.raises(ValueError, match='cost'):
        policy.rank('k', ['a'], rng, costs={'a': 0.0})


def test_costs_divide_the_value():
    policy = EvidencePolicy()
    for arm in ('a', 'b'):
        for _ in range(4):
            policy.update('k', arm, True)
    rng = np.random.default_rng(0)
    assert policy.rank('k', ['a', 'b'], rng, costs={'a': 3.0})[0] == 'b'
    assert policy.rank('k', ['a', 'b'], rng, costs={'b': 3.0})[0] == 'a'


# -- eligibility ------------------------------------------------------------------------------

def test_twice_failed_arm_waits_for_regrowth():
    policy = EvidencePolicy(regrowth=4.0)
    policy.update('k', 'x', False)
    assert policy.eligible('k', 'x')    # one failure may be bad luck
    policy.update('k', 'x', False)
    assert policy.failed_at_['k']['x'] == 2.0
    assert not policy.eligible('k', 'x')
    for _ in range(5):                  # total 7 < 4 x 2
        policy.update('k', 'y', True)
        assert not policy.eligible('k', 'x')
    policy.update('k', 'y', True)       # total 8 = 4 x 2
    assert policy.total('k') == 8.0
    assert policy.eligible('k', 'x')
    policy.update('k', 'x', False)      # fails again at total 9: wait until 36
    assert not policy.eligible('k', 'x')
    assert policy.eligible('other/k', 'x')


def test_eligibility_needs_failures_to_dominate():
    policy = EvidencePolicy()
    for useful in (True, True, False, False):
        policy.update('k', 'x', useful)
    assert policy.eligible('k', 'x')    # failures do not outnumber successes
    policy.update('k', 'x', False)
    assert not policy.eligible('k', 'x')
    strict = EvidencePolicy(second_chance=1)
    strict.update('k', 'x', False)
    assert not strict.eligible('k', 'x')
    assert EvidencePolicy().eligible('k', 'never_tried')


# -- pooled prior -----------------------------------------------------------------------------

def test_untried_arm_ranks_above_an_arm_that_only_failed():
    policy = EvidencePolicy()
    assert policy.prior('k') == (1.0, 1.0)
    for _ in range(3):
        policy.update('k', 'good', True)
    policy.update('k', 'bad', False)
    rate = (3 + 1) / (4 + 2)
    assert policy.prior('k') == pytest.approx((2 * rate, 2 * (1 - rate)))
    assert policy.mean('k', 'new') > policy.mean('k', 'bad')
    for seed in range(10):
        ranked = policy.rank('k', ['bad', 'new', 'good'], np.random.default_rng(seed))
        assert ranked == ['good', 'new', 'bad']


def test_pooled_prior_follows_a_poor_context():
    policy = EvidencePolicy()
    for arm in ('a', 'b', 'c', 'd'):
        for _ in range(2):
            policy.update('k', arm, False)
    a, b = policy.prior('k')
    assert a / (a + b) == pytest.approx(1 / 10)  # pooled: (0 + 1) / (8 + 2)
    assert a + b == pytest.approx(policy.prior_strength)
    # an untried arm is worth what this context's arms have been worth (not a flat 0.5), and
    # still more than one that failed
    assert policy.mean('k', 'e') == pytest.approx(0.1)
    assert policy.mean('k', 'e') > policy.mean('k', 'a')


def test_discount_forgets_old_outcomes():
    policy = EvidencePolicy(discount=0.9)
    for _ in range(3):
        policy.update('k', 'x', False)
    assert policy.outcomes('k', 'x') == (0.0, pytest.approx(2.71))
    assert not policy.eligible('k', 'x')
    for _ in range(2):
        policy.update('k', 'y', True)
        assert not policy.eligible('k', 'x')
    policy.update('k', 'y', True)
    # the failures faded below second_chance long before the context grew regrowth times
    assert policy.outcomes('k', 'x')[1] == pytest.approx(2.71 * 0.9 ** 3)
    assert policy.total('k') < policy.regrowth * policy.failed_at_['k']['x']
    assert policy.eligible('k', 'x')
    assert policy.outcomes('k', 'y') == (pytest.approx(1 + 0.9 + 0.81), 0.0)


# -- persistence ------------------------------------------------------------------------------

def test_to_dict_round_trip_ranks_identically():
    policy = trained(seed=4, rounds=8)
    policy.update('k', 'x', False)
    copy = EvidencePolicy.from_dict(json.loads(json.dumps(policy.to_dict())))
    assert copy.to_dict() == policy.to_dict()
    for context in [*USEFUL, 'k']:
        for seed in range(5):
            assert copy.rank(context, ARMS, np.random.default_rng(seed)) == \
                policy.rank(context, ARMS, np.random.default_rng(seed))
            assert [copy.eligible(context, a) for a in ARMS] == \
                [policy.eligible(context, a) for a in ARMS]


def test_from_dict_rejects_bad_counts():
    with pytest.raises(ValueError, match='bad counts'):
        EvidencePolicy.from_dict({'counts': {'k': {'a': [1.0, -1.0]}}})
    with pytest.raises(ValueError, match='bad counts'):
        EvidencePolicy.from_dict({'counts': {'k': {'a': [float('nan'), 0.0]}}})
    with pytest.raises(ValueError, match='discount'):
        EvidencePolicy.from_dict({'discount': 2.0})


def memory_with_state():
    memory = ThinkingMemory(sources=trained(seed=5, rounds=6))
    memory.scopes.update('k', 'r1', True)
    memory.source_scopes.update(source_scope_context('k', 'a'), 'r1', True)
    memory.scope_knowledge.too_little_at('k', 3)
    memory.scope_knowledge.enough('k', 20)
    memory.extra['note'] = [1, 2]
    return memory


def test_memory_save_load_round_trip(tmp_path):
    memory = memory_with_state()
    path = tmp_path / 'deep' / 'phi.json'
    memory.save(path)
    assert json.loads(path.read_text())['format'] == FORMAT
    assert [p.name for p in path.parent.iterdir()] == ['phi.json']   # no .tmp left
    loaded = ThinkingMemory.load(path)
    assert loaded.to_dict() == memory.to_dict()
    assert loaded.scope_knowledge.too_little('k', 3)
    assert loaded.source_scopes.outcomes('k@a', 'r1') == (1.0, 0.0)
    for context in USEFUL:
        assert loaded.sources.rank(context, ARMS, np.random.default_rng(9)) == \
            memory.sources.rank(context, ARMS, np.random.default_rng(9))
    memory.scopes.update('k', 'r2', False)   # saving again replaces the file
    memory.save(path)
    assert ThinkingMemory.load(path).scopes.outcomes('k', 'r2') == (0.0, 1.0)
    assert sorted(p.name for p in path.parent.iterdir()) == ['phi.json']


def test_missing_file_gives_a_fresh_memory(tmp_path):
    memory = ThinkingMemory.load(tmp_path / 'none.json')
    assert memory.to_dict() == ThinkingMemory().to_dict()
    assert memory.sources.counts_ == {} and memory.scope_knowledge.outcomes_ == []
    assert not (tmp_path / 'none.json').exists()


def bad_files():
    good = memory_with_state().to_dict()
    negative = json.loads(json.dumps(good))
    negative['sources']['counts']['k'] = {'a': [-1.0, 2.0]}
    return {'corrupt': ('{"format": "tli-evi', 'cannot read'),
            'not_object': ('[1, 2]', 'not a thinking strategy'),
            'wrong_format': (json.dumps({**good, 'format': 'other/1'}), 'not a tli-evidence'),
            'no_format': (json.dumps({'sources': {}}), 'not a tli-evidence'),
            'negative_counts': (json.dumps(negative), 'bad counts')}


@pytest.mark.parametrize('name', sorted(bad_files()))
def test_bad_file_raises_value_error_naming_the_path(tmp_path, name):
    text, problem = bad_files()[name]
    path = tmp_path / f'{name}.json'
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        ThinkingMemory.load(path)
    assert str(path) in str(err.value) and problem in str(err.value)


@pytest.mark.parametrize('section', ['sources', 'scopes', 'scope_knowledge'])
def test_non_object_section_raises_value_error(tmp_path, section):
    path = tmp_path / 'phi.json'
    path.write_text(json.dumps({'format': FORMAT, section: []}))
    with pytest.raises(ValueError, match='phi.json'):
        ThinkingMemory.load(path)


def test_negative_scope_records_are_refused_at_load(tmp_path):
    # refused at load, naming the file, not later in too_little() (math domain error)
    path = tmp_path / 'phi.json'
    for knowledge in ({'outcomes': [[-3.0, True]]}, {'sizes': {'k': [-3]}}):
        path.write_text(json.dumps({'format': FORMAT, 'scope_knowledge': knowledge}))
        with pytest.raises(ValueError, match='phi.json'):
            ThinkingMemory.load(path)


# -- bad arguments ----------------------------------------------------------------------------

@pytest.mark.parametrize('kwargs, message', [
    ({'discount': 0.0}, 'discount'), ({'discount': 1.5}, 'discount'),
    ({'discount': -0.1}, 'discount'), ({'prior_strength': 0.0}, 'prior_strength'),
    ({'prior_strength': -1.0}, 'prior_strength'),
    ({'prior_strength': float('inf')}, 'prior_strength'),
    ({'regrowth': 0.5}, 'regrowth'), ({'aspiration': 0.0}, 'aspiration'),
    ({'aspiration': 1.2}, 'aspiration')])
def test_bad_hyperparameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        EvidencePolicy(**kwargs)


@pytest.mark.parametrize('context, arm', [('', 'a'), ('k', ''), ('', '')])
def test_update_needs_context_and_arm(context, arm):
    policy = EvidencePolicy()
    with pytest.raises(ValueError):
        policy.update(context, arm, True)
    assert policy.counts_ == {}


def test_context_key():
    assert context_key('inputs', 'insufficient_accuracy') == 'inputs/insufficient_accuracy'
    for parts in (('', 'kind'), ('inputs', ''), ('', '')):
        with pytest.raises(ValueError, match='component and a kind'):
            context_key(*parts)


# -- scope knowledge --------------------------------------------------------------------------

def _seen(knowledge, context, sizes):
    for n in sizes:
        knowledge.observe(context, n)


def test_scope_knowledge_judges_relative_amounts_by_the_nearest_outcomes():
    knowledge = ScopeKnowledge()
    assert not knowledge.too_little('k', 0)
    _seen(knowledge, 'k', [30, 30, 30, 8])
    for _ in range(3):
        knowledge.enough('k', 30)
    assert not knowledge.too_little('k', 8)   # no 'too little' outcome yet
    for _ in range(2):
        knowledge.too_little_at('k', 8)
    assert knowledge.too_little('k', 8) and knowledge.too_little('k', 6)
    assert knowledge.too_little('k', 0)
    assert not knowledge.too_little('k', 30) and not knowledge.too_little('k', 25)
    knowledge.enough('k', 8)
    knowledge.enough('k', 8)
    assert knowledge.too_little('k', 8)      # a tie counts as too little
    knowledge.enough('k', 8)
    assert not knowledge.too_little('k', 8)  # now most of the nearest were enough


def test_scope_knowledge_carries_over_to_another_kind_of_need():
    knowledge = ScopeKnowledge()
    _seen(knowledge, 'k', [30] * 5)
    knowledge.enough('k', 30)
    knowledge.too_little_at('k', 8)           # about a quarter of the usual amount
    _seen(knowledge, 'other', [2] * 5)        # another kind usually has 2 records
    assert not knowledge.too_little('other', 2)
    assert knowledge.too_little('other', 0) and knowledge.relative('other', 1) == 0.5
    assert knowledge.relative('unseen', 5) == 1.0 and not knowledge.too_little('unseen', 5)


def test_scope_knowledge_keeps_the_last_outcomes():
    knowledge = ScopeKnowledge(keep=4)
    _seen(knowledge, 'k', [30] * 6)
    knowledge.too_little_at('k', 3)
    for _ in range(10):
        knowledge.enough('k', 30)
        assert len(knowledge.outcomes_) <= 4
    assert knowledge.outcomes_ == [(1.0, False)] * 4
    assert not knowledge.too_little('k', 3)   # the old 'too little' was forgotten
    copy = ScopeKnowledge.from_dict(json.loads(json.dumps(knowledge.to_dict())))
    assert copy.keep == 4 and copy.outcomes_ == knowledge.outcomes_
    assert copy.sizes_ == knowledge.sizes_
    with pytest.raises(ValueError, match='keep'):
        ScopeKnowledge(keep=0)
    with pytest.raises(ValueError, match='direct_records'):
        knowledge.enough('k', -1)


def test_scope_knowledge_asks_a_kinds_own_outcomes_once_it_has_both_sorts():
    knowledge = ScopeKnowledge()
    _seen(knowledge, 'routine', [2] * 5)
    _seen(knowledge, 'category', [12] * 5)
    knowledge.too_little_at('routine', 1)     # half the usual amount was too little there
    knowledge.enough('category', 12)
    knowledge.enough('category', 10)
    # pooled: 8 of 12 (0.67) lies nearest the category's 10 (0.83, enough)
    assert not knowledge.too_little('category', 8)
    knowledge.too_little_at('category', 7)
    _seen(knowledge, 'other', [10] * 5)
    knowledge.enough('other', 7)              # pooled, 0.7 (enough) is nearest to 0.67
    # the category's own: 7 of 12 was too little, so 8 is too (not another kind's rule)
    assert knowledge.too_little('category', 8) and not knowledge.too_little('category', 11)
    copy = ScopeKnowledge.from_dict(json.loads(json.dumps(knowledge.to_dict())))
    assert copy.by_context_ == knowledge.by_context_ and copy.too_little('category', 8)


def test_a_partial_outcome_counts_its_share_and_bad_shares_are_refused():
    policy = EvidencePolicy()
    policy.update('k', 'a', False, share=0.5)
    assert policy.outcomes('k', 'a') == (0.0, 0.5)
    for bad in (0.0, -1.0, 1.5, float('nan')):
        with pytest.raises(ValueError, match='share'):
            policy.update('k', 'a', True, share=bad)
    assert policy.outcomes('k', 'a') == (0.0, 0.5)
