"""The live recognition stream over real rclpy: learning's model, every observation, no loss."""

import math

import numpy as np
from tli_msgs.msg import Feature, LearningObjects, ModelInfo, Observation, Recognition

from tli_common import topics
from tli_common.conversions import observation_to_msg
from tli_common.features import FeatureSet
from tli_common.qos import EVENT_QOS, LATCHED_QOS
from tli_learning.learner import construct_data, train_model
from tli_learning.learning_node import LearningNode
from tli_learning.recognition_node import RecognitionNode


def sets(prefix: str, n: int, seed: int, centre: float = 0.0) -> list[FeatureSet]:
    """'a' near f0 = 0, 'b' near f0 = 6 (f1 noise); `centre` shifts a third kind elsewhere."""
    rng = np.random.default_rng(seed)
    return [FeatureSet(f'{prefix}{i}', 1_000 + i, {
        'f0': np.array([centre + rng.normal(6.0 * (i % 2), 0.5)]),
        'f1': rng.normal(0.0, 0.5, 1)}, 'ab'[i % 2]) for i in range(n)]


def test_every_observation_is_recognised_with_the_model_o_t_names(ros_graph):
    learning = ros_graph.add(LearningNode, n_estimators=20, seed=3)
    recognition = ros_graph.add(RecognitionNode, batch=8)
    probe = ros_graph.node('recognition_probe')
    observations = probe.create_publisher(Observation, topics.OBSERVATIONS, EVENT_QOS)
    objects = probe.create_publisher(LearningObjects, topics.LEARNING_OBJECTS, LATCHED_QOS)
    got: list[Recognition] = []
    probe.create_subscription(Recognition, topics.RECOGNITIONS, got.append, EVENT_QOS)
    assert ros_graph.spin_until(lambda: observations.get_subscription_count() >= 1
                                and probe.count_publishers(topics.RECOGNITIONS) >= 1)

    # before O_t names a model there is nothing to recognise with: counted, not queued
    observations.publish(observation_to_msg(sets('early', 1, 0)[0]))
    assert ros_graph.spin_until(lambda: recognition.unmodelled == 1)

    model = train_model(construct_data(sets('train', 60, 1), ['f0', 'f1']), seed=3,
                        n_estimators=20)
    learning.models.add(model)
    objects.publish(LearningObjects(revision=4, input_features=['f0', 'f1'],
                                    model=ModelInfo(model_id=model.model_id)))
    assert ros_graph.spin_until(lambda: recognition._objects is not None)

    known = sets('known', 20, 2)
    novel = sets('novel', 4, 3, centre=40.0)
    bad_nan = Observation(episode_id='bad-nan', features=[
        Feature(name='f0', values=[math.nan]), Feature(name='f1', values=[0.0])])
    lacking = observation_to_msg(FeatureSet('lacking', 5, {'f1': np.array([0.0])}))
    for i, fs in enumerate(known[:10] + novel + known[10:]):
        observations.publish(observation_to_msg(fs))
        if i == 5:
            observations.publish(bad_nan)
            observations.publish(lacking)
    assert ros_graph.spin_until(lambda: len(got) >= 24 and recognition.failed >= 1, 20.0), \
        (len(got), recognition.failed)
    ros_graph.spin_for(0.5)

    by_id = {r.episode_id: r for r in got}
    assert len(got) == len(by_id) == 24
    assert set(by_id) == {fs.episode_id for fs in known + novel}
    assert {r.model_id for r in got} == {model.model_id} and {r.revision for r in got} == {4}
    assert sum(by_id[fs.episode_id].label == fs.label for fs in known) >= 18
    assert sum(by_id[fs.episode_id].explained for fs in known) >= 18
    for fs in novel:   # far from both classes: unknown, above the threshold
        r = by_id[fs.episode_id]
        assert not r.explained and r.novelty_score > r.novelty_threshold
    assert all(0.0 <= r.confidence <= 1.0 for r in got)
    # the one lacking an input was refused alone (its batch retried one at a time), the NaN
    # one rejected before batching; both counted, nothing else lost
    assert (recognition.rejected, recognition.failed, recognition.dropped) == (1, 1, 0)
    assert recognition.published == 24


def test_a_full_queue_drops_the_oldest_and_counts_them(ros_graph):
    recognition = ros_graph.add(RecognitionNode, max_pending=3)
    probe = ros_graph.node('queue_probe')
    observations = probe.create_publisher(Observation, topics.OBSERVATIONS, EVENT_QOS)
    objects = probe.create_publisher(LearningObjects, topics.LEARNING_OBJECTS, LATCHED_QOS)
    assert ros_graph.spin_until(lambda: observations.get_subscription_count() >= 1)
    # O_t names a model but no learning node answers: observations wait, the queue bounded
    objects.publish(LearningObjects(revision=1, model=ModelInfo(model_id='m-1')))
    assert ros_graph.spin_until(lambda: recognition._objects is not None)
    for fs in sets('q', 5, 4):
        observations.publish(observation_to_msg(fs))
    assert ros_graph.spin_until(lambda: recognition.dropped == 2)
    assert [m.episode_id for m in recognition._pending] == ['q2', 'q3', 'q4']
