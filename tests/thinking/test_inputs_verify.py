"""The inputs branch's verification with a widened scope (no ROS): related history trains, the
situation's own records judge."""

import asyncio

import numpy as np

from tli_common.features import FeatureSet
from tli_learning.learner import construct_data, train_model
from tli_thinking import loop
from tli_thinking.evidence_policy import ThinkingMemory
from tli_thinking.inputs import InputsMaterial
from tli_thinking.objects import LearningObjectSet, ModelRecord
from tli_thinking.port import LearnAnswer
from tli_thinking.reasoning import COMPONENT_INPUTS, Need, Protocol


class LearnPort:
    """Learning's core on an in-memory K_t; remembers which episodes each Learn checked on."""

    def __init__(self, sets):
        self.memory = {s.episode_id: s for s in sets}
        self.checked: list[tuple[set, set]] = []

    async def learn(self, spec):
        self.checked.append((set(spec.train_ids), set(spec.check_ids)))
        train = construct_data([self.memory[e] for e in spec.train_ids], spec.features)
        model = train_model(train, 'logistic', spec.seed, prefix=spec.candidate_id or 'm')
        check = construct_data([self.memory[e] for e in spec.check_ids], spec.features,
                               require_label=False)
        predictions = model.predict_matrix(check.X)[0] if len(check) else []
        record = ModelRecord(model.model_id, 'logistic', tuple(spec.features),
                             tuple(model.classes_), float('nan'), len(train))
        return LearnAnswer(record, tuple(check.episode_ids), tuple(predictions), float('nan'),
                           (), np.zeros((0, 0)))

    def publish(self, record):
        pass

    def log(self, level, text):
        pass


def _world(rng, prefix, n, texture_tells):
    """Two classes a weak feature half separates; texture tells them apart only in one world."""
    out = []
    for i in range(n):
        k = i % 2
        texture = 3.0 * k + rng.normal(0, 0.2) if texture_tells else rng.normal(0, 1)
        out.append(FeatureSet(f'{prefix}-{i:03d}', i, {
            'weak': np.array([k + rng.normal(0, 1.5)]), 'texture': np.array([texture])},
            'ab'[k]))
    return out


def _verify(own, history, holdout):
    port = LearnPort(own + history + holdout)
    objects = LearningObjectSet(revision=1, input_features=('weak',), outputs=('a', 'b'),
                                model=ModelRecord('m0', 'logistic', ('weak',), ('a', 'b')))
    core = loop.ThinkingCore(loop.Config(initial_features=('weak',), seed=3,
                                         protocol=Protocol(repeats=5)),
                             port, ThinkingMemory(), objects)
    pool = own + history
    material = InputsMaterial([s.episode_id for s in pool], [s.label for s in pool],
                              [s.episode_id for s in holdout],
                              {s.episode_id: s.label for s in pool + holdout}, ('texture',),
                              True, (), frozenset(s.episode_id for s in history))
    plan = loop.Plan('plan-1', None, Need(COMPONENT_INPUTS, 'insufficient_accuracy', '', 0.5, 0.9))
    final = asyncio.run(port.learn(_spec(material)))
    port.checked.clear()
    verdict = asyncio.run(core.inputs.verify(plan, loop.Candidate('c', (('texture',), final)),
                                             material))
    return verdict, port


def _spec(material):
    from tli_thinking.port import LearnSpec
    return LearnSpec(features=('weak', 'texture'), train_ids=tuple(material.pool_ids),
                     check_ids=tuple(material.holdout_ids), seed=1, model_type='logistic',
                     candidate_id='final')


def test_related_history_trains_every_split_and_checks_none():
    rng = np.random.default_rng(0)
    own, history = _world(rng, 'own', 40, True), _world(rng, 'past', 60, True)
    verdict, port = _verify(own, history, _world(rng, 'fresh', 16, True))
    splits = port.checked[:-1]          # the last Learn is the held-out baseline
    assert len(splits) == 10
    past = {s.episode_id for s in history}
    for train, check in splits:
        assert check and not check & past
        assert past <= train
    # an input that tells the situation's classes apart is still accepted
    assert verdict.accepted, verdict.reason


def test_an_input_that_only_tells_the_history_apart_is_not_accepted():
    rng = np.random.default_rng(1)
    # in the situation's world texture is noise; in the related history it is the label
    own, history = _world(rng, 'own', 40, False), _world(rng, 'past', 200, True)
    verdict, _ = _verify(own, history, _world(rng, 'fresh', 16, False))
    assert not verdict.accepted
    assert verdict.mean_improvement < 0.03, verdict.reason
