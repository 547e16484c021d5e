"""The durable K_t: the SQLite journal, replay into a memory node, and rebuild from a bag."""

import os
import signal
import sqlite3
import subprocess
import sys

import pytest
from rclpy.serialization import serialize_message
from memory_helpers import observation, Probe, routine_execution
from tli_msgs.msg import (ActionStep, Episode, Evidence, LabelFeedback, LearningObjects,
                          LearningPlan, RoutineExecution)
from tli_msgs.srv import Recall

from tli_common import topics
from tli_common.bag_writer import BagWriter
from tli_common.qos import EVENT_QOS, LATCHED_QOS
from tli_memory import rebuild
from tli_memory.journal import Journal, SCHEMA_VERSION
from tli_memory.memory_node import MemoryNode, replay
from tli_memory.store import EventKind, KnowledgeStore


# --- the journal alone -------------------------------------------------------------------------

def test_append_and_replay_in_order_and_after_reopening(tmp_path):
    path = tmp_path / 'deep' / 'dir' / 'k.sqlite'
    with Journal(path) as journal:
        seqs = [journal.append(f'/t{i % 2}', 'pkg/msg/T', bytes([i, 0, 255]), 100 + i)
                for i in range(5)]
        assert seqs == sorted(seqs) and len(journal) == 5
    with Journal(path) as journal:
        assert len(journal) == 5
        rows = list(journal.replay())
        assert [r.seq for r in rows] == seqs
        assert [r.data for r in rows] == [bytes([i, 0, 255]) for i in range(5)]
        assert [(r.topic, r.msgtype, r.stamp_ns) for r in rows[:2]] == \
            [('/t0', 'pkg/msg/T', 100), ('/t1', 'pkg/msg/T', 101)]
        assert journal.append_many([('/x', 'pkg/msg/T', b'a', 1), ('/x', 'pkg/msg/T', b'b', 2)]) \
            == 2
        assert [r.data for r in journal.replay()][-2:] == [b'a', b'b'] and len(journal) == 7
        mode = sqlite3.connect(path).execute('PRAGMA journal_mode').fetchone()[0]
        assert mode == 'wal'
    with pytest.raises(RuntimeError, match='closed'):
        journal.append('/t', 'pkg/msg/T', b'', 0)


def _sqlite_file(path, version: int = 0, application_id: int = 0) -> None:
    conn = sqlite3.connect(path)
    conn.execute('CREATE TABLE other (x)')
    conn.execute(f'PRAGMA user_version={version}')
    conn.execute(f'PRAGMA application_id={application_id}')
    conn.commit()
    conn.close()


def test_refuses_files_that_are_not_journals_without_touching_them(tmp_path):
    text = tmp_path / 'notes.txt'
    text.write_bytes(b'not a database at all\n' * 100)
    other = tmp_path / 'other.sqlite'
    _sqlite_file(other)
    newer = tmp_path / 'newer.sqlite'
    with Journal(newer) as journal:
        journal.append('/t', 'pkg/msg/T', b'x', 1)
    conn = sqlite3.connect(newer)
    conn.execute(f'PRAGMA user_version={SCHEMA_VERSION + 1}')
    conn.commit()
    conn.close()
    for path, message in [(text, 'not a TLI memory journal'), (other, 'not a TLI memory journal'),
                          (newer, f'schema version {SCHEMA_VERSION + 1}')]:
        before = path.read_bytes()
        with pytest.raises(ValueError, match=message) as err:
            Journal(path)
        assert str(path) in str(err.value)
        assert path.read_bytes() == before
    with pytest.raises(ValueError, match='not a file'):
        Journal(tmp_path)


_CHILD = """
import sys
from tli_memory.journal import Journal
journal = Journal(sys.argv[1])
for i in range(int(sys.argv[2])):
    journal.append('/tli/observations', 'tli_msgs/msg/Observation', b'%d' % i, i)
print('committed', len(journal), flush=True)
import time
time.sleep(60)
"""


def test_committed_records_survive_kill_9(tmp_path):
    path = tmp_path / 'k.sqlite'
    child = subprocess.Popen([sys.executable, '-c', _CHILD, str(path), '500'],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().split() == ['committed', '500']
        os.kill(child.pid, signal.SIGKILL)
        child.wait(10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    assert child.returncode == -signal.SIGKILL
    with Journal(path) as journal:
        assert len(journal) == 500
        assert [r.data for r in journal.replay()] == [b'%d' % i for i in range(500)]


def test_replay_skips_unreadable_rows(tmp_path):
    with Journal(tmp_path / 'k.sqlite') as journal:
        journal.append(topics.OBSERVATIONS, 'tli_msgs/msg/Observation',
                       serialize_message(observation('e1')), 1)
        journal.append('/x', 'tli_msgs/msg/NoSuchType', b'\x00\x01\x00\x00', 2)
        journal.append(topics.OBSERVATIONS, 'tli_msgs/msg/Observation', b'\x00\x01garbage', 3)
        journal.append(topics.LABELS, 'tli_msgs/msg/LabelFeedback',
                       serialize_message(LabelFeedback(episode_id='e1', label='x')), 4)
        store = KnowledgeStore()
        restored, skipped = replay(store, journal.replay())
    assert restored == 2 and len(skipped) == 2
    assert 'NoSuchType' in skipped[0] and 'row 3' in skipped[1]
    assert store.totals().labelled == 1


# --- a durable memory node ---------------------------------------------------------------------

def _restart(ros_graph, memory, **parameters):
    ros_graph.executor.remove_node(memory)
    ros_graph.nodes.remove(memory)
    memory.destroy_node()
    return ros_graph.add(MemoryNode, **parameters)


def _content(ros_graph, client) -> dict:
    """Everything Recall tells about K_t (messages compare by fields; their CDR bytes may differ
    in padding)."""
    def ask(**fields):
        answer = ros_graph.call(client, Recall.Request(**fields))
        assert answer.success, answer.message
        return answer

    everything = ask(kind=Recall.Request.KIND_OBSERVATIONS)
    content = {
        'observations': list(everything.observations),
        'labels': list(everything.labels),
        'totals': (everything.total_observations, everything.total_labelled),
        'executions': list(ask(kind=Recall.Request.KIND_EXECUTIONS).executions),
    }
    for kind, field_name in [(Recall.Request.KIND_PLANS, 'plans'),
                             (Recall.Request.KIND_EVIDENCE, 'evidence'),
                             (Recall.Request.KIND_CANDIDATES, 'candidates'),
                             (Recall.Request.KIND_VERIFICATIONS, 'verifications')]:
        content[field_name] = list(getattr(ask(kind=kind), field_name))
    return content


def _store_state(store: KnowledgeStore) -> tuple:
    from tli_memory.snapshot import payload

    events = {k: [(r.record_id, r.plan_id, r.stamp_ns, r.seq, payload(r))
                  for r in store.events(k)] for k in EventKind}
    return store.totals(), store.recent_rejections(), events


@pytest.mark.parametrize('snapshot_every', [0, 5])
def test_memory_restarts_with_the_same_knowledge(ros_graph, tmp_path, snapshot_every):
    """From the journal alone, and from snapshots (every 5 messages, and on stop) with the
    journal compacted behind them: the same K_t."""
    path = tmp_path / 'state' / 'k.sqlite'
    memory = ros_graph.add(MemoryNode, store=str(path), snapshot_every=snapshot_every)
    probe = Probe(ros_graph)
    execution_probe = ros_graph.node('execution_probe')
    executions = execution_probe.create_publisher(RoutineExecution, topics.EXECUTIONS, EVENT_QOS)
    assert ros_graph.spin_until(lambda: executions.get_subscription_count() > 0)
    probe.label('e1', 'x')
    for i in range(1, 6):
        probe.observations.publish(observation(f'e{i}', stamp_sec=i))
    probe.observations.publish(observation('bad', [('f0', [1.0])]))       # wrong count
    probe.observations.publish(observation('e2', [('f0', [5.0, 5.0])]))   # duplicate
    probe.label('e2', 'y')
    probe.label('e2', 'z')                                                # conflict
    probe.label('e3', '')                                                 # rejected label
    probe.label('e9', 'w')                                                # pending
    probe.plans.publish(LearningPlan(plan_id='p1', strategy='s'))
    probe.evidence.publish(Evidence(evidence_id='ev1', plan_id='p1', episode_ids=['e1']))
    probe.objects.publish(LearningObjects(revision=3))
    executions.publish(routine_execution('x1', 'reactive', 'g1'))
    executions.publish(routine_execution('', 'reactive', 'g1'))                  # rejected
    assert ros_graph.spin_until(lambda: memory.journal.last_seq() == 17)
    totals = memory.store.totals()
    assert (totals.observations, totals.rejected_observations, totals.duplicate_observations,
            totals.label_conflicts, totals.pending_labels) == (5, 1, 1, 1, 1)
    before = _content(ros_graph, probe.recall), _store_state(memory.store)

    # the latched O_t would reach the new memory node again: not part of this comparison
    probe_node = next(n for n in ros_graph.nodes if n.get_name() == 'memory_probe')
    probe_node.destroy_publisher(probe.objects)
    memory = _restart(ros_graph, memory, store=str(path), snapshot_every=snapshot_every)
    assert memory.skipped_rows == []
    if snapshot_every:   # the snapshot on stop holds everything: one anchor row is left
        assert len(memory.journal) == 1 and memory.snapshot_path.exists()
    else:
        assert len(memory.journal) == 17 and not memory.snapshot_path.exists()
    after = _content(ros_graph, probe.recall), _store_state(memory.store)
    assert after == before

    probe.observations.publish(observation('e6'))                         # still ingesting
    assert ros_graph.spin_until(lambda: memory.store.totals().observations == 6)
    assert memory.journal.last_seq() == 18      # after every row of before: none replaced


def test_a_compacted_journal_without_its_snapshot_is_refused(ros_graph, tmp_path):
    """Starting from the journal's tail alone would lose what the snapshot held: no start,
    and a message that says what to do; the snapshot back, the same K_t."""
    path = tmp_path / 'k.sqlite'
    memory = ros_graph.add(MemoryNode, store=str(path), snapshot_every=3)
    probe = Probe(ros_graph)
    for i in range(1, 8):
        probe.observations.publish(observation(f'e{i}', stamp_sec=i))
    assert ros_graph.spin_until(lambda: memory.store.totals().observations == 7)
    # compacted behind the snapshots (written by a child process while memory went on)
    assert ros_graph.spin_until(lambda: memory.journal.first_seq() > 1)
    ros_graph.executor.remove_node(memory)
    ros_graph.nodes.remove(memory)
    memory.destroy_node()
    snapshot = path.with_name(path.name + '.snapshot')
    moved = snapshot.rename(tmp_path / 'elsewhere')
    with pytest.raises(ValueError, match='restore that snapshot, or rebuild'):
        ros_graph.add(MemoryNode, store=str(path))
    moved.rename(snapshot)
    memory = ros_graph.add(MemoryNode, store=str(path))
    assert memory.store.totals().observations == 7


def test_memory_refuses_to_start_on_a_file_that_is_no_journal(ros_graph, tmp_path):
    path = tmp_path / 'k.sqlite'
    path.write_text('my notes')
    with pytest.raises(ValueError, match='not a TLI memory journal'):
        ros_graph.add(MemoryNode, store=str(path))
    assert path.read_text() == 'my notes'


def _bag(path, namespace: str = '/') -> list[tuple[str, bytes]]:
    """A bag as the recorder writes it; returns memory's (topic, data) in bag time order."""
    wanted = {topics.resolve(topic, namespace):
              (msgtype, LATCHED_QOS if topic == topics.LEARNING_OBJECTS else EVENT_QOS)
              for topic, msgtype in topics.RECORDED_EVENTS.items()}
    messages = [
        (30, topics.OBSERVATIONS, observation('e2', stamp_sec=2)),
        (10, topics.OBSERVATIONS, observation('e1', stamp_sec=1)),
        (20, topics.EPISODES, Episode(episode_id='e1')),                 # not memory's topic
        (40, topics.LABELS, LabelFeedback(episode_id='e1', label='x')),
        (50, topics.PLANS, LearningPlan(plan_id='p1')),
        (60, topics.LEARNING_OBJECTS, LearningObjects(revision=1)),
        (70, topics.EXECUTIONS, routine_execution('x1', 'r', 'g')),
        (80, topics.ACTION_STEPS, ActionStep(execution_id='x1', index=0, action='press:a')),
    ]
    # serialized once: CDR padding bytes are not deterministic between serializations
    written = [(stamp, topics.resolve(topic, namespace), serialize_message(msg))
               for stamp, topic, msg in messages]
    with BagWriter(path, wanted) as bag:
        for stamp, topic, data in written:
            bag.write(topic, stamp, data)
    return [(t, d) for _, t, d in sorted(written)
            if topics.relative(t, namespace) in topics.MEMORY_INPUTS]


def test_rebuild_from_a_bag_gives_memory_the_bags_content(ros_graph, tmp_path, capsys):
    expected = _bag(tmp_path / 'bag')
    store = tmp_path / 'k.sqlite'
    assert rebuild.main(['--store', str(store), str(tmp_path / 'bag')]) == 0
    with Journal(store) as journal:
        assert [(r.topic, r.data) for r in journal.replay()] == expected
    assert rebuild.main(['--store', str(store), str(tmp_path / 'bag')]) == 2
    assert 'already holds 7' in capsys.readouterr().err
    assert rebuild.main(['--store', str(store), '--append', str(tmp_path / 'bag')]) == 0
    assert rebuild.main(['--store', str(tmp_path / 'k2.sqlite'), str(tmp_path / 'nope')]) == 2

    assert rebuild.rebuild(tmp_path / 'k3.sqlite', [tmp_path / 'bag']) == 7
    memory = ros_graph.add(MemoryNode, store=str(tmp_path / 'k3.sqlite'))
    totals = memory.store.totals()
    assert (totals.observations, totals.labelled) == (2, 1)
    assert [r.episode_id for r in memory.store.observations().records] == ['e1', 'e2']
    assert {k: v for k, v in totals.events.items() if v} == \
        {'plan': 1, 'learning_objects': 1, 'execution': 1, 'action_step': 1}


def test_rebuild_takes_the_namespace_the_graph_ran_in(tmp_path):
    # a graph in /robot1 records /robot1/tli/...: rebuilt with that namespace, not without it
    expected = _bag(tmp_path / 'bag', namespace='/robot1')
    assert expected and all(t.startswith('/robot1/tli/') for t, _ in expected)
    assert rebuild.rebuild(tmp_path / 'root.sqlite', [tmp_path / 'bag']) == 0
    assert rebuild.rebuild(tmp_path / 'ns.sqlite', [tmp_path / 'bag'],
                           namespace='/robot1') == len(expected)
    with Journal(tmp_path / 'ns.sqlite') as journal:
        assert [(r.topic, r.data) for r in journal.replay()] == expected
