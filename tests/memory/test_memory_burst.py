"""Memory under a burst (the installed memory_node, a separate process): 5,000 messages published
as fast as rclpy sends them, half of them malformed; every good observation and label is in
K_t afterwards, every bad one is counted, and the log says so without a line per message."""

import subprocess
import time

from tli_msgs.msg import Feature, LabelFeedback, Observation
from tli_msgs.srv import Recall

from tli_bringup.graph import executable
from tli_common import topics
from tli_common.qos import EVENT_QOS

GOOD = 1250          # observations, each with its label; as many malformed ones and bad labels


def _burst():
    """(message kind, message) in publishing order: good and bad interleaved."""
    nan = float('nan')
    out = []
    for i in range(GOOD):
        out.append(('obs', Observation(episode_id=f'good-{i:05d}', features=[
            Feature(name='shape', values=[1.0, 0.0, float(i % 7)]),
            Feature(name='size', values=[0.05 + i * 1e-5])])))
        bad = [Feature(name='shape', values=[nan, 0.0, 1.0])] if i % 2 else \
            [Feature(name='size', values=[1.0, 2.0], components=['only-one'])]
        out.append(('obs', Observation(episode_id=f'bad-{i:05d}', features=bad)))
        out.append(('label', LabelFeedback(episode_id=f'good-{i:05d}', label=f'c{i % 3}')))
        out.append(('label', LabelFeedback(episode_id=f'good-{i:05d}' if i % 2 else '',
                                           label='' if i % 2 else 'orphan')))
    return out


def start_memory(graph, log) -> tuple[subprocess.Popen, dict, object]:
    """The installed memory_node (its output in `log`), and a node of `graph` with publishers of
    observations and labels and a Recall client, once memory listens and answers."""
    with log.open('w') as out:
        proc = subprocess.Popen([str(executable('tli_memory', 'memory_node'))],
                                stdout=out, stderr=subprocess.STDOUT)
    node = graph.node('burst_source')
    pubs = {'obs': node.create_publisher(Observation, topics.OBSERVATIONS, EVENT_QOS),
            'label': node.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)}
    recall = node.create_client(Recall, topics.RECALL)
    if not graph.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values())
                            and recall.service_is_ready(), 30.0):
        proc.kill()
        proc.wait()
        raise AssertionError(f'memory_node did not come up (log: {log})')
    return proc, pubs, recall


def test_a_burst_of_5000_loses_no_good_record(tmp_path, ros_graph):
    log = tmp_path / 'memory.log'
    proc, pubs, recall = start_memory(ros_graph, log)
    try:
        burst = _burst()
        started = time.monotonic()
        for kind, msg in burst:
            pubs[kind].publish(msg)
        sent_in = time.monotonic() - started
        good = [f'good-{i:05d}' for i in range(GOOD)]

        def stored():
            request = Recall.Request(kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=good,
                                     labelled_only=True, without_features=True)
            return ros_graph.call(recall, request, timeout=30.0)

        deadline = time.monotonic() + 60.0
        answer = stored()
        while len(answer.episode_ids) < GOOD and time.monotonic() < deadline:
            ros_graph.spin_for(0.5)
            answer = stored()
    finally:
        proc.terminate()
        proc.wait(10)
    assert len(burst) == 5000 and sent_in < 10.0
    assert sorted(answer.episode_ids) == good, f'{GOOD - len(answer.episode_ids)} lost'
    assert answer.total_observations == GOOD          # no malformed one stored
    text = log.read_text()
    # counted, not a line per message: the first ten, then every hundredth, with the count
    # (the bad labels: half without episode id, half without label)
    for what in ('rejected observation', 'rejected label feedback'):
        assert text.count(f'{what}:') == 10 + GOOD // 100, (what, text.count(f'{what}:'))
        assert f'({GOOD - GOOD % 100} {what}(s) so far' in text
