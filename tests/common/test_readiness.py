"""The start-up handshake: a node's ~/ready answers success only once its endpoints matched."""

from std_msgs.msg import String
from std_srvs.srv import Trigger

from tli_common.qos import EVENT_QOS
from tli_common.readiness import Readiness


def test_ready_only_once_every_endpoint_matched_its_peers(ros_graph):
    node = ros_graph.node('ready_node')
    sub = node.create_subscription(String, '/ready_test/in', lambda m: None, EVENT_QOS)
    pub = node.create_publisher(String, '/ready_test/out', EVENT_QOS)
    readiness = Readiness(node, [sub, pub])
    asker = ros_graph.node('ready_asker')
    client = asker.create_client(Trigger, '/ready_node/ready')
    answer = ros_graph.call(client, Trigger.Request())
    assert not answer.success
    assert 'wait subscription /ready_test/in: 0 of 0 publisher(s) matched' in answer.message
    # a peer for one endpoint: still waiting for the other
    peer_pub = asker.create_publisher(String, '/ready_test/in', EVENT_QOS)
    assert ros_graph.spin_until(lambda: readiness.state()[1][0].startswith('ok'), 10.0)
    answer = ros_graph.call(client, Trigger.Request())
    assert not answer.success and 'wait publisher /ready_test/out' in answer.message
    asker.create_subscription(String, '/ready_test/out', lambda m: None, EVENT_QOS)
    assert ros_graph.spin_until(lambda: readiness.state()[0], 10.0)
    answer = ros_graph.call(client, Trigger.Request())
    assert answer.success, answer.message
    assert answer.message.splitlines() == [
        'ok  subscription /ready_test/in: 1 of 1 publisher(s) matched',
        'ok  publisher /ready_test/out: 1 of 1 subscription(s) matched']
    # a peer gone: waiting again (an endpoint with no peer is not ready)
    asker.destroy_publisher(peer_pub)
    assert ros_graph.spin_until(lambda: not readiness.state()[0], 10.0)


def test_tli_health_reports_what_a_node_waits_for(ros_graph):
    import subprocess

    from tli_bringup.graph import executable

    node = ros_graph.node('health_memory')
    sub = node.create_subscription(String, '/health_test/in', lambda m: None, EVENT_QOS)
    Readiness(node, [sub])
    tool = [str(executable('tli_bringup', 'tli_health')), '--nodes', 'health_memory',
            '--timeout', '10']       # it answers 'not ready' only once the timeout is over
    proc = subprocess.Popen(tool, stdout=subprocess.PIPE, text=True)
    ros_graph.spin_until(lambda: proc.poll() is not None, 60.0)   # answers it while waiting
    assert proc.returncode == 1
    out = proc.stdout.read()
    assert '/health_memory/ready: not ready' in out and 'wait subscription /health_test/in' in out
    ros_graph.node('health_peer').create_publisher(String, '/health_test/in', EVENT_QOS)
    tool[-1] = '40'                  # ends as soon as the node answers success
    proc = subprocess.Popen(tool, stdout=subprocess.PIPE, text=True)
    ros_graph.spin_until(lambda: proc.poll() is not None, 60.0)
    assert proc.returncode == 0, proc.stdout.read()
    assert proc.stdout.read().strip() == '/health_memory/ready: ready'


def test_unmatched_lists_the_in_process_pairs_that_have_not_matched(ros_graph):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from tli_common.readiness import unmatched

    a, b = ros_graph.node('pairs_a'), ros_graph.node('pairs_b')
    a.create_publisher(String, '/pairs_test/ok', EVENT_QOS)
    b.create_subscription(String, '/pairs_test/ok', lambda m: None, EVENT_QOS)
    a.create_publisher(String, '/pairs_test/alone', EVENT_QOS)   # no peer here: nothing owed
    assert ros_graph.spin_until(lambda: not unmatched([a, b]), 10.0), unmatched([a, b])
    # a best-effort publisher never matches a reliable subscription: both stay listed
    a.create_publisher(String, '/pairs_test/qos', QoSProfile(
        depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    b.create_subscription(String, '/pairs_test/qos', lambda m: None, EVENT_QOS)
    ros_graph.spin_for(0.5)
    assert sorted(unmatched([a, b])) == [
        'publisher /pairs_test/qos: 0 of 1 subscription(s) matched',
        'subscription /pairs_test/qos: 0 of 1 publisher(s) matched']
    # only the nodes asked about count: b alone owes nothing on the topics a publishes
    assert unmatched([b]) == []
