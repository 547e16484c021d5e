"""Category formation in the thinking core (no ROS): persistence, grouping, verification."""

import dataclasses

import numpy as np
import pytest

from sklearn.preprocessing import StandardScaler

from tli_thinking.categories import (category_name, category_verdict, CategoryCriteria,
                                     Criterion, find_groups, GroupSpace, instance_keys,
                                     instance_splits, known_spread, random_groups,
                                     reference_inliers, screen_group, split_persistent)
from tli_thinking.reasoning import COMPONENT_OUTPUTS, identify_output_need

KNOWN = {'k0': np.zeros(4), 'k1': np.r_[6.0, 0, 0, 0], 'k2': np.r_[0, 6.0, 0, 0]}


def reference(rng, n=15):
    X = np.vstack([rng.normal(c, 0.5, size=(n, 4)) for c in KNOWN.values()])
    return X, np.repeat(list(KNOWN), n).tolist()


def pool_with_views(rng, centre, count, spread, prefix, jitter=0.1):
    """count instances, each seen twice (the second view close to the first)."""
    pool, views = {}, {}
    for i in range(count):
        x = rng.normal(centre, spread)
        first, again = f'{prefix}{i}', f'{prefix}{i}-view'
        pool[first] = x
        pool[again] = x + rng.normal(0.0, jitter, size=x.shape)
        views[again] = first
    return pool, views


def test_split_persistent_drops_transient_episodes():
    views = {'a2': 'a1', 'b2': 'b1', 'c2': 'c1'}
    unexplained = {'a1', 'a2', 'b1', 'c2', 'd1'}
    persistent, transient = split_persistent(unexplained, views)
    assert persistent == ['a1', 'a2']
    assert transient == ['b1', 'c2']   # d1 has no other view yet: undecided


def test_instance_keys_follow_chains_of_views():
    keys = instance_keys(['a', 'b', 'c', 'x'], {'b': 'a', 'c': 'b'})
    assert keys == {'a': 'a', 'b': 'a', 'c': 'a', 'x': 'x'}


def test_a_compact_recurring_group_is_found_and_distractors_are_not():
    rng = np.random.default_rng(3)
    X, y = reference(rng)
    novel, views = pool_with_views(rng, np.r_[0, 0, 6.0, 0], 10, 0.5, 'n')
    clutter, clutter_views = pool_with_views(rng, np.zeros(4), 6, 8.0, 'd')
    pool = {**novel, **clutter}
    views = {**views, **clutter_views}
    source = {f'n{i}': ('before' if i < 5 else 'batch') for i in range(10)}
    source.update({f'd{i}': 'before' for i in range(6)})
    criteria = CategoryCriteria()
    groups = find_groups(pool, X, y, views, source, criteria, seed=0)
    passing = [g for g in groups if all(c.passed for c in screen_group(g, criteria))]
    assert len(passing) == 1
    group = passing[0]
    assert set(group.members) == set(novel)
    assert group.view_consistency == 1.0 and group.sources == 2
    assert group.stability >= 0.9


def test_an_odd_view_in_no_cluster_does_not_count_against_its_instance():
    """A glitched frame (a colour cast) of some instances lies far from their kind and from
    everything else: it is odd itself and says nothing of where the kind lies. The group
    stays consistent; the same instances seen in another cluster would not be."""
    rng = np.random.default_rng(8)
    X, y = reference(rng)
    novel, views = pool_with_views(rng, np.r_[0, 0, 6.0, 0], 10, 0.5, 'n')
    glitched = [again for again, first in sorted(views.items())][:4]
    for k, e in enumerate(glitched):     # each cast a different way: no cluster of their own
        novel[e] = novel[views[e]] + 9.0 * np.eye(4)[k]
    source = {e: ('before' if int(e[1]) % 2 else 'batch') for e in novel}
    criteria = CategoryCriteria()
    groups = find_groups(novel, X, y, views, source, criteria, seed=0)
    assert len(groups) == 1 and not set(glitched) & set(groups[0].members)
    assert groups[0].view_consistency == 1.0 and len(groups[0].instances) == 10
    assert all(c.passed for c in screen_group(groups[0], criteria))
    # the four views together with another instance's two: a cluster, which splits them
    for e in glitched:
        novel[e] = np.r_[6.0, 0, 0, 0] + rng.normal(0, 0.3, 4)
    extra, extra_views = pool_with_views(rng, np.r_[6.0, 0, 0, 0], 1, 0.3, 'x')
    novel.update(extra)
    views.update(extra_views)
    source.update({e: 'batch' for e in extra})
    unlinked = dataclasses.replace(criteria, link_share=0.0)
    groups = find_groups(novel, X, y, views, source, unlinked, seed=0)
    kind = max(groups, key=lambda g: len(g.instances))
    assert kind.view_consistency == 0.6
    # linked by their instances (the default), that cluster is a second look of the kind
    groups = find_groups(novel, X, y, views, source, criteria, seed=0)
    assert len(groups) == 1 and len(groups[0].poses) == 2
    assert groups[0].view_consistency == 1.0


@pytest.mark.parametrize('seed', range(5))
def test_odd_labelled_views_do_not_widen_the_known_spread(seed):
    """A labelled view of each class with a colour cast (its first feature eight class widths
    off) would widen the known spread, the unit of every grouping distance, by about half;
    the grouping space is standardised and measured without them."""
    rng = np.random.default_rng(seed)
    centres = [np.zeros(4), np.r_[6.0, 0, 6.0, 0], np.r_[0, 6.0, 0, 6.0]]
    X = np.vstack([rng.normal(c, 0.5, size=(15, 4)) for c in centres])
    y = np.repeat(['k0', 'k1', 'k2'], 15)
    cast = X.copy()
    cast[[0, 15, 30], 0] += 4.0
    plain = known_spread(StandardScaler().fit_transform(cast), y)   # every labelled view
    clean = GroupSpace({}, X, y).typical
    assert plain > 1.2 * clean
    assert GroupSpace({}, cast, y).typical == pytest.approx(clean, rel=0.1)
    inliers = reference_inliers(StandardScaler().fit_transform(cast), y)
    masked = set(np.flatnonzero(~inliers).tolist())
    assert masked <= {0, 15, 30} and len(masked) >= 2   # (a cast short of the median's 3.5x
                                                        # widths stays)


def test_compact_classes_keep_every_labelled_view():
    for seed in range(20):
        rng = np.random.default_rng(seed)
        X = rng.normal(0.0, 1.0, size=(45, 10))
        y = np.repeat(['a', 'b', 'c'], 15)
        assert reference_inliers(X, y).all()


def test_a_group_seen_in_one_evidence_source_only_fails_screening():
    rng = np.random.default_rng(4)
    X, y = reference(rng)
    novel, views = pool_with_views(rng, np.r_[0, 0, 6.0, 0], 10, 0.5, 'n')
    groups = find_groups(novel, X, y, views, {f'n{i}': 'before' for i in range(10)},
                         CategoryCriteria(), seed=0)
    assert len(groups) == 1
    failed = {c.name for c in screen_group(groups[0], CategoryCriteria()) if not c.passed}
    assert failed == {'evidence_sources'}


def test_scattered_noise_never_passes_screening():
    rng = np.random.default_rng(5)
    X, y = reference(rng)
    for seed in range(5):
        clutter, views = pool_with_views(np.random.default_rng(seed), np.zeros(4), 12, 8.0, 'd')
        source = {f'd{i}': ('before' if i % 2 else 'batch') for i in range(12)}
        groups = find_groups(clutter, X, y, views, source, CategoryCriteria(), seed=seed)
        assert not [g for g in groups
                    if all(c.passed for c in screen_group(g, CategoryCriteria()))]


def two_pose_pool(rng, count, prefix, poses=(np.r_[0, 0, 6.0, 0], np.r_[0, 0, 0, 6.0])):
    """count instances of a kind with two looks: each view shows one of them at random (a
    capsule on its side or standing), so an instance's two views may look unlike each other."""
    pool, views = {}, {}
    for i in range(count):
        first, again = f'{prefix}{i}', f'{prefix}{i}-view'
        for name in (first, again):
            pool[name] = rng.normal(poses[int(rng.integers(2))], 0.5)
        views[again] = first
    return pool, views


def test_a_kind_whose_look_depends_on_its_pose_forms_one_group():
    """Its two looks are two clusters; the instances seen both ways link them into one group
    whose views are consistent and whose spread is judged within each look."""
    rng = np.random.default_rng(6)
    X, y = reference(rng)
    novel, views = two_pose_pool(rng, 12, 'n')
    source = {f'n{i}': ('before' if i % 2 else 'batch') for i in range(12)}
    criteria = CategoryCriteria(link_share=0.25)
    groups = find_groups(novel, X, y, views, source, criteria, seed=0)
    # every view but a stray or two (a view in a cluster of its own is noise, in no group)
    assert len(groups) == 1 and len(set(novel) - set(groups[0].members)) <= 2
    assert groups[0].view_consistency == 1.0
    assert groups[0].stability >= criteria.min_stability
    assert all(c.passed for c in screen_group(groups[0], criteria))
    assert CategoryCriteria().link_share == criteria.link_share      # the default
    # without the links the same views are two groups, neither consistent
    unlinked = find_groups(novel, X, y, views, source, CategoryCriteria(link_share=0.0), seed=0)
    assert len(unlinked) == 2
    assert max(g.view_consistency for g in unlinked) < CategoryCriteria().min_view_consistency


def test_clusters_join_only_when_their_instances_say_so():
    from tli_thinking.categories import link_views
    labels = np.array([0, 0, 0, 0, 1, 1, 1, 1, 2])
    # clusters 0 and 1 share instances a and b (half of the smaller); 2 shares none
    keys = ['a', 'b', 'c', 'd', 'a', 'b', 'e', 'f', 'g']
    assert link_views(labels, keys, 0.5).tolist() == [0, 0, 0, 0, 0, 0, 0, 0, 2]
    # one shared instance of four is not enough
    keys = ['a', 'b', 'c', 'd', 'a', 'x', 'e', 'f', 'g']
    assert link_views(labels, keys, 0.5).tolist() == labels.tolist()
    # a lone view (a glitched frame, say) joins no cluster, even one holding its instance
    keys = ['a', 'b', 'c', 'd', 'e', 'f', 'g', 'h', 'c']
    assert link_views(labels, keys, 0.5, min_pose=2).tolist() == labels.tolist()


def test_instance_splits_keep_the_views_of_an_instance_together():
    known_ids = [f'k{i}' for i in range(30)]
    known_labels = ['a', 'b', 'c'] * 10
    instances = {f'n{i}': [f'n{i}', f'n{i}-view'] for i in range(10)}
    splits = instance_splits(known_ids, known_labels, instances, 5, 0.3, seed=0)
    assert len(splits) == 5
    for train, check in splits:
        assert not set(train) & set(check)
        for views in instances.values():
            assert set(views) <= set(train) or set(views) <= set(check)
        assert any(e.startswith('n') for e in check) and any(e.startswith('n') for e in train)
    assert splits == instance_splits(known_ids, known_labels, instances, 5, 0.3, seed=0)


def test_verdict_rejects_forgetting_and_poor_recall():
    criteria = CategoryCriteria()
    ok = [Criterion('instances', 8, 6, True)]
    good = category_verdict(ok, [1.0, 0.95], [0.98, 1.0], [0.98, 1.0], criteria)
    assert good.accepted
    forgets = category_verdict(ok, [1.0, 1.0], [1.0, 1.0], [0.9, 0.95], criteria)
    assert not forgets.accepted and 'forgetting' in forgets.reason
    poor = category_verdict(ok, [0.5, 0.6], [1.0, 1.0], [1.0, 1.0], criteria)
    assert not poor.accepted and 'new_recall' in poor.reason
    unscreened = category_verdict([Criterion('stability', 0.3, 0.75, False)], [], [], [],
                                  criteria)
    assert not unscreened.accepted and 'stability' in unscreened.reason
    assert not category_verdict(ok, [], [], [], criteria).accepted


def test_generated_names_are_new():
    assert category_name(['a', 'b', 'c']) == 'category_4'
    assert category_name(['a', 'category_2']) == 'category_3'
    assert category_name(['category_2', 'category_3']) == 'category_4'


def test_random_groups_are_seeded_random_decisions_among_first_look_candidates():
    rng = np.random.default_rng(0)
    X, y = reference(rng)
    novel, _ = pool_with_views(rng, np.r_[0, 0, 6.0, 0], 6, 0.5, 'n')
    odd = {f'd{i}': rng.normal(0.0, 8.0, size=4) for i in range(3)}
    pool = {**novel, **odd}
    draws = [random_groups(pool, X, y, np.random.default_rng(s), CategoryCriteria())
             for s in range(40)]
    assert draws == [random_groups(pool, X, y, np.random.default_rng(s), CategoryCriteria())
                     for s in range(40)]
    created = [d[0] for d in draws if d]
    assert 10 < len(created) < 30                     # a coin decides whether to create
    assert all(len(d) <= 1 for d in draws)
    whole_group = [g for g in created if set(g) == set(novel)]
    singles = [g for g in created if len(g) == 1]     # one odd observation can become one
    assert whole_group and singles and len(whole_group) + len(singles) == len(created)
    assert random_groups({}, X, y, np.random.default_rng(0), CategoryCriteria()) == []


def test_output_need_needs_more_than_one_odd_observation():
    assert identify_output_need(1, 1, 50, ['a'], 3) is None
    assert identify_output_need(9, 2, 50, ['a'], 3) is None    # the rest was examined
    need = identify_output_need(9, 5, 50, ['a', 'b'], 3)
    assert need.component == COMPONENT_OUTPUTS and 'not explained' in need.description
    assert need.score == pytest.approx(1 - 9 / 50)
