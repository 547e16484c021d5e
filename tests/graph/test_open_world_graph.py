"""The graph in an open world: a new category is formed from evidence; a distractor is not, nor
are first frames with transient anomalies of every kind (colour casts, occlusions, partial views,
motion blur)."""

from __future__ import annotations

from rosbags.rosbag2 import Reader
from tli_bringup.graph import composed_graph
from tli_bringup.graph_config import GraphConfig
from tli_common import topics
from tli_common.bag_format import build_typestore
from tli_msgs.msg import CandidateUpdate, LabelFeedback
from tli_sim.scenario import load_scenario

# experiment 2's world with every kind of anomaly on 16 % of the first frames
SCENARIO = 'output_adaptation_anomalies'


def _bag_events(bag):
    store = build_typestore()
    events = []
    with Reader(bag) as reader:
        for conn, stamp, raw in reader.messages():
            topic = topics.relative(conn.topic)
            if topic in topics.RECORDED_EVENTS:
                events.append((stamp, topic, store.deserialize_cdr(raw, conn.msgtype)))
    return sorted(events, key=lambda e: e[0])


def test_a_new_category_is_formed_and_a_distractor_is_not(tmp_path):
    world = load_scenario(SCENARIO)
    new_categories = set(world.evaluation.new_categories)
    distractors = set(world.evaluation.distractors)
    novel_objects = [o.name for o in world.objects if o.category in new_categories]
    bag = tmp_path / 'bag'
    with composed_graph(GraphConfig(scenario=SCENARIO, seed=1000, bag=str(bag))) as driver:
        driver.wait_for_graph()
        train = driver.present(world.protocol.train_per_round, labelled=True)
        driver.wait_in_memory(train, labelled=True)
        driver.adapt()
        initial = driver.objects[-1]
        stream = driver.present(world.protocol.evidence_batch, labelled=False)
        driver.wait_in_memory(stream, labelled=False)
        result = driver.adapt()
        final = driver.objects[-1]
        created = [c for c in final.outputs if c not in initial.outputs]
        assert len(created) == 1, f'expected one new category, got {created}'
        assert set(initial.outputs) < set(final.outputs)
        assert final.relations[0].outputs == list(final.outputs)
        assert result.accepted_updates == 1

        # The members of the accepted candidate are (almost) all of the truly new category.
        formed = [c for c in driver.candidates if c.operation == CandidateUpdate.OP_ADD_OUTPUTS]
        judged = {v.candidate_id for v in driver.verifications if v.criteria}
        assert judged <= {c.candidate_id for c in formed}   # every judged group is on record
        accepted = [c for c in formed if created[0] in c.outputs]
        assert accepted and len(accepted[0].episode_ids) >= 12
        # ... and learning's model of old and new categories for it.
        trained = [c for c in accepted if c.model.model_id]
        assert trained and set(trained[-1].model.classes) == set(final.outputs)
        truth = driver.truth(accepted[0].episode_ids)
        assert sum(t in new_categories for t in truth) >= 0.95 * len(truth)

        # No group of anomalous first frames became a category: they were in the evidence.
        anomalies = driver.truth_anomalies(train + stream)
        assert len({a for a in anomalies if a}) >= 3, anomalies

        # Fresh episodes (their first frame normal): the new objects get the generated name,
        # distractors stay unexplained.
        def fresh(name):
            shown = driver.present(12, False, object_name=name)
            return [e for e, a in zip(shown, driver.truth_anomalies(shown)) if not a][:8]
        novel = [e for name in novel_objects for e in fresh(name)]
        labels, explained = driver.recognize_open(novel, final.model.model_id)
        assert labels == [created[0]] * len(novel) and all(explained)
        odd = [e for name in sorted(distractors) for e in fresh(name)]
        labels, explained = driver.recognize_open(odd, final.model.model_id)
        assert sum(explained) <= 1, f'distractors explained as {labels}'
        # The first model could not explain the new objects either.
        _, before = driver.recognize_open(novel, initial.model.model_id)
        assert not any(before)

    events = _bag_events(bag)
    seen = {topic for _, topic, _ in events}
    assert {topics.OPEN_SET_CHECKS, topics.CANDIDATES, topics.VERIFICATIONS,
            topics.LEARNING_OBJECTS, topics.PLANS, topics.EVIDENCE} <= seen
    verdicts = [m for _, t, m in events if t == topics.VERIFICATIONS and m.criteria]
    assert any(v.accepted for v in verdicts)
    for v in verdicts:
        assert len(v.criteria) == len(v.criterion_values) == len(v.criterion_passed)
        assert v.accepted == all(v.criterion_passed)
    # Other views were collected and recorded with the episode they show again.
    views = [m for _, t, m in events if t == topics.EVIDENCE and m.revisit_of]
    assert views and all(len(v.revisit_of) == len(v.episode_ids) for v in views)
    # Thinking's labels for the members, and the old model kept until the verdict.
    assert any(t == topics.LABELS and m.source == LabelFeedback.SOURCE_THINKING
               for _, t, m in events)
    accepted_at = next(s for s, t, m in events if t == topics.VERIFICATIONS and m.accepted)
    for stamp, topic, msg in events:
        if topic == topics.LEARNING_OBJECTS and stamp < accepted_at:
            assert created[0] not in msg.outputs
    assert created[0] in [m for _, t, m in events if t == topics.LEARNING_OBJECTS][-1].outputs



def test_a_known_object_that_stops_appearing_is_not_forgotten_by_the_update():
    """`disappears_after`: the bananas leave in the middle of the deployment stream; the update
    that forms the new category (after they left) still names them, from what memory holds."""
    name = 'output_adaptation_seasonal'
    world = load_scenario(name)
    gone = next(o for o in world.objects if o.disappears_after >= 0)
    with composed_graph(GraphConfig(scenario=name, seed=1000)) as driver:
        driver.wait_for_graph()
        train = driver.present(world.protocol.train_per_round, labelled=True)
        driver.wait_in_memory(train, labelled=True)
        driver.adapt()
        initial = driver.objects[-1]
        assert gone.category in initial.outputs
        stream = driver.present(world.protocol.evidence_batch, labelled=False)
        driver.wait_in_memory(stream, labelled=False)
        shown = driver.truth(train + stream)
        late = shown[gone.disappears_after:]
        assert gone.category in shown[:gone.disappears_after] and gone.category not in late
        driver.adapt()
        final = driver.objects[-1]
        created = [c for c in final.outputs if c not in initial.outputs]
        assert created and gone.category in final.outputs
        # put on the scale by name, the object is still presented, and still known
        again = driver.present(10, False, object_name=gone.name)
        labels = driver.recognize(again, final.model.model_id)
        assert sum(label == gone.category for label in labels) >= 9, labels
