"""A bag with the sensors drives the graph again, without any simulator.

Recorded: a composed graph with the simulator presents labelled episodes and adapts (evidence
from memory only: the situation's episodes, verified on repeated splits), the recorder keeping
the camera, the scale, the episodes and the labels. Rerun: perception, memory, learning and
thinking with no simulator, fed by `replay` (a real process) with the sensor topics, episodes
and labels of that bag alone; the observations perception makes are feature-equal to the
recorded ones, and the same Adapt reaches the same verified update.
"""

import subprocess

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rosbags.rosbag2 import Reader

from tli_bringup.driver import WorldDriver
from tli_bringup.graph import compose, composed_graph, destroy, executable
from tli_bringup.graph_config import GraphConfig
from tli_bringup.graph_config import node_parameters
from tli_common import topics
from tli_common.bag_format import build_typestore

EPISODES = 48
THINKING = {'evidence_batch': 0, 'holdout_batch': 0, 'verify.repeats': 6}
REPLAYED = [topics.COLOR_IMAGE, topics.DEPTH_IMAGE, topics.CAMERA_INFO, topics.SCALE_WRENCH,
            topics.EPISODES, topics.LABELS]


def _recorded_observations(bag) -> dict[str, dict[str, np.ndarray]]:
    store = build_typestore()
    out = {}
    with Reader(bag) as reader:
        wanted = [c for c in reader.connections
                  if c.topic == topics.resolve(topics.OBSERVATIONS)]
        for conn, _, raw in reader.messages(connections=wanted):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            out[msg.episode_id] = {f.name: np.asarray(f.values) for f in msg.features}
    return out


def _update(driver, result):
    final = driver.objects[-1]
    accepted = [v for v in driver.verifications if v.accepted]
    return (result.accepted_updates, sorted(final.input_features),
            [(v.mean_improvement, v.win_fraction) for v in accepted])


def test_a_sensor_bag_alone_drives_perception_memory_learning_and_thinking(tmp_path):
    bag = tmp_path / 'recorded'
    config = GraphConfig(seed=31, bag=str(bag), record_sensors=True, thinking_overrides=THINKING,
                         recognition=False)
    with composed_graph(config) as driver:
        driver.wait_for_graph()
        ids = driver.present(EPISODES, labelled=True)
        driver.wait_in_memory(ids, labelled=True)
        first = driver.adapt(episode_ids=ids)
        recorded_update = _update(driver, first)
    assert recorded_update[0] >= 1, 'the recorded run adopted nothing'
    recorded = _recorded_observations(bag)
    assert set(ids) <= set(recorded)

    # the rerun: no simulator, no recorder; the nodes as a robot runs them (own clock)
    params = node_parameters(GraphConfig(seed=31, thinking_overrides=THINKING))
    params = {name: {**values, 'use_sim_time': False} for name, values in params.items()
              if name in ('memory_node', 'learning_node', 'thinking_node', 'perception_node')}
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes = compose(context, executor, params)
    driver = WorldDriver(spin_once=lambda t: executor.spin_once(timeout_sec=t), context=context)
    executor.add_node(driver)
    nodes.append(driver)
    replay = None
    try:
        driver.wait_for_subscribers([(topics.COLOR_IMAGE, 1), (topics.EPISODES, 1),
                                     (topics.LABELS, 1)], 30.0)
        driver.settle()
        replay = subprocess.Popen(
            [str(executable('tli_bringup', 'replay')), str(bag), '--rate', '2',
             '--wait-for-subscribers', '30', '--topics',
             *[topics.resolve(t) for t in REPLAYED]],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        driver.spin_until(lambda: set(ids) <= set(driver.observations), 180.0,
                          'the replayed episodes observed')
        driver.wait_in_memory(ids, labelled=True, timeout=60.0)
        for episode in ids:   # perception makes the same observation of the same frames
            again = {f.name: np.asarray(f.values) for f in driver.observations[episode].features}
            assert again.keys() == recorded[episode].keys(), episode
            for name, values in again.items():
                np.testing.assert_allclose(values, recorded[episode][name], rtol=1e-9,
                                           atol=1e-12, err_msg=f'{episode} {name}')
        second = driver.adapt(episode_ids=ids)
        assert _update(driver, second) == recorded_update
    finally:
        if replay is not None:
            out, _ = replay.communicate(timeout=60)
        destroy(executor, nodes)
        executor.shutdown()
        rclpy.try_shutdown(context=context)
    assert replay.returncode == 0, out
