"""Learn service latency for ~200 samples x 10 features (run with -s to see the figures)."""

import time

import numpy as np
from tli_msgs.msg import LabelFeedback, Observation
from tli_msgs.srv import Learn

from tli_common import topics
from tli_common.conversions import observation_to_msg
from tli_common.features import FeatureSet
from tli_common.qos import EVENT_QOS
from tli_learning.learning_node import LearningNode
from tli_memory.memory_node import MemoryNode

N_TRAIN, N_CHECK, N_FEATURES = 200, 20, 10


def _sets(prefix: str, n: int, seed: int) -> list[FeatureSet]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        k = i % 3
        values = rng.normal(0.0, 1.0, N_FEATURES)
        values[:3] += 2.0 * np.eye(3)[k]           # three features carry the class
        out.append(FeatureSet(f'{prefix}{i}', i, {f'f{j}': values[j:j + 1]
                                                  for j in range(N_FEATURES)}, 'abc'[k]))
    return out


def test_learn_latency_200_by_10(ros_graph):
    memory = ros_graph.add(MemoryNode)
    ros_graph.add(LearningNode)                    # default n_estimators (100)
    probe = ros_graph.node('latency_probe')
    observations = probe.create_publisher(Observation, topics.OBSERVATIONS, EVENT_QOS)
    labels = probe.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)
    learn = probe.create_client(Learn, topics.LEARN)
    assert ros_graph.spin_until(lambda: observations.get_subscription_count() > 0
                                and labels.get_subscription_count() > 0)
    train, check = _sets('t', N_TRAIN, 1), _sets('c', N_CHECK, 2)
    for i, fs in enumerate(train + check):
        observations.publish(observation_to_msg(fs))
        if fs.label and fs.episode_id.startswith('t'):
            labels.publish(LabelFeedback(episode_id=fs.episode_id, label=fs.label))
        if i % 50 == 49:
            # EVENT_QOS keeps the last 200 samples per reader: let memory take them in between.
            ros_graph.spin_for(0.05)
    assert ros_graph.spin_until(lambda: memory.store.totals().labelled == N_TRAIN
                                and memory.store.totals().observations == N_TRAIN + N_CHECK)

    figures = {}
    for folds in (0, 5):
        request = Learn.Request(candidate_id='latency', features=[f'f{j}' for j in
                                                                  range(N_FEATURES)],
                                train_episode_ids=[fs.episode_id for fs in train],
                                check_episode_ids=[fs.episode_id for fs in check],
                                cv_folds=folds, seed=0)
        started = time.perf_counter()
        answer = ros_graph.call(learn, request, timeout=60.0)
        figures[folds] = time.perf_counter() - started
        assert answer.success, answer.message
        assert len(answer.check_predictions) == N_CHECK
    print(f'\nLearn latency, {N_TRAIN} samples x {N_FEATURES} features, random_forest 100 trees: '
          f'{figures[0]:.3f} s without CV, {figures[5]:.3f} s with 5-fold CV')
    assert figures[5] < 30.0
