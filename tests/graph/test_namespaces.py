"""The graph in a namespace, as `tli_graph` starts it for a user's robot (real processes).

Two graphs on one domain, in /robot1 and /robot2: nothing one publishes reaches the other, and
each has its own simulated clock. In processes mode, the user's ``--ros-args`` reach every node,
and a terminal's Ctrl-C (SIGINT to its process group) or SIGTERM stops every node, none left over
and none with a traceback.
"""

import os
import pathlib
import signal
import subprocess
import time

import pytest
import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from tli_bringup.driver import WorldDriver
from tli_bringup.graph import executable
from tli_msgs.msg import Observation
from tli_msgs.srv import Recall

from tli_common import topics
from tli_common.qos import EVENT_QOS


def _tli_graph(log_dir: pathlib.Path, *args: str) -> subprocess.Popen:
    log_dir.mkdir(parents=True, exist_ok=True)
    out = open(log_dir / 'tli_graph.out', 'w')  # noqa: SIM115 (closed with the process)
    return subprocess.Popen([str(executable('tli_bringup', 'tli_graph')), '--log-dir',
                             str(log_dir), *args], stdout=out, stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(proc: subprocess.Popen, sig=signal.SIGTERM, timeout: float = 20.0) -> float:
    started = time.monotonic()
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        pytest.fail(f'tli_graph did not stop within {timeout} s of {sig.name}')
    return time.monotonic() - started


class Robot:
    """A driver of one namespaced graph: own context whose global arguments set the namespace."""

    def __init__(self, namespace: str) -> None:
        self.context = Context()
        rclpy.init(context=self.context, args=['--ros-args', '-r', f'__ns:={namespace}'])
        self.executor = SingleThreadedExecutor(context=self.context)
        self.driver = WorldDriver(spin_once=lambda t: self.executor.spin_once(timeout_sec=t),
                                  context=self.context)
        self.executor.add_node(self.driver)

    def close(self) -> None:
        self.executor.remove_node(self.driver)
        self.driver.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


def test_two_graphs_in_two_namespaces_do_not_cross(tmp_path):
    graphs = [_tli_graph(tmp_path / f'robot{i}', '--mode', 'composed', '--namespace',
                         f'/robot{i}', '--seed', str(i)) for i in (1, 2)]
    robots = []
    try:
        robots = [Robot('/robot1'), Robot('/robot2')]
        one, two = robots
        assert one.driver.get_namespace() == '/robot1'
        # a root-namespace probe listens to both graphs by their fully qualified names
        probe = rclpy.create_node('probe', context=one.context, use_global_arguments=False)
        one.executor.add_node(probe)
        seen = {ns: [] for ns in ('/robot1', '/robot2', '/')}
        clocks = {ns: [] for ns in ('/robot1', '/robot2', '/')}
        for ns in seen:
            probe.create_subscription(Observation, topics.resolve(topics.OBSERVATIONS, ns),
                                      lambda m, n=ns: seen[n].append(m.episode_id), EVENT_QOS)
            probe.create_subscription(Clock, topics.resolve('clock', ns),
                                      lambda m, n=ns: clocks[n].append(m), 10)
        for robot in robots:
            robot.driver.wait_for_graph(timeout=120.0)
        # tli_graph's parameters reached the nodes in their namespace (its own seed per graph)
        for i, robot in enumerate(robots, start=1):
            ask = robot.driver.create_client(GetParameters, 'thinking_node/get_parameters')
            answer = robot.driver.call(ask, GetParameters.Request(names=['seed']))
            assert answer.values[0].integer_value == i

        ids = one.driver.present(3, labelled=True)
        one.driver.wait_in_memory(ids, labelled=True)
        one.driver.settle(2.0)
        assert sorted(seen['/robot1']) == sorted(ids)
        assert seen['/robot2'] == [] and seen['/'] == []
        assert clocks['/robot1'] and clocks['/robot2'] and clocks['/'] == []

        # robot2's memory holds nothing of robot1's, and what robot2 sees stays its own
        everything = two.driver.call(two.driver._recall, Recall.Request(
            kind=Recall.Request.KIND_OBSERVATIONS, max_results=100))
        assert list(everything.observations) == []
        theirs = two.driver.present(2, labelled=True)
        two.driver.wait_in_memory(theirs, labelled=True)
        one.driver.settle(2.0)
        assert sorted(seen['/robot1']) == sorted(ids) and seen['/'] == []
        assert sorted(seen['/robot2']) == sorted(theirs)
    finally:
        for robot in robots:
            robot.close()
        elapsed = [_stop(g) for g in graphs]
    assert all(e < 10.0 for e in elapsed), elapsed
    for i in (1, 2):
        text = (tmp_path / f'robot{i}' / 'tli_graph.out').read_text()
        assert 'Traceback' not in text, text[text.find('Traceback') - 500:]


@pytest.mark.parametrize('how', ['ctrl-c', 'sigterm'])
def test_processes_take_the_users_ros_args_and_stop_on_a_signal(tmp_path, how):
    user = tmp_path / 'user.yaml'
    user.write_text('/robot3/thinking_node:\n  ros__parameters:\n    seed: 4242\n')
    log_dir = tmp_path / 'logs'
    graph = _tli_graph(log_dir, '--scenario', 'washing_machine', '--namespace', '/robot3',
                       '--strategy', 'no_improvement', '--seed', '7',
                       '--ros-args', '--params-file', str(user))
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('asker', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = node.create_client(GetParameters, '/robot3/thinking_node/get_parameters')
        deadline = time.monotonic() + 120.0
        while not client.service_is_ready():
            assert time.monotonic() < deadline, 'thinking_node did not come up in /robot3'
            assert graph.poll() is None, (log_dir / 'tli_graph.out').read_text()
            executor.spin_once(timeout_sec=0.1)
        future = client.call_async(GetParameters.Request(names=['seed', 'strategy']))
        while not future.done():
            assert time.monotonic() < deadline, 'no answer from thinking_node'
            executor.spin_once(timeout_sec=0.1)
        seed, strategy = future.result().values
        assert seed.integer_value == 4242          # the user's file won over tli_graph's
        assert strategy.string_value == 'no_improvement'   # tli_graph's own still there
        wanted = {'memory_node', 'learning_node', 'thinking_node', 'device_sim_node',
                  'display_node'}
        while not wanted <= {n for n, ns in node.get_node_names_and_namespaces()
                             if ns == '/robot3'}:     # every node came up in the namespace
            assert time.monotonic() < deadline, node.get_node_names_and_namespaces()
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
        # a terminal's Ctrl-C goes to the foreground process group: tli_graph's only;
        # `kill` sends SIGTERM to tli_graph itself
        started = time.monotonic()
        if how == 'ctrl-c':
            os.killpg(graph.pid, signal.SIGINT)
        else:
            graph.send_signal(signal.SIGTERM)
        graph.wait(20.0)
        elapsed = time.monotonic() - started
    assert elapsed < 5.0 + 1.0, elapsed
    left = subprocess.run(['pgrep', '-f', str(log_dir)], capture_output=True, text=True)
    assert left.stdout.strip() == '', f'nodes left running: {left.stdout}'
    logs = {p.name: p.read_text() for p in log_dir.glob('*.log')}
    assert set(logs) >= {'memory_node.log', 'thinking_node.log', 'device_sim_node.log'}
    for name, text in logs.items():
        assert 'Traceback' not in text, (name, text[-2000:])
