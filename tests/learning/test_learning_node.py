"""Graph tests of the learning node with the memory node over real rclpy (bounded waits)."""

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter
from tli_msgs.msg import CandidateUpdate, LabelFeedback, LearningObjects, ModelInfo, Observation
from tli_msgs.srv import Learn, Recall, Recognize

from tli_common import topics
from tli_common.conversions import observation_to_msg
from tli_common.features import FeatureSet
from tli_common.qos import EVENT_QOS, LATCHED_QOS
from tli_learning.learner import construct_data, train_model
from tli_learning.learning_node import feature_sets_from_recall, LearningNode, model_info
from tli_memory.memory_node import MemoryNode

FEATURES = ['f0', 'f1']


def make_sets(prefix: str, n: int, seed: int, n_noise: int = 2) -> list[FeatureSet]:
    """Episodes whose f0 separates the classes 'a' and 'b'; f1 is noise."""
    rng = np.random.default_rng(seed)
    return [FeatureSet(f'{prefix}{i}', 1_000 + i, {
        'f0': np.array([rng.normal(5.0 * (i % 2), 1.0)]),
        'f1': rng.normal(0.0, 1.0, n_noise)}, 'ab'[i % 2]) for i in range(n)]


class Probe:
    """The rest of the graph as seen by learning: publishers, a candidate listener, clients."""

    def __init__(self, graph):
        self.graph = graph
        self.node = graph.node('learning_probe')
        self.observations = self.node.create_publisher(Observation, topics.OBSERVATIONS,
                                                       EVENT_QOS)
        self.labels = self.node.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)
        self.objects = self.node.create_publisher(LearningObjects, topics.LEARNING_OBJECTS,
                                                  LATCHED_QOS)
        self.candidates: list[CandidateUpdate] = []
        self.node.create_subscription(CandidateUpdate, topics.CANDIDATES,
                                      self.candidates.append, EVENT_QOS)
        self.learn = self.node.create_client(Learn, topics.LEARN)
        self.recognize = self.node.create_client(Recognize, topics.RECOGNIZE)

    def wait_matched(self) -> None:
        assert self.graph.spin_until(lambda: (
            self.observations.get_subscription_count() > 0
            and self.labels.get_subscription_count() > 0
            and self.objects.get_subscription_count() >= 2
            and self.node.count_publishers(topics.CANDIDATES) > 0))

    def publish(self, sets: list[FeatureSet], labelled: bool = True) -> None:
        for fs in sets:
            self.observations.publish(observation_to_msg(fs))
            if labelled:
                self.labels.publish(LabelFeedback(episode_id=fs.episode_id, label=fs.label))

    def ask_learn(self, **fields) -> Learn.Response:
        return self.graph.call(self.learn, Learn.Request(**fields), timeout=20.0)

    def ask_recognize(self, sets_or_msgs, model_id: str = '') -> Recognize.Response:
        msgs = [m if isinstance(m, Observation) else observation_to_msg(m) for m in sets_or_msgs]
        return self.graph.call(self.recognize,
                               Recognize.Request(observations=msgs, model_id=model_id))


@pytest.fixture
def graph(ros_graph):
    ros_graph.add(MemoryNode)
    learning = ros_graph.add(LearningNode, n_estimators=20, recall_timeout=0.5, seed=7)
    probe = Probe(ros_graph)
    probe.wait_matched()
    return ros_graph, learning, probe


def good_request(train, check=(), **overrides) -> dict:
    fields = dict(plan_id='plan-1', candidate_id='cand-1',
                  operation=CandidateUpdate.OP_ADD_INPUT_FEATURES, features=FEATURES,
                  changed_features=['f1'], train_episode_ids=[fs.episode_id for fs in train],
                  check_episode_ids=[fs.episode_id for fs in check], evidence_ids=['ev-1'],
                  cv_folds=3, seed=1, model_type='', publish_candidate=True)
    fields.update(overrides)
    return fields


def test_conversions_without_ros_graph():
    sets = make_sets('t', 6, 1)
    response = Recall.Response(observations=[observation_to_msg(fs) for fs in sets],
                               labels=[fs.label for fs in sets])
    response.observations[0].features[0].components = ['x', 'y']   # 2 labels for 1 value
    response.observations[1].features[0].values[0] = math.nan       # left to ConstructData
    converted, rejected = feature_sets_from_recall(response)
    assert [fs.episode_id for fs in converted] == ['t1', 't2', 't3', 't4', 't5']
    assert list(rejected) == ['t0'] and 'component labels' in rejected['t0']
    assert [fs.label for fs in converted] == ['b', 'a', 'b', 'a', 'b']
    assert 'non-finite' in construct_data(converted, FEATURES).rejected['t1']

    model = train_model(construct_data(converted, FEATURES), 'knn', cv_folds=2)
    info = model_info(model)
    assert info.model_id == model.model_id and info.model_type == 'knn'
    assert list(info.input_features) == FEATURES and list(info.classes) == ['a', 'b']
    assert info.training_samples == 4 and info.validation_score == model.cv_accuracy_


def test_learn_recognize_and_activate(graph):
    ros_graph, learning, probe = graph
    train, check, fresh = make_sets('t', 40, 1), make_sets('c', 10, 2), make_sets('n', 8, 3)
    probe.publish(train)
    probe.publish(check, labelled=False)
    # No wait for memory here: Learn must retry while memory catches up with the topics.
    answer = probe.ask_learn(**good_request(train, check))
    assert answer.success, answer.message

    info = answer.candidate.model
    assert info.model_id.startswith('cand-1-')
    assert info.model_type == 'random_forest'
    assert list(info.input_features) == FEATURES and list(info.classes) == ['a', 'b']
    assert info.training_samples == 40 and info.validation_score == answer.cv_accuracy
    assert answer.candidate.plan_id == 'plan-1' and answer.candidate.candidate_id == 'cand-1'
    assert list(answer.candidate.features) == ['f1']
    assert list(answer.candidate.evidence_ids) == ['ev-1']
    assert answer.cv_accuracy > 0.85 and list(answer.classes) == ['a', 'b']
    assert len(answer.confusion) == 4 and sum(answer.confusion) == 40
    assert list(answer.check_episode_ids) == [fs.episode_id for fs in check]
    hits = [p == fs.label for p, fs in zip(answer.check_predictions, check, strict=True)]
    assert np.mean(hits) >= 0.9
    assert answer.rejected_samples == 0

    assert ros_graph.spin_until(lambda: len(probe.candidates) == 1)
    assert probe.candidates[0].model.model_id == info.model_id

    recognised = probe.ask_recognize(fresh, model_id=info.model_id)
    assert recognised.success, recognised.message
    assert recognised.model_id == info.model_id
    assert np.mean([p == fs.label for p, fs in zip(recognised.labels, fresh, strict=True)]) >= 0.85
    assert len(recognised.confidences) == len(fresh)
    assert all(0.5 <= c <= 1.0 for c in recognised.confidences)

    # The same request gives the same model (deterministic id and predictions).
    again = probe.ask_learn(**good_request(train, check, publish_candidate=False))
    assert again.candidate.model.model_id == info.model_id
    assert list(again.check_predictions) == list(answer.check_predictions)

    # Activation through O_t.
    no_active = probe.ask_recognize(fresh)
    assert not no_active.success and 'no active model' in no_active.message
    probe.objects.publish(LearningObjects(revision=1, model=info))
    assert ros_graph.spin_until(lambda: learning.models.active_id == info.model_id)
    active = probe.ask_recognize(fresh)
    assert active.success and active.model_id == info.model_id
    assert list(active.labels) == list(recognised.labels)


def test_bad_requests_fail_and_the_node_keeps_serving(graph):
    ros_graph, learning, probe = graph
    train, unlabelled = make_sets('t', 20, 1), make_sets('u', 4, 4)
    probe.publish(train)
    probe.publish(unlabelled, labelled=False)

    bad_type = probe.ask_learn(**good_request(train, model_type='no_such_model'))
    assert not bad_type.success and 'unknown model type' in bad_type.message
    no_features = probe.ask_learn(**good_request(train, features=[]))
    assert not no_features.success and 'no input features' in no_features.message
    no_train = probe.ask_learn(**good_request([]))
    assert not no_train.success and 'no training episodes' in no_train.message
    too_few = probe.ask_learn(**good_request(unlabelled))
    assert not too_few.success and 'need >= 2' in too_few.message
    assert too_few.rejected_samples == len(unlabelled)
    missing_feature = probe.ask_learn(**good_request(train, features=['f0', 'absent']))
    assert not missing_feature.success and 'absent' in missing_feature.message

    good = probe.ask_learn(**good_request(train, publish_candidate=False))
    assert good.success, good.message
    model_id = good.candidate.model.model_id

    unknown = probe.ask_recognize(make_sets('n', 2, 5), model_id='no-such-model')
    assert not unknown.success and 'unknown model id' in unknown.message
    lacking = observation_to_msg(make_sets('n', 1, 5)[0])
    lacking.features = [f for f in lacking.features if f.name != 'f0']
    missing = probe.ask_recognize([lacking], model_id=model_id)
    assert not missing.success and 'f0' in missing.message
    with_nan = observation_to_msg(make_sets('n', 1, 5)[0])
    with_nan.features[0].values[0] = math.nan
    nan = probe.ask_recognize([with_nan], model_id=model_id)
    assert not nan.success and 'non-finite' in nan.message
    wrong_count = probe.ask_recognize(make_sets('w', 1, 5, n_noise=3), model_id=model_id)
    assert not wrong_count.success and 'component' in wrong_count.message

    assert probe.ask_recognize(make_sets('n', 3, 5), model_id=model_id).success
    assert probe.ask_learn(**good_request(train, publish_candidate=False)).success


def test_learn_drops_invalid_samples_and_missing_check_episodes(graph):
    ros_graph, learning, probe = graph
    train = make_sets('t', 20, 1)
    odd = make_sets('odd', 1, 2)[0]
    odd = FeatureSet(odd.episode_id, odd.stamp_ns, {'f1': odd.features['f1']}, 'a')  # lacks f0
    probe.publish(train + [odd])
    answer = probe.ask_learn(**good_request(train + [odd], cv_folds=0,
                                            check_episode_ids=['t0', 'ghost']))
    assert answer.success, answer.message
    assert answer.rejected_samples == 1 and 'odd0' in answer.message
    assert list(answer.check_episode_ids) == ['t0'] and 'ghost' in answer.message
    assert math.isnan(answer.cv_accuracy) and list(answer.confusion) == []


def test_objects_naming_an_unknown_model_retrain_it(graph):
    ros_graph, learning, probe = graph
    train = make_sets('t', 30, 1)
    probe.publish(train)
    assert ros_graph.spin_until(
        lambda: ros_graph.nodes[0].store.totals().labelled == len(train))
    info = ModelInfo(model_id='restored-1', model_type='logistic', input_features=['f0'],
                     classes=['a', 'b'])
    probe.objects.publish(LearningObjects(revision=5, model=info))
    assert ros_graph.spin_until(lambda: learning.models.active_id == 'restored-1')
    model = learning.models.get()
    assert model.model_type == 'logistic' and model.features == ('f0',)
    assert model.training_samples_ == len(train)
    answer = probe.ask_recognize(make_sets('n', 6, 9))
    assert answer.success and answer.model_id == 'restored-1'


def test_learn_without_memory_fails_cleanly(ros_graph):
    ros_graph.add(LearningNode, recall_timeout=0.3)
    probe = Probe(ros_graph)
    answer = probe.ask_learn(**good_request(make_sets('t', 4, 1)))
    assert not answer.success and 'not available' in answer.message


def test_learn_waits_for_memory_to_catch_up(graph):
    ros_graph, learning, probe = graph
    train = make_sets('late', 10, 1)
    future = probe.learn.call_async(Learn.Request(**good_request(train, cv_folds=0)))
    ros_graph.spin_for(0.15)                       # Learn has asked memory and found nothing
    assert not future.done()
    probe.publish(train)
    assert ros_graph.spin_until(future.done, timeout=10.0)
    answer = future.result()
    assert answer.success, answer.message
    assert answer.candidate.model.training_samples == len(train)


def test_default_model_type_parameter_is_validated(ros_graph):
    learning = ros_graph.add(LearningNode, default_model_type='knn')
    refused = learning.set_parameters([Parameter('default_model_type', value='no_such_model')])
    assert not refused[0].successful and 'random_forest' in refused[0].reason
    assert learning.get_parameter('default_model_type').value == 'knn'
    assert learning.set_parameters([Parameter('default_model_type', value='svm')])[0].successful


def test_a_look_of_one_member_is_refused(ros_graph):
    learning = ros_graph.add(LearningNode)
    refused = learning.set_parameters([Parameter('novelty_look_min', value=1)])
    assert not refused[0].successful and 'glitch' in refused[0].reason
    assert learning.get_parameter('novelty_look_min').value == 0
    assert learning.set_parameters([Parameter('novelty_look_min', value=2)])[0].successful
    assert learning._novelty()['look_min'] == 2


def test_assigned_labels_open_set_and_model_selection(graph):
    """A category thinking forms: its members are unlabelled in memory, their labels come with
    the request; the open-set judgement separates them until a model knows them."""
    ros_graph, learning, probe = graph
    train = make_sets('t', 30, 1)
    rng = np.random.default_rng(9)
    odd = [FeatureSet(f'o{i}', 5_000 + i, {'f0': np.array([rng.normal(20.0, 1.0)]),
                                           'f1': rng.normal(10.0, 1.0, 2)}) for i in range(12)]
    probe.publish(train)
    probe.publish(odd, labelled=False)
    known = probe.ask_learn(**good_request(train, odd, publish_candidate=False))
    assert known.success, known.message
    assert list(known.check_explained) == [False] * len(odd)
    assert all(s > known.novelty_threshold for s in known.check_novelty_scores)
    assert known.candidate.model.novelty_threshold == pytest.approx(known.novelty_threshold)

    closed = probe.ask_recognize(odd, model_id=known.candidate.model.model_id)
    assert closed.success and list(closed.explained) == [True] * len(odd)  # closed set
    assert all(math.isnan(s) for s in closed.novelty_scores)
    opened = probe.graph.call(probe.recognize, Recognize.Request(
        observations=[observation_to_msg(fs) for fs in odd + train[:5]],
        model_id=known.candidate.model.model_id, open_set=True))
    assert list(opened.explained) == [False] * len(odd) + [True] * 5

    ids = [fs.episode_id for fs in odd]
    probe.objects.publish(LearningObjects(revision=1, outputs=['a', 'b'],
                                          model=known.candidate.model))
    assert ros_graph.spin_until(
        lambda: learning.models.active_id == known.candidate.model.model_id)
    grown = probe.ask_learn(**good_request(
        train, odd[:4], operation=CandidateUpdate.OP_ADD_OUTPUTS, select_model_type=True,
        train_episode_ids=[fs.episode_id for fs in train] + ids[4:],
        assigned_episode_ids=ids[4:], assigned_labels=['new'] * 8, candidate_id='grow'))
    assert grown.success, grown.message
    assert set(grown.candidate.model.classes) == {'a', 'b', 'new'}
    assert list(grown.check_predictions) == ['new'] * 4 and all(grown.check_explained)
    assert len(grown.model_types_tried) == len(grown.model_type_scores) >= 2
    best = max(grown.model_type_scores)
    chosen = grown.model_types_tried[list(grown.model_type_scores).index(best)]
    assert grown.candidate.model.model_type == chosen
    assert list(grown.candidate.outputs) == ['new']
    assert list(grown.candidate.episode_ids) == ids[4:]

    # Misaligned assignments and selection without folds are refused; the node keeps serving.
    bad = probe.ask_learn(**good_request(train, assigned_episode_ids=ids[:2],
                                         assigned_labels=['new']))
    assert not bad.success and 'assigned' in bad.message
    no_folds = probe.ask_learn(**good_request(train, select_model_type=True, cv_folds=0))
    assert not no_folds.success and 'cv_folds' in no_folds.message
    assert probe.ask_learn(**good_request(train, publish_candidate=False)).success


def test_a_predictions_only_learn_predicts_the_same_and_keeps_nothing(graph):
    """A verification split's Learn: the same predictions as a full Learn, no open-set check,
    the model not kept (Recognize does not know it); it cannot be a published candidate."""
    ros_graph, learning, probe = graph
    train, check = make_sets('t', 30, 5), make_sets('c', 12, 6)
    probe.publish(train)
    probe.publish(check, labelled=False)
    full = probe.ask_learn(**good_request(train, check, publish_candidate=False))
    assert full.success, full.message
    learning.models._models.pop(full.candidate.model.model_id)      # as if evicted
    split = probe.ask_learn(**good_request(train, check, publish_candidate=False,
                                           predictions_only=True))
    assert split.success, split.message
    assert split.candidate.model.model_id == full.candidate.model.model_id
    assert list(split.check_predictions) == list(full.check_predictions)
    assert list(split.check_explained) == [] and len(full.check_explained) == len(check)
    assert math.isnan(split.novelty_threshold)
    assert math.isnan(split.candidate.model.novelty_threshold)
    assert split.candidate.model.model_id not in learning.models
    unknown = probe.ask_recognize(check, model_id=split.candidate.model.model_id)
    assert not unknown.success
    refused = probe.ask_learn(**good_request(train, check, predictions_only=True))
    assert not refused.success and 'exclude each other' in refused.message


def test_a_repeated_learn_request_gets_the_same_answer_and_one_candidate(graph):
    """A caller whose answer was lost (or whose link was down) sends the same request again:
    the same answer, no second model, no second published candidate."""
    ros_graph, learning, probe = graph
    published = []
    ros_graph.node('candidate_listener').create_subscription(
        CandidateUpdate, topics.CANDIDATES, published.append, EVENT_QOS)
    train = make_sets('r', 30, 4)
    probe.publish(train)
    first = probe.ask_learn(**good_request(train))
    assert first.success, first.message
    again = probe.ask_learn(**good_request(train))
    assert again.success and again.candidate.model.model_id == first.candidate.model.model_id
    ros_graph.spin_until(lambda: len(published) >= 1)
    ros_graph.spin_for(0.5)
    assert len(published) == 1
    changed = probe.ask_learn(**good_request(train, seed=2))      # another request: learned
    assert changed.success and changed.candidate.model.model_id != first.candidate.model.model_id
    assert ros_graph.spin_until(lambda: len(published) == 2)


def test_view_pairs_teach_the_classifier_and_bad_ones_are_dropped_or_refused(graph):
    """Pairs of views of one object (unlabelled) reach the classifier as variations; a pair
    memory does not hold or with a bad view is dropped and said in the answer; misaligned or
    empty ids refuse the request, and the node keeps serving."""
    ros_graph, learning, probe = graph
    train = make_sets('t', 30, 1)
    rng = np.random.default_rng(9)
    # another view of five training episodes: f1 far off (an odd view), f0 as it was
    odd = [FeatureSet(f'v{i}', 5_000 + i, {'f0': train[i].features['f0'],
                                           'f1': train[i].features['f1'] + 25.0 + rng.normal()})
           for i in range(5)]
    lacking = FeatureSet('v-bad', 6_000, {'f0': np.array([1.0])})
    probe.publish(train)
    probe.publish(odd + [lacking], labelled=False)
    pairs = [(train[i].episode_id, odd[i].episode_id) for i in range(5)]
    pairs += [('t5', 'v-bad'), ('t6', 'ghost')]
    answer = probe.ask_learn(**good_request(
        train, cv_folds=0, publish_candidate=False, view_first_ids=[a for a, _ in pairs],
        view_second_ids=[b for _, b in pairs]))
    assert answer.success, answer.message
    assert answer.view_variations == 5
    assert '5 view variation(s) from 5 of 5 view pair(s)' in answer.message
    assert '2 pair(s) dropped' in answer.message and 'ghost' in answer.message
    assert 'v-bad' in answer.message and answer.rejected_samples == 0
    plain = probe.ask_learn(**good_request(train, cv_folds=0, publish_candidate=False))
    assert plain.success and plain.view_variations == 0 and 'view' not in plain.message
    assert plain.candidate.model.model_id != answer.candidate.model.model_id

    misaligned = probe.ask_learn(**good_request(train, view_first_ids=['t0', 't1'],
                                                view_second_ids=['v0']))
    assert not misaligned.success and '2 first view ids but 1 second' in misaligned.message
    empty = probe.ask_learn(**good_request(train, view_first_ids=[''], view_second_ids=['v0']))
    assert not empty.success and 'must not be empty' in empty.message
    assert probe.ask_learn(**good_request(train, publish_candidate=False)).success
