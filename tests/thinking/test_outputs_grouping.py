"""The outputs branch's D_t (no ROS): which unexplained views a category may be formed from."""

import asyncio

import numpy as np

from tli_common.features import FeatureSet
from tli_thinking import loop, vocabulary
from tli_thinking.categories import CategoryCriteria, screen_group
from tli_thinking.evidence_preferences import ThinkingMemory
from tli_thinking.objects import LearningObjectSet, ModelRecord
from tli_thinking.outputs import OutputsEvaluation, OutputsRetrieval
from tli_thinking.reasoning import COMPONENT_OUTPUTS, Need


class QuietPort:
    def log(self, level, text):
        pass


# unexplained (beyond the open-set threshold) but short of the grouping floor
JUST_BEYOND = (1.0 + CategoryCriteria().min_novelty) / 2


def _material(stray_novelty: float, related: tuple[str, ...] = (), regions=(),
              stray_at=None):
    """Three known classes, eight new instances (two views each, far outside the known ones)
    and one stray instance among them whose views are only just unexplained (``stray_at``:
    elsewhere than among them). ``regions``: the plan's past-category regions."""
    rng = np.random.default_rng(0)
    objects = LearningObjectSet(revision=1, input_features=('f',), outputs=('a', 'b', 'c'),
                                model=ModelRecord('m1', 'random_forest', ('f',),
                                                  ('a', 'b', 'c')))
    core = loop.ThinkingCore(loop.Config(initial_features=('f',), seed=1), QuietPort(),
                             ThinkingMemory(), objects)
    branch = core.outputs
    known = [FeatureSet(f'k{c}{i}', i, {'f': rng.normal([3.0 * c, 0.0], 0.3)}, label)
             for c, label in enumerate('abc') for i in range(10)]
    pool = {}
    for i in range(9):
        centre = [4.5, 4.0] if i < 8 or stray_at is None else stray_at
        for view in (0, 1):
            e = f'n{i}v{view}'
            pool[e] = FeatureSet(e, 100 + 2 * i + view, {'f': rng.normal(centre, 0.15)})
            branch.novelty[e] = 3.0 if i < 8 else stray_novelty
            branch.source_of[e] = 'before-plan' if i % 2 else 'world'
        branch.views[f'n{i}v1'] = f'n{i}v0'
    ev = OutputsEvaluation(known, dict(pool), set(pool), set(pool))
    need = Need(COMPONENT_OUTPUTS, 'unexplained_observations', '', 18.0, 6.0)
    retrieval = vocabulary.Retrieval(records=len(pool), related=related,
                               payload=OutputsRetrieval(space=('f',),
                                                        regions=list(regions)))
    plan = vocabulary.Plan('plan-1', None, need, source='f', retrieval=retrieval)
    evidence = vocabulary.Evidence(list(pool), len(pool), payload={'pool': pool,
                                                             'unexplained': set(pool)})
    return asyncio.run(branch.construct_data(plan, evidence, ev))


def test_a_view_just_beyond_the_threshold_joins_no_group():
    material = _material(stray_novelty=JUST_BEYOND)
    assert len(material.groups) == 1
    members = set(material.groups[0].members)
    assert members == {f'n{i}v{v}' for i in range(8) for v in (0, 1)}
    assert len(material.groups[0].instances) == 8


def test_a_view_clearly_outside_the_known_categories_does():
    material = _material(stray_novelty=2.0)
    assert {'n8v0', 'n8v1'} <= set(material.groups[0].members)


def test_a_group_of_related_history_alone_answers_no_need():
    """The same group, its instances all brought in by a widened scope (another task's kind):
    not a candidate; with one instance of the situation among them, it is."""
    history = tuple(f'n{i}v0' for i in range(9))
    assert _material(stray_novelty=JUST_BEYOND, related=history).groups == []
    material = _material(stray_novelty=JUST_BEYOND, related=history[1:])
    assert len(material.groups) == 1 and len(material.groups[0].instances) == 8


def test_a_stray_in_a_past_categorys_region_leaves_the_group_taken_from_it():
    """Past similar tasks: the pooled views in a past category's region are one group, but an
    instance that lies in the region's margin, far from the rest, is not of that kind."""
    region = [(np.array([4.5, 4.5]), 2.0)]
    material = _material(stray_novelty=3.0, regions=region, stray_at=[4.5, 5.8])
    assert len(material.groups) == 1
    group = material.groups[0]
    assert not {'n8v0', 'n8v1'} & set(group.members)
    # (the median moved a little towards the stray: one edge view of the kind left with it)
    assert len(group.instances) == 8
    assert all(c.passed for c in screen_group(group, CategoryCriteria()))
    # the same stray next to the rest stays in
    material = _material(stray_novelty=3.0, regions=region)
    assert {'n8v0', 'n8v1'} <= set(material.groups[0].members)
