"""A fake of the thinking core's port, in process: memory as a dict, a world of four classes
whose `tell` feature separates them, and learning's own core."""

import numpy as np

from tli_common.features import FeatureSet
from tli_learning.learner import construct_data, train_model
from tli_thinking.port import Collected, LearnAnswer, OpenSetAnswer
from tli_thinking.objects import ModelRecord


CLASSES = ['a', 'b', 'c', 'd']


class FakePort:
    """Memory as a dict, a world whose `tell` feature separates the classes, learning's core."""

    def __init__(self, seed: int = 0, useful: bool = True) -> None:
        self.rng = np.random.default_rng(seed)
        self.useful = useful
        self.memory: dict[str, FeatureSet] = {}
        self.published: list = []
        self.count = 0

    def _episode(self, labelled: bool) -> FeatureSet:
        self.count += 1
        k = int(self.rng.integers(len(CLASSES)))
        feats = {'weak': self.rng.normal(k % 2, 2.0, 2), 'noise': self.rng.normal(0, 1, 2),
                 'tell': np.array([3.0 * k * self.useful + self.rng.normal(0, 0.3)])}
        return FeatureSet(f'e{self.count:04d}', self.count, feats,
                          CLASSES[k] if labelled else '')

    async def observations(self, episode_ids=(), labelled_only=False, max_results=0):
        sets = [self.memory[e] for e in episode_ids if e in self.memory] if episode_ids \
            else list(self.memory.values())
        sets = [s for s in sets if s.label or not labelled_only]
        return sets[-max_results:] if max_results else sets

    async def labels(self, episode_ids=(), labelled_only=False, max_results=0):
        return {s.episode_id: s.label
                for s in await self.observations(episode_ids, labelled_only, max_results)}

    async def related_observations(self, features=(), rows=None, labels=(), max_results=0):
        return [s for s in self.memory.values() if s.label in set(labels)] if labels else []

    async def related_executions(self, goal='', actions=(), max_results=0):
        return []

    async def executions(self, routine='', goal=''):
        return []

    async def past_updates(self):
        return []

    async def past_plans(self):
        return []

    async def count_observations(self):
        return len(self.memory)

    async def wait_labelled(self, episode_ids):
        return None

    async def collect_episodes(self, count, labelled, revisit_ids=()):
        made = [self._episode(labelled) for _ in range(count)]
        self.memory.update({s.episode_id: s for s in made})
        return Collected(tuple(s.episode_id for s in made), {}, count)

    async def learn(self, spec):
        train = construct_data([self.memory[e] for e in spec.train_ids], spec.features)
        model = train_model(train, 'logistic', spec.seed, prefix=spec.candidate_id,
                            cv_folds=spec.cv_folds)
        check = construct_data([self.memory[e] for e in spec.check_ids], spec.features,
                               require_label=False)
        predictions = model.predict_matrix(check.X)[0] if len(check) else []
        cv = model.cv_
        record = ModelRecord(model.model_id, 'logistic', tuple(spec.features),
                             tuple(model.classes_), float(model.cv_accuracy_), len(train))
        return LearnAnswer(record, tuple(check.episode_ids), tuple(predictions),
                           float(cv.accuracy) if cv else float('nan'),
                           tuple(cv.classes) if cv else (),
                           np.asarray(cv.confusion, dtype=float) if cv else np.zeros((0, 0)))

    async def recognize_open(self, samples, model_id):
        return OpenSetAnswer(model_id, tuple(s.episode_id for s in samples),
                             tuple(True for _ in samples), tuple(0.0 for _ in samples), 1.0)

    async def propose_routine(self, current, executions, min_support):
        raise AssertionError('no routine here')

    def publish(self, record):
        self.published.append(record)

    def log(self, level, text):
        pass
