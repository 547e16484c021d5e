"""The outputs branch's widened scope (no ROS): which related history joins the pool."""

import asyncio

import numpy as np

from tli_common.features import FeatureSet
from tli_thinking import loop
from tli_thinking.evidence_policy import ThinkingMemory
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
