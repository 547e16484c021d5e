"""The feature-adaptation graph as node processes with a state folder: after thinking adopted
a feature, thinking_node and memory_node are killed with SIGKILL and started again on the same
state. The restarted thinking republishes the O_t it had published (X_t, M_t, revision) with
the same learned Phi_t; the restarted memory holds every acknowledged observation and label;
learning retrains the model O_t names from memory; and a new Adapt finds nothing to learn."""

import json
import os
import signal
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from tli_bringup.driver import WorldDriver
from tli_bringup.graph import start_processes, stop_processes
from tli_bringup.graph_config import GraphConfig, node_parameters
from tli_msgs.srv import Recall
from tli_sim.scenario import load_scenario

SMALL = {'evidence_batch': 24, 'holdout_batch': 16, 'verify.repeats': 4}
TRAIN = 32
RESTARTED = ('memory_node', 'thinking_node')


def _objects(msg) -> tuple:
    return (msg.revision, tuple(msg.input_features), msg.model.model_id, tuple(msg.outputs))


def _labelled_ids(driver) -> list[str] | None:
    """Labelled episodes memory holds; None when no answer came within 3 s (after a kill -9
    the dead server stays discovered for a while and a request may go there)."""
    client = driver._recall
    future = client.call_async(Recall.Request(kind=Recall.Request.KIND_OBSERVATIONS,
                                              labelled_only=True))
    deadline = time.monotonic() + 3.0
    while not future.done() and time.monotonic() < deadline:
        driver._spin_once(0.05)
    if not future.done():
        client.remove_pending_request(future)
        return None
    return sorted(o.episode_id for o in future.result().observations)


def test_thinking_and_memory_survive_kill_9(tmp_path):
    state = tmp_path / 'state'
    params = node_parameters(GraphConfig(seed=21, thinking_overrides=SMALL,
                                         state_dir=str(state)))
    assert params['memory_node']['store'] == str((state / 'memory.sqlite').resolve())
    domain = (int(os.environ['ROS_DOMAIN_ID']) + 2) % 230
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain)}
    processes = start_processes(params, tmp_path / 'logs1', env=env)
    restarted = {}
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    executor = SingleThreadedExecutor(context=context)
    driver = WorldDriver(spin_once=lambda t: executor.spin_once(timeout_sec=t), context=context)
    executor.add_node(driver)
    try:
        driver.wait_for_graph(timeout=60.0)
        train = driver.present(TRAIN, labelled=True)
        driver.wait_in_memory(train, labelled=True)
        result = driver.adapt()
        useful = set(load_scenario('feature_adaptation').evaluation.useful_features)
        assert result.accepted_updates >= 1 and useful <= set(driver.objects[-1].input_features)
        before = _objects(driver.objects[-1])
        saved = json.loads((state / 'thinking.json').read_text())
        learned = saved['sources']['counts']
        assert any(s > 0 for arms in learned.values() for s, _ in arms.values())
        acknowledged = _labelled_ids(driver)
        assert acknowledged and set(train) <= set(acknowledged)

        for name in RESTARTED:
            os.kill(processes[name].pid, signal.SIGKILL)
            processes[name].wait(10)
            assert processes[name].returncode == -signal.SIGKILL
        seen = len(driver.objects)
        restarted = start_processes({n: params[n] for n in RESTARTED}, tmp_path / 'logs2',
                                    env=env)
        log = tmp_path / 'logs2' / 'thinking_node.log'
        driver.spin_until(lambda: 'restored O_t revision' in log.read_text(), 60.0,
                          'thinking to restore its state')
        driver.spin_until(lambda: len(driver.objects) > seen, 30.0, 'the restored O_t')
        assert _objects(driver.objects[-1]) == before
        driver.spin_until(lambda: driver.state is not None
                          and any(k.endswith(':' + f) for k in driver.state.preference_keys
                                  for f in useful), 30.0, 'the restored Phi_t')

        driver.spin_until(lambda: _labelled_ids(driver) == acknowledged, 90.0,
                          'memory to answer with every acknowledged observation')

        # the model O_t names still recognises
        test = driver.present(8, labelled=False)
        assert len(driver.recognize(test, before[2])) == len(test)

        again = driver.adapt()
        assert again.accepted_updates == 0 and _objects(driver.objects[-1])[1] == before[1]
        assert all(p.poll() is None for p in restarted.values())
    finally:
        executor.remove_node(driver)
        driver.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
        stop_processes(processes)
        stop_processes(restarted)
