"""The outputs branch's Verify (no ROS) when a group fails only what more observations settle:
another unlabelled batch with other views, the groups formed and verified again."""

import asyncio
import dataclasses

import numpy as np
import pytest

from tli_common.features import FeatureSet
from tli_thinking import loop, vocabulary
from tli_thinking.categories import CategoryCriteria
from tli_thinking.evidence_preferences import ThinkingMemory
from tli_thinking.objects import LearningObjectSet, ModelRecord
from tli_thinking.outputs import OutputsEvaluation, OutputsRetrieval
from tli_thinking.port import (Collected, EvidenceRecord, LearnAnswer, OpenSetAnswer, Request,
                               TRAIN, VerdictRecord, WORLD)
from tli_thinking.reasoning import COMPONENT_OUTPUTS, Need

NEW = np.array([4.5, 4.0])


class World:
    """Memory, a world whose every new unlabelled episode shows one more instance of an unseen
    kind (other views of it on request), M_t explaining none of them, and learning that
    recognises the new category only once it trains on `enough` of its instances (a check
    split holds out 30 % of them: 4 of 6 train, 7 of 10)."""

    def __init__(self, enough: int) -> None:
        self.rng = np.random.default_rng(0)
        self.enough = enough
        self.memory: dict[str, FeatureSet] = {}
        self.published: list = []
        self.collected: list[tuple[int, tuple[str, ...]]] = []
        self.count = 0
        self.specs: list = []
        self.shown_again: dict[str, str] = {}   # other view -> the episode it shows again
        self.swallow = False   # a candidate's detector explains the other unknowns as known

    def _new(self, centre=NEW) -> FeatureSet:
        self.count += 1
        e = f'w{self.count:03d}'
        self.memory[e] = FeatureSet(e, 1000 + self.count,
                                    {'f': centre + self.rng.normal(0.0, 0.15, 2)})
        return self.memory[e]

    async def collect_episodes(self, count, labelled, revisit_ids=()):
        assert not labelled
        self.collected.append((count, tuple(revisit_ids)))
        if revisit_ids:
            made = {self._new().episode_id: first for first in revisit_ids}
            self.shown_again.update(made)
            return Collected(tuple(made), made, len(made))
        return Collected(tuple(self._new().episode_id for _ in range(count)), {}, count)

    async def observations(self, episode_ids=(), labelled_only=False, max_results=0):
        return [self.memory[e] for e in episode_ids if e in self.memory]

    async def recognize_open(self, samples, model_id):
        return OpenSetAnswer(model_id, tuple(s.episode_id for s in samples),
                             tuple(False for _ in samples), tuple(3.0 for _ in samples), 1.0)

    async def learn(self, spec):
        self.specs.append(spec)
        new = {e for e in spec.train_ids if e in spec.assigned}
        knows = len(new) >= 2 * self.enough            # two views per instance
        predictions = tuple((spec.assigned[e] if knows else 'a') if e in spec.assigned
                            or e.startswith(('n', 'w')) else self.memory[e].label
                            for e in spec.check_ids)
        # a model with its open-set detector (not one of Verify's splits): does it explain
        # what it was not trained on? `swallow` says
        explained = () if spec.predictions_only else tuple(
            self.swallow and e not in spec.assigned for e in spec.check_ids)
        return LearnAnswer(ModelRecord('m2', 'random_forest', spec.features, ()),
                           spec.check_ids, predictions, explained=explained)

    def publish(self, record):
        self.published.append(record)

    async def wait_labelled(self, episode_ids):
        pass

    def log(self, level, text):
        pass


OTHER = np.array([-4.0, 4.0])


def _verify(world: World, instances: int, extensions: int, batch: int = 4, others: int = 0,
            split: int = 0, disputes: int = 0, link_share: float = 0.25, odd: int = 0,
            odd_views: bool = False, view_variations: bool = False):
    """Three known classes and `instances` instances (two views each) of the new kind at hand,
    `others` of another odd kind that only one evidence batch holds (the last `split` of the
    new kind's instances show their second view with those, the first `odd` of them a second
    view far from everything, each somewhere else); Verify of the first candidate."""
    objects = LearningObjectSet(revision=1, input_features=('f',), outputs=('a', 'b', 'c'),
                                model=ModelRecord('m1', 'random_forest', ('f',),
                                                  ('a', 'b', 'c')))
    core = loop.ThinkingCore(loop.Config(initial_features=('f',), seed=1,
                                         category_extensions=extensions,
                                         category_dispute_views=disputes,
                                         category_odd_views=odd_views,
                                         view_variations=view_variations,
                                         category=CategoryCriteria(link_share=link_share)),
                             world,
                             ThinkingMemory(), objects)
    branch = core.outputs
    world.branch = branch
    rng = np.random.default_rng(1)
    known = [FeatureSet(f'k{c}{i}', i, {'f': rng.normal([3.0 * c, 0.0], 0.3)}, label)
             for c, label in enumerate('abc') for i in range(10)]
    world.memory.update({s.episode_id: s for s in known})
    pool = {}
    for i in range(instances):
        for view in (0, 1):
            e = f'n{i}v{view}'
            centre = OTHER if view and i >= instances - split else NEW
            if view and i < odd:
                centre = NEW + np.array([12.0 * (i + 1), -6.0 * (i + 1)])
            pool[e] = FeatureSet(e, 100 + 2 * i + view, {'f': centre + rng.normal(0.0, 0.15, 2)})
            world.memory[e] = pool[e]
            branch.novelty[e] = 3.0
            branch.source_of[e] = 'before-plan' if i % 2 else 'world'
        branch.views[f'n{i}v1'] = f'n{i}v0'
    for i in range(others):
        for view in (0, 1):
            e = f'o{i}v{view}'
            pool[e] = FeatureSet(e, 200 + 2 * i + view, {'f': OTHER + rng.normal(0.0, 0.15, 2)})
            world.memory[e] = pool[e]
            branch.novelty[e] = 3.0
            branch.source_of[e] = 'world'
        branch.views[f'o{i}v1'] = f'o{i}v0'
    ev = OutputsEvaluation(known, dict(pool), set(pool), set(pool))
    need = Need(COMPONENT_OUTPUTS, 'unexplained_observations', '', 2.0 * instances, 6.0)
    retrieval = vocabulary.Retrieval(records=len(pool), payload=OutputsRetrieval(space=('f',)))
    plan = vocabulary.Plan('plan-1', None, need, source='f', retrieval=retrieval,
                     requests=(Request(WORLD, batch, TRAIN, 'more unlabelled episodes'),))
    evidence = vocabulary.Evidence(['plan-1-train'], len(pool),
                             payload={'pool': dict(pool), 'unexplained': set(pool)})

    async def go(update=None):
        """Verify; with `update` (called with the candidate first), UpdateObject too."""
        material = await branch.construct_data(plan, evidence, ev)
        candidate = await branch.learn(plan, material)
        verdict = await loop.verify(core, branch, plan, candidate, material)
        if update is not None:
            update(candidate)
            await branch.update_object(plan, candidate, material, verdict)
        return verdict, candidate, material
    return go, plan


def _records(world, kind):
    return [r for r in world.published if isinstance(r, kind)]


def test_a_group_failing_only_recall_is_verified_again_on_a_grown_pool():
    world = World(enough=6)
    go, plan = _verify(world, instances=6, extensions=1)
    verdict, candidate, material = asyncio.run(go())
    assert verdict.accepted, verdict.reason
    # one more unlabelled batch and another view of each of its episodes
    assert world.collected[0] == (4, ()) and len(world.collected[1][1]) == 4
    evidence = [r.evidence_id for r in _records(world, EvidenceRecord)]
    assert evidence == ['plan-1-train-2', 'plan-1-views-2']
    assert material.evidence_ids == ('plan-1-train', 'plan-1-train-2', 'plan-1-views-2')
    # the first group's rejection is on record; the accepted one is regrouped on all ten
    rejected = _records(world, VerdictRecord)
    assert len(rejected) == 1 and not rejected[0].verdict.accepted
    assert {c.name for c in rejected[0].verdict.criteria if not c.passed} == {'new_recall'}
    assert '-x2-' in candidate.candidate_id and len(candidate.payload[2].instances) == 10


def test_any_group_that_more_evidence_may_settle_is_extended_not_only_the_last():
    """The largest group fails only recall, the last one fails on its evidence sources (more
    of the same does not make a kind recur in another source): the pool still grows."""
    world = World(enough=6)
    go, _ = _verify(world, instances=6, extensions=1, others=5)
    verdict, candidate, material = asyncio.run(go())
    assert verdict.accepted, verdict.reason
    rejected = [r.verdict for r in _records(world, VerdictRecord)]
    assert [sorted(c.name for c in v.criteria if not c.passed) for v in rejected] == \
        [['new_recall'], ['evidence_sources', 'instances']]
    assert len(candidate.payload[2].instances) == 10


@pytest.mark.parametrize('extensions, enough', [(0, 6), (1, 20)])
def test_without_extensions_or_when_more_does_not_settle_it_the_group_is_rejected(extensions,
                                                                                  enough):
    world = World(enough=enough)
    go, _ = _verify(world, instances=6, extensions=extensions)
    verdict, _, _ = asyncio.run(go())
    assert not verdict.accepted and 'new_recall' in verdict.reason
    assert len(world.collected) == 2 * extensions


def test_too_few_instances_alone_is_left_to_a_wider_scope():
    world = World(enough=1)
    go, _ = _verify(world, instances=5, extensions=1)
    verdict, _, _ = asyncio.run(go())
    assert not verdict.accepted and verdict.inconclusive
    assert [c.name for c in verdict.criteria if not c.passed] == ['instances']
    assert world.collected == []


def test_a_group_disputed_by_some_instances_views_looks_at_them_once_more():
    """Three of eight instances show their second view in another odd kind's cluster (with
    the pose link off: clusters are never joined): view consistency below 0.8. Thinking looks at
    those three once more, not at new unlabelled episodes; the third views fall with the
    kind, which is then consistent and accepted."""
    world = World(enough=1)
    go, _ = _verify(world, instances=8, extensions=0, others=6, split=3, link_share=0.0,
                    disputes=1)
    verdict, candidate, _ = asyncio.run(go())
    assert verdict.accepted, verdict.reason
    # the disputed ones (a split view the clustering leaves in no cluster does not dispute)
    [(count, again)] = world.collected                              # no new batch
    assert count == len(again) >= 2 and set(again) <= {'n5v0', 'n6v0', 'n7v0'}
    rejected = [r.verdict for r in _records(world, VerdictRecord)]
    failed = {c.name: c.value for c in rejected[0].criteria if not c.passed}
    assert set(failed) == {'view_consistency'}
    assert failed['view_consistency'] == pytest.approx(1 - len(again) / 8)
    group = candidate.payload[2]
    assert len(group.instances) == 8 and group.view_consistency == 1.0 and not group.disputed
    assert [r.evidence_id for r in _records(world, EvidenceRecord)] == ['plan-1-views-2']


def test_without_dispute_views_a_disputed_group_is_rejected():
    world = World(enough=1)
    go, _ = _verify(world, instances=8, extensions=1, others=6, split=3, link_share=0.0,
                    disputes=0)
    verdict, _, _ = asyncio.run(go())
    assert not verdict.accepted and 'view_consistency' in verdict.reason
    assert world.collected == []


def test_the_category_is_learnt_from_one_view_per_instance_and_pose():
    """UpdateObject's training data: each instance's first view (its second is a twin in the
    same look; an odd view, in no cluster, is left out); with the group in two poses, one view
    per instance in each."""
    world = World(enough=1)
    go, _ = _verify(world, instances=8, extensions=0, odd=2)
    verdict, candidate, _ = asyncio.run(go(update=lambda candidate: None))
    assert verdict.accepted, verdict.reason
    assert {'n0v1', 'n1v1'}.isdisjoint(candidate.payload[2].members)
    assert set(world.specs[-1].assigned) == {f'n{i}v0' for i in range(8)}

    def two_looks(candidate):    # as if the second views were another look of the kind
        name, groups, group = candidate.payload
        poses = (tuple(e for e in group.members if e.endswith('v0')),
                 tuple(e for e in group.members if e.endswith('v1')))
        candidate.payload = (name, groups, dataclasses.replace(group, poses=poses))

    world = World(enough=1)
    go, _ = _verify(world, instances=8, extensions=0)
    verdict, _, _ = asyncio.run(go(update=two_looks))
    assert verdict.accepted, verdict.reason
    assert set(world.specs[-1].assigned) == {f'n{i}v{v}' for i in range(8) for v in (0, 1)}


@pytest.mark.parametrize('odd_views', [False, True])
def test_a_new_category_learns_its_odd_views_beside_other_views_of_the_known(odd_views):
    """Two of eight instances show their second view far from everything (an odd view, in no
    group). With `category_odd_views` the category learns them too, and the known categories
    another view of each labelled episode, collected once before the first group is learnt
    and labelled as the episode it shows again, in Verify's two models and in UpdateObject's;
    without it neither."""
    world = World(enough=1)
    go, _ = _verify(world, instances=8, extensions=0, odd=2, odd_views=odd_views)
    verdict, candidate, material = asyncio.run(go(update=lambda c: None))
    assert verdict.accepted, verdict.reason
    name, _, group = candidate.payload
    assert not {'n0v1', 'n1v1'} & set(group.members)          # the odd views are in no group
    known = sorted(f'k{c}{i}' for c in range(3) for i in range(10))
    viewed = [ids for _, ids in world.collected if ids and ids[0].startswith('k')]
    final = world.specs[-1]
    assert final.publish
    if not odd_views:
        assert viewed == [] and not {'n0v1', 'n1v1'} & set(final.train_ids)
        assert all(set(s.assigned.values()) <= {name} for s in world.specs)
        return
    assert viewed == [tuple(known)]                          # once, for every labelled one
    views = material.known_views                             # other view -> its label
    assert len(views) == len(known)
    assert all(views[e] == world.memory[world.shown_again[e]].label for e in views)
    # UpdateObject: the odd views as the category's, the known views as their episode's label
    assert final.assigned['n0v1'] == name and final.assigned['n1v1'] == name
    for e, label in views.items():
        assert final.assigned[e] == label and e in final.train_ids
    # Verify: the current objects' model and the candidate both learn the known views, each
    # on the same side of the split as the episode it shows again
    splits = [s for s in world.specs if s.predictions_only]
    assert len(splits) >= 2
    for spec in splits:
        train, check = set(spec.train_ids), set(spec.check_ids)
        for e, label in views.items():
            first = world.shown_again[e]
            assert (e in train) == (first in train) and (e in check) == (first in check)
            assert spec.assigned[e] == label


@pytest.mark.parametrize('swallow', [False, True])
def test_a_category_whose_model_explains_another_unknown_kind_as_known_is_rejected(swallow):
    """Another odd kind is in the pool too. Before a group is accepted, a candidate model
    with its open-set detector judges the other kind's views, held out: when it explains
    them as a known category (the known categories grew over them), the group is rejected."""
    world = World(enough=1)
    world.swallow = swallow
    go, _ = _verify(world, instances=8, extensions=0, others=6)
    verdict, candidate, _ = asyncio.run(go())
    judged = [s for s in world.specs if not s.predictions_only]
    assert judged, 'no candidate model was judged on the other unknowns'
    first = judged[0]
    assert sorted(first.check_ids) == sorted(f'o{i}v{v}' for i in range(6) for v in (0, 1))
    assert not set(first.check_ids) & set(first.train_ids)
    looks = [r.verdict for r in _records(world, VerdictRecord)] + [verdict]
    kept = [next(c for c in v.criteria if c.name == 'unknown_kept') for v in looks
            if any(c.name == 'unknown_kept' for c in v.criteria)]
    if swallow:
        assert not verdict.accepted
        assert kept and all(c.value == 1.0 and not c.passed for c in kept)
    else:
        assert verdict.accepted, verdict.reason
        assert kept[-1].value == 0.0 and kept[-1].passed


def test_after_a_category_what_the_problem_rejected_beside_it_is_a_need_again():
    """A larger group of another odd kind, seen in one evidence source only, is rejected
    first; the new kind's group is accepted. What the rejected group held was judged with the
    M_t the category changes: it is not examined once the problem closes, so the next
    evaluation with the new M_t can make it a need again; the accepted members are, and so
    are the views in no group (two odd second views)."""
    world = World(enough=1)
    go, _ = _verify(world, instances=8, extensions=0, others=10, odd=2)
    verdict, candidate, _ = asyncio.run(go(update=lambda c: None))
    assert verdict.accepted, verdict.reason
    rejected = [r.verdict for r in _records(world, VerdictRecord)]
    assert [sorted(c.name for c in v.criteria if not c.passed) for v in rejected] == \
        [['evidence_sources']]
    branch = world.branch
    branch.closed(None)
    others = {f'o{i}v{v}' for i in range(10) for v in (0, 1)}
    assert set(candidate.payload[2].members) <= branch.examined
    assert {'n0v1', 'n1v1'} <= branch.examined
    assert not others & branch.examined


@pytest.mark.parametrize('view_variations', [False, True])
def test_with_view_variations_every_model_learns_the_pairs_seen_but_none_it_is_checked_on(
        view_variations):
    """With `view_variations` every Learn of the output problem (both sides of each
    of Verify's splits, the swallow check and the updated M_t) names the pairs of views of one
    object thinking has seen, (episode, other view), except the pairs with a view the model is
    checked on; without it, none."""
    world = World(enough=3)
    go, plan = _verify(world, instances=6, extensions=0, view_variations=view_variations)
    verdict, candidate, material = asyncio.run(go(update=lambda c: None))
    assert verdict.accepted, verdict.reason
    seen = {(b, a) for a, b in world.branch.views.items()}
    assert len(seen) == 6
    splits = [s for s in world.specs if s.predictions_only]
    others = [s for s in world.specs if not s.predictions_only]
    assert splits and others
    if not view_variations:
        assert all(spec.view_pairs == () for spec in world.specs)
        return
    # a split's known side and its candidate learn the same variations, none from a view of
    # the split's check side (the candidate's check ids: the known side's and the members')
    for known_side, candidate_side in zip(splits[0::2], splits[1::2], strict=True):
        checked = set(candidate_side.check_ids)
        assert set(known_side.check_ids) < checked
        expected = {p for p in seen if not checked & set(p)}
        assert set(known_side.view_pairs) == set(candidate_side.view_pairs) == expected
    assert any(len(s.view_pairs) < len(seen) for s in splits)   # some were checked on
    for spec in others:
        assert set(spec.view_pairs) == {p for p in seen if not set(spec.check_ids) & set(p)}
    assert others[-1].select_model_type and set(others[-1].view_pairs) == seen
