"""The outputs branch's widened scope (no ROS): which related history joins the pool."""

import asyncio

import numpy as np

from tli_common.features import FeatureSet
from tli_thinking import loop
from tli_thinking.evidence_preferences import ThinkingMemory
from tli_thinking.objects import LearningObjectSet, ModelRecord
from tli_thinking.outputs import OutputsEvaluation
from tli_thinking.port import OpenSetAnswer, SHARED_INPUTS


class HistoryPort:
    """K_t's related observations as memory answers them; M_t finds every one of them novel."""

    def __init__(self, history):
        self.history = history
        self.asked = []

    async def related_observations(self, features=(), rows=None, labels=(), max_results=0):
        return list(self.history)

    async def recognize_open(self, samples, model_id):
        self.asked.extend(s.episode_id for s in samples)
        ids = tuple(s.episode_id for s in samples)
        return OpenSetAnswer(model_id, ids, (False,) * len(ids), (5.0,) * len(ids), 1.0)

    def publish(self, record):
        pass

    def log(self, level, text):
        pass


def test_related_history_is_what_y_t_does_not_explain():
    objects = LearningObjectSet(revision=1, input_features=('f',), outputs=('a', 'b'),
                                model=ModelRecord('m1', 'random_forest', ('f',), ('a', 'b')))
    history = [FeatureSet('unlabelled', 1, {'f': np.array([5.0])}),
               FeatureSet('past-category', 2, {'f': np.array([5.1])}, 'category-7'),
               FeatureSet('known', 3, {'f': np.array([0.0])}, 'a'),
               FeatureSet('in-pool', 4, {'f': np.array([5.2])})]
    port = HistoryPort(history)
    core = loop.ThinkingCore(loop.Config(initial_features=('f',), seed=1), port,
                             ThinkingMemory(), objects)
    pool = {'in-pool': history[3]}
    ev = OutputsEvaluation([FeatureSet('k', 0, {'f': np.array([0.0])}, 'a')], dict(pool),
                           set(pool), set(pool))
    related = asyncio.run(core.outputs._related(ev, pool, SHARED_INPUTS))
    # a category a past problem verified is unexplained for a task started again from O_0;
    # a label of Y_t's is not, nor what the pool holds already
    assert [s.episode_id for s in related] == ['past-category', 'unlabelled']
    assert sorted(port.asked) == ['past-category', 'unlabelled']   # judged by M_t first
    assert all(not s.label for s in related)


def _group(members, instances):
    from tli_thinking.categories import Group
    return Group('g', tuple(members), tuple(instances), 1.0, 2, 1.0, 1.0)


def test_a_category_met_again_keeps_the_name_a_past_problem_verified():
    objects = LearningObjectSet(revision=1, input_features=('f',), outputs=('a', 'b'),
                                model=ModelRecord('m1', 'random_forest', ('f',), ('a', 'b')))
    history = [FeatureSet(f'past-{i}', i, {'f': np.array([5.0 + i / 10])}, 'category_7')
               for i in range(3)]
    port = HistoryPort(history)
    core = loop.ThinkingCore(loop.Config(initial_features=('f',), seed=1), port,
                             ThinkingMemory(), objects)
    pool = {'new-0': FeatureSet('new-0', 9, {'f': np.array([5.3])})}
    ev = OutputsEvaluation([FeatureSet('k', 0, {'f': np.array([0.0])}, 'a')], dict(pool),
                           set(pool), set(pool))
    asyncio.run(core.outputs._related(ev, pool, SHARED_INPUTS))
    outputs = core.outputs
    outputs.core.views = {'past-0-view': 'past-0'}     # two views of one instance count once
    # a group holding a past category's members keeps its name, however many new ones join
    assert outputs._name_of(_group(['past-0', 'past-0-view', 'new-0', 'new-1', 'new-2'],
                                   ['past-0', 'new-0', 'new-1', 'new-2']),
                            'category_9') == 'category_7'
    # two past categories: the one most instances carry (two views of one instance count once)
    outputs.past_labels.update({'other-0': 'category_6', 'other-1': 'category_6',
                                'other-2': 'category_6'})
    assert outputs._name_of(_group(['past-0', 'past-0-view', 'past-1', 'other-0', 'new-0'],
                                   ['past-0', 'past-1', 'other-0', 'new-0']),
                            'category_9') == 'category_7'
    assert outputs._name_of(_group(['past-0', 'past-0-view', 'other-0', 'other-1', 'other-2'],
                                   ['past-0', 'other-0', 'other-1', 'other-2']),
                            'category_9') == 'category_6'
    # nothing labelled before: a new name
    assert outputs._name_of(_group(['new-0', 'new-1'], ['new-0', 'new-1']),
                            'category_9') == 'category_9'
    # a name Y_t holds already is never reused for a new category
    core.objects = LearningObjectSet(revision=2, input_features=('f',),
                                     outputs=('a', 'b', 'category_6', 'category_7'),
                                     model=objects.model)
    assert outputs._name_of(_group(['past-0', 'past-1', 'other-0'],
                                   ['past-0', 'past-1', 'other-0']),
                            'category_9') == 'category_9'
