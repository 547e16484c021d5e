"""The installed memory_node with a durable store, killed with SIGKILL and restarted: every
record it acknowledged (Recall reported it) is still there, and it keeps ingesting."""

import os
import pathlib
import signal
import sys
import time

from tli_msgs.msg import Evidence, LabelFeedback, LearningPlan, Observation, RoutineExecution
from tli_msgs.srv import Recall

from tli_bringup.graph import start_processes, stop_processes
from tli_common import topics
from tli_common.qos import EVENT_QOS

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'memory'))
from memory_helpers import observation, routine_execution  # noqa: E402

OBSERVATIONS = 300
BATCH = 50


def _observation(i: int) -> Observation:
    return observation(f'e{i}', [('f0', [float(i), -1.0]), ('f1', [i / 7.0])], stamp_sec=i)


class Client:
    """Publishers and the Recall client of the test node."""

    def __init__(self, graph):
        self.graph = graph
        node = graph.node('restart_probe')
        self.publishers = {
            'observations': node.create_publisher(Observation, topics.OBSERVATIONS, EVENT_QOS),
            'labels': node.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS),
            'plans': node.create_publisher(LearningPlan, topics.PLANS, EVENT_QOS),
            'evidence': node.create_publisher(Evidence, topics.EVIDENCE, EVENT_QOS),
            'executions': node.create_publisher(RoutineExecution, topics.EXECUTIONS, EVENT_QOS),
        }
        self.recall = node.create_client(Recall, topics.RECALL)

    def wait_for_memory(self, timeout: float = 60.0) -> None:
        assert self.graph.spin_until(
            lambda: self.recall.service_is_ready()
            and all(p.get_subscription_count() > 0 for p in self.publishers.values()), timeout), \
            'memory_node did not come up'

    def publish(self, name: str, msg) -> None:
        self.publishers[name].publish(msg)

    def ask(self, **fields) -> Recall.Response:
        """Call Recall, sending again when no answer came: after a kill -9 the dead server's
        endpoints stay discovered for a while, and a request may go to it or be sent before
        the new server matched the client."""
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            assert self.graph.spin_until(self.recall.service_is_ready, 30.0), 'no Recall service'
            future = self.recall.call_async(Recall.Request(**fields))
            if self.graph.spin_until(future.done, 3.0):
                answer = future.result()
                assert answer.success, answer.message
                return answer
            self.recall.remove_pending_request(future)
        raise AssertionError('Recall did not answer within 60 s')

    def content(self) -> dict:
        obs = self.ask(kind=Recall.Request.KIND_OBSERVATIONS)
        return {'observations': list(obs.observations), 'labels': list(obs.labels),
                'totals': (obs.total_observations, obs.total_labelled),
                'plans': list(self.ask(kind=Recall.Request.KIND_PLANS).plans),
                'evidence': list(self.ask(kind=Recall.Request.KIND_EVIDENCE).evidence),
                'executions': list(self.ask(kind=Recall.Request.KIND_EXECUTIONS).executions)}

    def until(self, predicate, timeout: float = 30.0) -> bool:
        """Ask Recall until predicate(content) holds (spinning between the answers)."""
        return self.graph.spin_until(lambda: predicate(self.content()), timeout)


def test_memory_survives_kill_9(ros_graph, tmp_path):
    store = tmp_path / 'state' / 'k.sqlite'
    params = {'memory_node': {'store': str(store)}}
    env = dict(os.environ)   # conftest's ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE
    processes = start_processes(params, tmp_path / 'logs1', env=env)
    restarted = {}
    try:
        client = Client(ros_graph)
        client.wait_for_memory()
        sent = {'observations': [], 'labels': [], 'plans': [], 'evidence': [], 'executions': []}
        for start in range(0, OBSERVATIONS, BATCH):
            for i in range(start, start + BATCH):
                sent['observations'].append(_observation(i))
                client.publish('observations', sent['observations'][-1])
                if i % 3:
                    label = LabelFeedback(episode_id=f'e{i}', label=f'c{i % 4}')
                    sent['labels'].append(label)
                    client.publish('labels', label)
            count = len(sent['observations'])
            assert client.until(lambda c: c['totals'][0] == count), f'{count} not acknowledged'
        for i in range(20):
            sent['plans'].append(LearningPlan(plan_id=f'p{i}', strategy='s'))
            client.publish('plans', sent['plans'][-1])
            sent['evidence'].append(Evidence(evidence_id=f'ev{i}', plan_id=f'p{i}',
                                             episode_ids=[f'e{i}']))
            client.publish('evidence', sent['evidence'][-1])
            sent['executions'].append(routine_execution(f'x{i}', 'r', f'g{i % 3}'))
            client.publish('executions', sent['executions'][-1])
        labelled = len(sent['labels'])
        # the acknowledgement: Recall reports every record
        assert client.until(lambda c: c['totals'] == (OBSERVATIONS, labelled)
                            and len(c['plans']) == len(c['evidence']) == len(c['executions'])
                            == 20)
        acknowledged = client.content()
        assert acknowledged['observations'] == sent['observations']
        assert acknowledged['plans'] == sent['plans']
        assert acknowledged['executions'] == sent['executions']

        memory = processes['memory_node']
        os.kill(memory.pid, signal.SIGKILL)
        memory.wait(10)
        assert memory.returncode == -signal.SIGKILL

        restarted = start_processes(params, tmp_path / 'logs2', env=env)
        log = tmp_path / 'logs2' / 'memory_node.log'
        assert ros_graph.spin_until(lambda: 'memory ready' in log.read_text(), 60.0)
        client.wait_for_memory()
        assert client.content() == acknowledged
        labels = {m.episode_id: m.label for m in sent['labels']}
        assert acknowledged['labels'] == [labels.get(o.episode_id, '')
                                          for o in sent['observations']]
        assert acknowledged['evidence'] == sent['evidence']

        # keeps ingesting; sent again until acknowledged, since the matched subscription may
        # still be the killed process's (a repeat is only counted as a duplicate)
        for _ in range(10):
            client.publish('observations', _observation(OBSERVATIONS))
            client.publish('labels', LabelFeedback(episode_id=f'e{OBSERVATIONS}', label='c0'))
            if client.until(lambda c: c['totals'] == (OBSERVATIONS + 1, labelled + 1), 3.0):
                break
        assert client.content()['totals'] == (OBSERVATIONS + 1, labelled + 1)
        assert restarted['memory_node'].poll() is None
    finally:
        stop_processes(processes)
        stop_processes(restarted)
    restored = f'({OBSERVATIONS + labelled + 60} journal row(s) replayed'
    assert restored in (tmp_path / 'logs2' / 'memory_node.log').read_text()


def test_memory_gets_what_was_published_while_it_was_down(ros_graph, tmp_path):
    """memory_node killed with -9 mid-run and restarted with its store: the events published
    while it was down reach it from the publishers' durable history, and what it held before
    is not ingested twice (no duplicate, no label conflict counted)."""
    store = tmp_path / 'state' / 'k.sqlite'
    params = {'memory_node': {'store': str(store)}}
    env = dict(os.environ)
    processes = start_processes(params, tmp_path / 'logs1', env=env)
    restarted = {}
    try:
        client = Client(ros_graph)
        client.wait_for_memory()
        before = [_observation(i) for i in range(40)]
        for msg in before:
            client.publish('observations', msg)
            client.publish('labels', LabelFeedback(episode_id=msg.episode_id, label='a'))
        client.publish('labels', LabelFeedback(episode_id='e0', label='b'))   # a conflict
        assert client.until(lambda c: c['totals'] == (40, 40))
        memory = processes['memory_node']
        os.kill(memory.pid, signal.SIGKILL)
        memory.wait(10)

        during = [_observation(i) for i in range(40, 100)]   # nobody keeps these but DDS
        for msg in during:
            client.publish('observations', msg)
            client.publish('labels', LabelFeedback(episode_id=msg.episode_id, label='c'))
        plan = LearningPlan(plan_id='while-down', strategy='s')
        client.publish('plans', plan)

        restarted = start_processes(params, tmp_path / 'logs2', env=env)
        client.wait_for_memory()
        assert client.until(lambda c: c['totals'] == (100, 100) and c['plans'] == [plan],
                            60.0), client.content()['totals']
        content = client.content()
        assert content['observations'] == before + during
        assert content['labels'] == ['b'] + ['a'] * 39 + ['c'] * 60
        log = (tmp_path / 'logs2' / 'memory_node.log').read_text()
        assert 'delivered again' in log, log
        assert 'duplicate observation' not in log and 'conflicting label' not in log, log
    finally:
        stop_processes(processes)
        stop_processes(restarted)
