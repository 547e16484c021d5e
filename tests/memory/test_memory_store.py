"""Core tests of the knowledge store K_t (no rclpy)."""

import numpy as np
import pytest

from tli_common.features import FeatureSet
from tli_memory.store import EventKind, KnowledgeStore


def _fs(episode_id: str, stamp_ns: int = 0, **features: list[float]) -> FeatureSet:
    feats = features or {'f0': [1.0], 'f1': [0.0, 1.0]}
    return FeatureSet(episode_id, stamp_ns, {k: np.asarray(v, float) for k, v in feats.items()})


def test_labels_join_before_and_after_observation():
    store = KnowledgeStore()
    store.add_label('e1', 'x')                      # label first
    assert store.add_observation(_fs('e1'), payload='m1')
    assert store.add_observation(_fs('e2'), payload='m2')
    store.add_label('e2', 'y')                      # label after
    assert store.add_observation(_fs('e3'), payload='m3')
    store.add_label('e9', 'z')                      # label of an episode not (yet) observed

    query = store.observations()
    assert [r.episode_id for r in query.records] == ['e1', 'e2', 'e3']
    assert query.labels == ['x', 'y', '']
    assert [r.payload for r in query.records] == ['m1', 'm2', 'm3']
    totals = store.totals()
    assert (totals.observations, totals.labelled, totals.pending_labels) == (3, 2, 1)


def test_duplicate_observation_keeps_first_and_is_counted():
    store = KnowledgeStore()
    assert store.add_observation(_fs('e1', f0=[1.0]), payload='first')
    assert not store.add_observation(_fs('e1', f0=[2.0]), payload='second')
    records = store.observations(['e1']).records
    assert [r.payload for r in records] == ['first']
    assert store.totals().duplicate_observations == 1


def test_conflicting_label_keeps_latest_and_is_counted():
    store = KnowledgeStore()
    store.add_observation(_fs('e1'))
    assert not store.add_label('e1', 'x')
    assert not store.add_label('e1', 'x')           # the same label again is no conflict
    assert store.add_label('e1', 'y')
    assert store.label('e1') == 'y'
    assert store.totals().label_conflicts == 1


@pytest.mark.parametrize('episode_id, label', [('', 'x'), ('e1', '')])
def test_empty_label_feedback_is_rejected(episode_id, label):
    with pytest.raises(ValueError):
        KnowledgeStore().add_label(episode_id, label)


def test_component_count_mismatch_is_rejected_without_learning_from_it():
    store = KnowledgeStore()
    store.add_observation(_fs('e1', f0=[1.0, 2.0]))
    with pytest.raises(ValueError, match='f0'):
        store.add_observation(_fs('e2', f0=[1.0], g=[1.0, 2.0, 3.0]))
    # 'g' was only in the rejected observation, so any size is still accepted for it.
    assert store.add_observation(_fs('e3', f0=[0.0, 0.0], g=[1.0]))
    assert store.feature_sizes() == {'f0': 2, 'g': 1}
    assert [r.episode_id for r in store.observations().records] == ['e1', 'e3']


def test_observation_queries():
    store = KnowledgeStore()
    for i in range(6):
        store.add_observation(_fs(f'e{i}'))
    for i in (1, 3, 4):
        store.add_label(f'e{i}', 'x')

    query = store.observations(['e4', 'e0', 'missing', 'e4'])
    assert [r.episode_id for r in query.records] == ['e0', 'e4']   # arrival order
    assert query.missing_episode_ids == ['missing']
    assert query.labels == ['', 'x']

    assert [r.episode_id for r in store.observations(labelled_only=True).records] == \
        ['e1', 'e3', 'e4']
    assert [r.episode_id for r in store.observations(['e0', 'e1'], labelled_only=True).records] \
        == ['e1']
    assert [r.episode_id for r in store.recent_observations(2).records] == ['e4', 'e5']
    assert [r.episode_id for r in store.observations(labelled_only=True, max_results=2).records] \
        == ['e3', 'e4']


def test_events_by_kind_and_plan():
    store = KnowledgeStore()
    store.add_event(EventKind.PLAN, 'p1', 'p1', payload='plan1')
    store.add_event('evidence', 'ev1', 'p1', payload='ev1')
    store.add_event('evidence', 'ev2', 'p2', payload='ev2')
    store.add_event('evidence', 'ev3', 'p1', payload='ev3')
    store.add_event(EventKind.LEARNING_OBJECTS, '4', payload='o4')

    assert [r.payload for r in store.events('evidence')] == ['ev1', 'ev2', 'ev3']
    assert [r.payload for r in store.events('evidence', plan_id='p1')] == ['ev1', 'ev3']
    assert [r.payload for r in store.events('evidence', max_results=1)] == ['ev3']
    assert store.events(EventKind.CANDIDATE) == []
    assert store.latest_event(EventKind.LEARNING_OBJECTS).record_id == '4'
    seqs = [r.seq for r in store.events('evidence')]
    assert seqs == sorted(seqs)
    assert store.totals().events['evidence'] == 3
    with pytest.raises(ValueError):
        store.add_event('no_such_kind', 'x')


def test_rejections_are_counted_and_bounded():
    store = KnowledgeStore(max_rejections_kept=2)
    for i in range(3):
        store.note_rejected(f'e{i}', 'bad')
    assert store.totals().rejected_observations == 3
    assert store.recent_rejections() == [('e1', 'bad'), ('e2', 'bad')]


def test_indexes_answer_as_a_scan_of_the_log_would():
    """Recall is answered from per-kind/per-plan indexes and running counts; they must agree
    with a scan over everything stored, whatever the order of labels and observations."""
    import numpy as np

    from tli_common.features import FeatureSet
    from tli_memory.store import EventKind, KnowledgeStore

    rng = np.random.default_rng(3)
    store = KnowledgeStore()
    log, labels, observed = [], {}, set()
    for i in range(600):
        kind = list(EventKind)[int(rng.integers(len(EventKind)))]
        plan = f'p{int(rng.integers(5))}' if rng.random() < 0.8 else ''
        log.append((kind, plan, store.add_event(kind, f'r{i}', plan, i)))
        episode = f'e{int(rng.integers(80))}'
        if rng.random() < 0.5:
            if store.add_observation(FeatureSet(episode, i, {'f': np.array([1.0])})):
                observed.add(episode)
        else:
            label = f'c{int(rng.integers(3))}'
            store.add_label(episode, label, i)
            labels[episode] = label
    for kind in EventKind:
        for plan in ('', 'p0', 'p3', 'nope'):
            expected = [r for k, p, r in log if k is kind and (not plan or p == plan)]
            assert store.events(kind, plan) == expected
            assert store.events(kind, plan, 3) == expected[-3:]
    totals = store.totals()
    assert totals.labelled == len(observed & set(labels))
    assert totals.pending_labels == len(set(labels) - observed)
    assert totals.events == {k.value: sum(e[0] is k for e in log) for k in EventKind}


# --- related records ---------------------------------------------------------------------------

def _related_store() -> KnowledgeStore:
    store = KnowledgeStore()
    store.add_observation(_fs('a', f0=[0.0], f1=[0.0, 0.0]), payload='A')
    store.add_observation(_fs('b', f0=[3.0], f1=[0.0, 4.0]), payload='B')
    store.add_observation(_fs('c', f0=[1.0], f1=[0.0, 0.0]), payload='C')
    store.add_observation(_fs('d', f0=[0.5]), payload='D')           # no f1
    store.add_label('a', 'x')
    store.add_label('b', 'y')
    store.add_label('d', 'x')
    return store


def test_related_by_shared_inputs_ranks_by_distance():
    store = _related_store()
    related = store.related(['f0', 'f1'], [1.0, 0.0, 0.0])
    assert [r.episode_id for r in related.observations] == ['c', 'a', 'b']   # d lacks f1
    assert related.distances == pytest.approx([0.0, 1.0, np.sqrt(4 + 16)])
    assert related.labels == ['', 'x', 'y']
    assert related.executions == []
    one = store.related(['f0'], [0.4])
    assert [r.episode_id for r in one.observations] == ['d', 'a', 'c', 'b']
    assert [r.episode_id for r in store.related(['f0'], [0.4], max_results=2).observations] \
        == ['d', 'a']


def test_related_matrix_follows_new_observations_and_labels():
    store = _related_store()
    assert len(store.related(['f1'], [0.0, 0.0]).observations) == 3
    store.add_observation(_fs('e', f0=[9.0], f1=[0.0, 0.5]))
    store.add_label('c', 'x')
    store.add_label('a', 'z')                                        # conflict: a is now z
    related = store.related(['f1'], [0.0, 0.0])
    assert [r.episode_id for r in related.observations] == ['a', 'c', 'e', 'b']
    by_label = store.related(['f1'], [0.0, 0.6], query_labels=['x'])
    assert [r.episode_id for r in by_label.observations] == ['c']      # d has no f1, a is z now
    assert by_label.distances == pytest.approx([0.6])


def test_related_by_shared_outputs():
    store = _related_store()
    related = store.related(query_labels=['x', 'y', 'never'])
    assert [r.episode_id for r in related.observations] == ['a', 'b', 'd']   # arrival order
    assert related.distances == [0.0, 0.0, 0.0]
    assert related.labels == ['x', 'y', 'x']
    assert [r.episode_id for r in store.related(query_labels=['x'], max_results=1).observations] \
        == ['d']
    ranked = store.related(['f0'], [0.4], query_labels=['x'])
    assert [r.episode_id for r in ranked.observations] == ['d', 'a']
    assert ranked.distances == pytest.approx([0.1, 0.4])


def _execution(goal: str, actions: tuple[str, ...]) -> dict:
    return {'goal': goal, 'actions': actions}


def test_related_executions_by_goal_and_action_subsequence():
    store = KnowledgeStore()
    for i, (goal, actions) in enumerate([('g1', ('a', 'b', 'c')), ('g2', ('a', 'c')),
                                         ('g1', ('c', 'a')), ('g1', ('a', 'x', 'c', 'b'))]):
        store.add_event(EventKind.EXECUTION, f'x{i}', 'r', payload=_execution(goal, actions))
    store.add_event(EventKind.PLAN, 'p', 'p', payload='not an execution')

    def ids(**query):
        related = store.related(goal_of=lambda p: p['goal'], actions_of=lambda p: p['actions'],
                                **query)
        assert related.observations == []
        return [r.record_id for r in related.executions]

    assert ids(goal='g1') == ['x0', 'x2', 'x3']
    assert ids(query_actions=['a', 'c']) == ['x0', 'x1', 'x3']
    assert ids(query_actions=['c', 'b']) == ['x3']
    assert ids(goal='g1', query_actions=['a', 'c']) == ['x0', 'x3']
    assert ids(goal='g1', max_results=2) == ['x2', 'x3']
    assert ids(goal='none') == []


@pytest.mark.parametrize('query, message', [
    ({}, 'empty'),
    ({'query_features': ['nope'], 'query_values': [1.0]}, 'unknown query feature'),
    ({'query_features': ['f1'], 'query_values': [1.0]}, 'need 2'),
    ({'query_features': ['f0', 'f0'], 'query_values': [1.0, 1.0]}, 'twice'),
    ({'query_features': ['f0'], 'query_values': [float('nan')]}, 'finite'),
    ({'query_values': [1.0]}, 'without query_features'),
    ({'goal': 'g'}, 'goal_of'),
])
def test_related_refuses_bad_queries(query, message):
    with pytest.raises(ValueError, match=message):
        _related_store().related(**query)


def test_related_ranking_matches_a_scan_for_many_observations():
    rng = np.random.default_rng(1)
    store = KnowledgeStore()
    values = rng.normal(size=(3000, 3))
    for i, row in enumerate(values):
        store.add_observation(_fs(f'e{i}', f0=row[:1], f1=row[1:]))
        if i == 1500:
            store.related(['f1', 'f0'], [0.0, 0.0, 0.0])     # cache built half way, then grown
    query = np.array([0.1, -0.2, 0.3])
    related = store.related(['f1', 'f0'], query, max_results=25)
    expected = np.linalg.norm(values[:, [1, 2, 0]] - query, axis=1)
    assert [r.episode_id for r in related.observations] == \
        [f'e{i}' for i in np.argsort(expected, kind='stable')[:25]]
    assert related.distances == pytest.approx(np.sort(expected)[:25])
