"""Graph tests of the memory node over real rclpy (bounded waits)."""

import math

import pytest
from tli_msgs.msg import (CandidateUpdate, Evidence, Feature, LabelFeedback, LearningObjects,
                          LearningPlan, Observation, VerificationResult)
from tli_msgs.srv import Recall

from tli_common import topics
from tli_common.qos import EVENT_QOS
from tli_memory.memory_node import event_from_msg, fill_recall_response, MemoryNode
from tli_memory.store import KnowledgeStore
from memory_helpers import observation, Probe, routine_execution






def test_memory_ingests_and_recalls(ros_graph):
    memory = ros_graph.add(MemoryNode)
    probe = Probe(ros_graph)
    probe.label('e1', 'x')                                   # label before its observation
    assert ros_graph.spin_until(lambda: memory.store.totals().pending_labels == 1)
    for i in (1, 2, 3):
        probe.observations.publish(observation(f'e{i}', stamp_sec=i))
    assert ros_graph.spin_until(lambda: memory.store.totals().observations == 3)
    probe.label('e2', 'y')                                   # label after its observation
    assert ros_graph.spin_until(lambda: memory.store.totals().labelled == 2)

    answer = probe.ask(kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=['e3', 'e1', 'zz'])
    assert answer.success, answer.message
    assert [o.episode_id for o in answer.observations] == ['e1', 'e3']
    assert answer.labels == ['x', '']
    assert answer.missing_episode_ids == ['zz']
    assert answer.observations[1].header.stamp.sec == 3
    assert list(answer.observations[0].features[0].values) == [1.0, 2.0]
    assert (answer.total_observations, answer.total_labelled) == (3, 2)

    labelled = probe.ask(kind=Recall.Request.KIND_OBSERVATIONS, labelled_only=True)
    assert [o.episode_id for o in labelled.observations] == ['e1', 'e2']
    assert labelled.labels == ['x', 'y']
    recent = probe.ask(kind=Recall.Request.KIND_OBSERVATIONS, max_results=1)
    assert [o.episode_id for o in recent.observations] == ['e3']


def test_malformed_observations_are_rejected_and_later_ones_stored(ros_graph, capfd):
    memory = ros_graph.add(MemoryNode)
    probe = Probe(ros_graph)
    probe.observations.publish(observation('good1'))
    probe.observations.publish(observation('dup_names', [('f0', [1.0, 2.0]), ('f0', [1.0, 2.0])]))
    probe.observations.publish(observation('nan', [('f0', [1.0, math.nan]), ('f1', [3.0])]))
    probe.observations.publish(observation('count', [('f0', [1.0]), ('f1', [3.0])]))
    probe.observations.publish(observation('', [('f0', [1.0, 2.0])]))
    probe.observations.publish(observation('good1', [('f0', [9.0, 9.0])]))   # duplicate episode
    probe.observations.publish(observation('good2'))
    assert ros_graph.spin_until(lambda: memory.store.totals().observations == 2)
    assert ros_graph.spin_until(lambda: memory.store.totals().duplicate_observations == 1)

    totals = memory.store.totals()
    assert totals.rejected_observations == 4
    reasons = dict(memory.store.recent_rejections())
    assert 'appears twice' in reasons['dup_names']
    assert 'non-finite' in reasons['nan']
    assert 'earlier observations had 2' in reasons['count']
    answer = probe.ask(kind=Recall.Request.KIND_OBSERVATIONS)
    assert [o.episode_id for o in answer.observations] == ['good1', 'good2']
    assert list(answer.observations[0].features[0].values) == [1.0, 2.0]   # first one kept
    err = capfd.readouterr().err
    assert err.count('rejected observation:') == 4, err
    assert '(4 rejected observation(s) so far)' in err
    assert 'duplicate observation' in err


def test_events_are_recalled_by_plan(ros_graph):
    memory = ros_graph.add(MemoryNode)
    probe = Probe(ros_graph)
    probe.plans.publish(LearningPlan(plan_id='p1', strategy='s'))
    probe.evidence.publish(Evidence(evidence_id='ev1', plan_id='p1', episode_ids=['e1']))
    probe.evidence.publish(Evidence(evidence_id='ev2', plan_id='p2'))
    probe.objects.publish(LearningObjects(revision=3))
    assert ros_graph.spin_until(lambda: sum(memory.store.totals().events.values()) == 4)

    evidence = probe.ask(kind=Recall.Request.KIND_EVIDENCE, plan_id='p1')
    assert evidence.success and [e.evidence_id for e in evidence.evidence] == ['ev1']
    assert list(evidence.evidence[0].episode_ids) == ['e1']
    assert len(probe.ask(kind=Recall.Request.KIND_EVIDENCE).evidence) == 2
    plans = probe.ask(kind=Recall.Request.KIND_PLANS)
    assert [p.plan_id for p in plans.plans] == ['p1']
    assert probe.ask(kind=Recall.Request.KIND_CANDIDATES).candidates == []
    assert memory.store.latest_event('learning_objects').record_id == '3'


def test_unknown_recall_kind_fails_and_memory_keeps_serving(ros_graph):
    ros_graph.add(MemoryNode)
    probe = Probe(ros_graph)
    bad = probe.ask(kind=77)
    assert not bad.success and 'unknown recall kind 77' in bad.message
    assert probe.ask(kind=Recall.Request.KIND_VERIFICATIONS).success


def test_fill_recall_response_without_ros_graph():
    store = KnowledgeStore()
    response = fill_recall_response(store, Recall.Request(kind=Recall.Request.KIND_OBSERVATIONS,
                                                          episode_ids=['a']), Recall.Response())
    assert response.success and response.missing_episode_ids == ['a']


@pytest.mark.parametrize('msg, expected', [
    (LearningPlan(plan_id='p'), ('plan', 'p', 'p')),
    (Evidence(evidence_id='ev', plan_id='p'), ('evidence', 'ev', 'p')),
    (CandidateUpdate(candidate_id='c', plan_id='p'), ('candidate', 'c', 'p')),
    (VerificationResult(candidate_id='c', plan_id='p'), ('verification', 'c', 'p')),
    (LearningObjects(revision=2), ('learning_objects', '2', '')),
])
def test_event_from_msg(msg, expected):
    msg.header.stamp.sec = 2
    kind, record_id, plan_id, stamp = event_from_msg(msg)
    assert (kind.value, record_id, plan_id) == expected and stamp == 2_000_000_000


def test_event_from_msg_refuses_other_types():
    with pytest.raises(TypeError):
        event_from_msg(Observation())




def test_routine_executions_and_action_steps_are_kept_and_recalled(ros_graph, capfd):
    from tli_msgs.msg import ActionStep, RoutineExecution

    memory = ros_graph.add(MemoryNode)
    node = ros_graph.node('execution_probe')
    executions = node.create_publisher(RoutineExecution, topics.EXECUTIONS, EVENT_QOS)
    steps = node.create_publisher(ActionStep, topics.ACTION_STEPS, EVENT_QOS)
    recall = node.create_client(Recall, topics.RECALL)
    assert ros_graph.spin_until(lambda: executions.get_subscription_count() > 0
                                and steps.get_subscription_count() > 0)
    executions.publish(routine_execution('x1', 'reactive', 'g1'))
    executions.publish(routine_execution('x2', 'reactive', 'g2'))
    executions.publish(routine_execution('', 'reactive', 'g1'))            # no id: rejected
    executions.publish(routine_execution('x3', 'reactive', 'g1', kind=9))  # unknown step kind
    executions.publish(routine_execution('x4', 'short', 'g1'))
    steps.publish(ActionStep(execution_id='x1', index=0, action='press:a', success=True))
    assert ros_graph.spin_until(
        lambda: memory.store.totals().events.get('execution', 0) == 3
        and memory.store.totals().events.get('action_step', 0) == 1)
    ros_graph.spin_for(0.2)
    assert 'rejected routine execution' in capfd.readouterr().err

    def ids(**fields):
        answer = ros_graph.call(recall, Recall.Request(kind=Recall.Request.KIND_EXECUTIONS,
                                                       **fields))
        assert answer.success, answer.message
        return [e.execution_id for e in answer.executions]

    assert ids() == ['x1', 'x2', 'x4']
    assert ids(routine='reactive') == ['x1', 'x2']
    assert ids(goal='g1') == ['x1', 'x4']
    assert ids(routine='reactive', goal='g1') == ['x1']
    assert ids(max_results=2) == ['x2', 'x4']


def test_related_recall_over_the_graph(ros_graph):
    from tli_msgs.msg import ExecutedStep, RoutineExecution, RoutineStep

    memory = ros_graph.add(MemoryNode)
    probe = Probe(ros_graph)
    node = ros_graph.node('related_probe')
    executions = node.create_publisher(RoutineExecution, topics.EXECUTIONS, EVENT_QOS)
    assert ros_graph.spin_until(lambda: executions.get_subscription_count() > 0)
    for i, x in enumerate([0.0, 4.0, 1.0]):
        probe.observations.publish(observation(f'e{i}', [('f0', [x, 0.0]), ('f1', [x])]))
    probe.label('e1', 'y')
    act, sense = RoutineStep.KIND_ACT, RoutineStep.KIND_SENSE
    for execution_id, goal, steps in [('x1', 'g1', [('press:a', act), ('observe', sense),
                                                     ('press:b', act)]),
                                      ('x2', 'g2', [('press:b', act), ('press:a', act)])]:
        executions.publish(RoutineExecution(
            execution_id=execution_id, routine='r', goal=goal, success=True,
            steps=[ExecutedStep(action=a, kind=k, outcome='done') for a, k in steps]))
    assert ros_graph.spin_until(lambda: memory.store.totals().labelled == 1
                                and memory.store.totals().events['execution'] == 2)

    def ask(**fields):
        return probe.ask(kind=Recall.Request.KIND_RELATED, **fields)

    near = ask(query_features=['f0'], query_values=[0.9, 0.0], max_results=2)
    assert near.success, near.message
    assert [o.episode_id for o in near.observations] == ['e2', 'e0']
    assert list(near.distances) == pytest.approx([0.1, 0.9])
    assert list(near.labels) == ['', '']
    labelled = ask(query_labels=['y'])
    assert [o.episode_id for o in labelled.observations] == ['e1']
    assert list(labelled.distances) == [0.0] and list(labelled.labels) == ['y']
    by_actions = ask(query_actions=['press:a', 'press:b'])
    assert [e.execution_id for e in by_actions.executions] == ['x1']   # 'observe' is no act
    assert [e.execution_id for e in ask(goal='g2').executions] == ['x2']
    assert ask(query_actions=['observe']).executions == []

    bad = ask(query_features=['f0'], query_values=[1.0])
    assert not bad.success and 'query_features need 2' in bad.message
    assert not ask().success
    assert ask(query_labels=['y']).success                              # still serving


def test_messages_lost_before_memory_are_counted_from_sequence_gaps(ros_graph, capfd):
    """Memory's callback sees each message's publication sequence number: a gap in those of
    a topic's one publisher is counted and logged; what arrived is ingested all the same."""
    from rclpy.serialization import serialize_message

    from tli_msgs.msg import Observation

    memory = ros_graph.add(MemoryNode)
    node = ros_graph.node('memory_test_source')
    pub = node.create_publisher(Observation, topics.OBSERVATIONS, EVENT_QOS)
    assert ros_graph.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
    on_data = memory._handler(topics.OBSERVATIONS, 'tli_msgs/msg/Observation')
    for seq in (1, 2, 5, 6, 9):
        msg = Observation(episode_id=f'ep-{seq}',
                          features=[Feature(name='f', values=[float(seq)])])
        on_data(serialize_message(msg), {'publication_sequence_number': seq})
    assert memory.gaps.lost == {'/tli/observations': 4}
    assert memory.store.totals().observations == 5
    assert 'lost before memory' in capfd.readouterr().err


def test_a_volatile_publisher_of_labels_is_said_to_be_unheard(ros_graph, capfd):
    """Memory asks for durable events: a publisher offering VOLATILE (ros2 topic pub's
    default, create_publisher(..., 10)) does not match, and the log says so by topic and
    policy instead of labels vanishing without a word."""
    memory = ros_graph.add(MemoryNode)
    node = ros_graph.node('volatile_teacher')
    volatile = node.create_publisher(LabelFeedback, topics.LABELS, 10)
    durable = node.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)

    def said() -> str:
        said.text += capfd.readouterr().err
        return said.text
    said.text = ''
    assert ros_graph.spin_until(lambda: 'incompatible QoS' in said(), 20.0), said.text
    assert 'DURABILITY' in said.text and 'tli/feedback/label' in said.text, said.text
    assert ros_graph.spin_until(lambda: durable.get_subscription_count() == 1)
    assert volatile.get_subscription_count() == 0
    volatile.publish(LabelFeedback(episode_id='e1', label='never'))
    durable.publish(LabelFeedback(episode_id='e1', label='heard'))
    assert ros_graph.spin_until(lambda: memory.store.label('e1') == 'heard')
    ros_graph.spin_for(0.3)
    assert memory.store.label('e1') == 'heard'
