"""The whole TLI graph over real rclpy: composed in one executor, and as separate processes.

Both run the feature-adaptation loop on a small protocol and check what a user would check: the
useful feature is adopted, nothing else is, O_t is republished, every event is in the bag (read
back with rosbags), and bad input is answered with a clear error while the graph keeps working.
"""

import math
import os
import pathlib

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rosbags.rosbag2 import Reader
from tli_bringup.driver import DriverError, WorldDriver
from tli_bringup.graph import composed_graph, start_processes, stop_processes
from tli_bringup.graph_config import GraphConfig, node_parameters
from tli_common import topics
from tli_common.bag_format import build_typestore
from tli_msgs.msg import EvidenceRequest, Feature, Observation
from tli_msgs.srv import Learn, PlaceObject, Recognize
from tli_sim.scenario import load_scenario

SMALL = {'evidence_batch': 24, 'holdout_batch': 16, 'verify.repeats': 4}
TRAIN = 32


def _check_adaptation(driver: WorldDriver, result, useful: set[str]) -> None:
    initial = [o for o in driver.objects if o.revision == 0][0]
    final = driver.objects[-1]
    added = set(final.input_features) - set(initial.input_features)
    assert useful <= added, f'useful {useful} not adopted; added {added}'
    assert not added - useful, f'false acceptances {added - useful}'
    assert result.accepted_updates == len(useful)
    assert final.revision > initial.revision and final.model.model_id
    assert set(final.model.input_features) == set(final.input_features)
    assert final.relations and final.relations[0].model_id == final.model.model_id
    accepted = [v for v in driver.verifications if v.accepted]
    assert len(accepted) == len(useful)
    for v in accepted:
        assert v.mean_improvement >= 0.03 and v.lower_bound > 0
        assert v.holdout_candidate > v.holdout_baseline
    # the training batch and every fresh held-out batch the sequential check took (one, or
    # more while the gain there might still be chance)
    held = [e for e in driver.evidence if e.purpose == EvidenceRequest.PURPOSE_HOLDOUT
            and e.source == 'world']
    assert 1 <= len(held) <= 3 and all(e.records == SMALL['holdout_batch'] for e in held)
    assert driver.state.evidence_cost == SMALL['evidence_batch'] + SMALL['holdout_batch'] \
        * len(held)


def _check_bag(bag: pathlib.Path) -> None:
    store = build_typestore()
    with Reader(bag) as reader:
        counts = {topics.relative(c.topic): c.msgcount
                  for c in reader.connections}
        # Every event of an input adaptation; the open-set check runs only when memory holds
        # unlabelled observations, which this run never gives it; no device in this world.
        expected = set(topics.RECORDED_EVENTS) - {topics.OPEN_SET_CHECKS} - topics.DEVICE_EVENTS
        for topic in expected:
            assert counts.get(topic, 0) > 0, f'no {topic} in the bag: {counts}'
        last_objects = None
        for conn, _, raw in reader.messages():
            if conn.topic == topics.resolve(topics.LEARNING_OBJECTS):
                last_objects = store.deserialize_cdr(raw, conn.msgtype)
    assert last_objects is not None and last_objects.revision >= 2


def test_composed_graph_adapts_records_and_survives_bad_input(tmp_path):
    world = load_scenario('feature_adaptation')
    bag = tmp_path / 'bag'
    with composed_graph(GraphConfig(seed=11, bag=str(bag), thinking_overrides=SMALL)) as driver:
        driver.wait_for_graph()
        train = driver.present(TRAIN, labelled=True)
        driver.wait_in_memory(train, labelled=True)

        # Bad input on the way: malformed observations, bad service requests.
        bad = driver.create_publisher(Observation, topics.OBSERVATIONS, 10)
        bad.publish(Observation(episode_id='bad-1', features=[
            Feature(name='x', values=[1.0]), Feature(name='x', values=[2.0])]))
        bad.publish(Observation(episode_id='bad-2',
                                features=[Feature(name='x', values=[math.nan])]))
        bad.publish(Observation(episode_id='', features=[Feature(name='x', values=[1.0])]))
        with pytest.raises(DriverError, match='object'):
            driver.call(driver._place, PlaceObject.Request(object_name='no-such-object'))
        learn = driver.create_client(Learn, topics.LEARN)
        with pytest.raises(DriverError):
            driver.call(learn, Learn.Request(features=['no-such-feature'],
                                             train_episode_ids=train))
        with pytest.raises(DriverError):
            driver.call(driver._recognize, Recognize.Request(model_id='no-such-model'))

        result = driver.adapt()
        _check_adaptation(driver, result, set(world.evaluation.useful_features))

        test = driver.present(30, labelled=False)
        final = driver.objects[-1]
        predicted = driver.recognize(test, final.model.model_id)
        assert np.mean([p == t for p, t in zip(predicted, driver.truth(test))]) >= 0.85
    _check_bag(bag)


def test_graph_as_separate_processes(tmp_path):
    bag = tmp_path / 'bag'
    params = node_parameters(GraphConfig(seed=12, bag=str(bag), thinking_overrides=SMALL))
    # A domain of its own, so that nothing of an earlier test in this process is discovered.
    domain = (int(os.environ['ROS_DOMAIN_ID']) + 1) % 230
    processes = start_processes(params, tmp_path / 'logs',
                                env={**os.environ, 'ROS_DOMAIN_ID': str(domain)})
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    executor = SingleThreadedExecutor(context=context)
    driver = WorldDriver(spin_once=lambda t: executor.spin_once(timeout_sec=t), context=context)
    executor.add_node(driver)
    try:
        driver.wait_for_graph(timeout=60.0)
        assert len({p.pid for p in processes.values()}) == len(params)
        train = driver.present(TRAIN, labelled=True)
        driver.wait_in_memory(train, labelled=True)
        result = driver.adapt()
        world = load_scenario('feature_adaptation')
        _check_adaptation(driver, result, set(world.evaluation.useful_features))
        assert all(p.poll() is None for p in processes.values()), 'a node process died'
    finally:
        executor.remove_node(driver)
        driver.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
        stop_processes(processes)
    for name, proc in processes.items():
        assert proc.returncode in (0, -2, 130), f'{name} exited with {proc.returncode}'
    _check_bag(bag)


def test_autonomous_thinking_adapts_without_a_goal():
    """With autonomous=true thinking starts the loop itself once enough labelled evidence came."""
    overrides = {**SMALL, 'autonomous': True, 'autonomous_period': 0.5, 'evaluate_every': 30}
    with composed_graph(GraphConfig(seed=13, thinking_overrides=overrides)) as driver:
        driver.wait_for_graph()
        driver.present(TRAIN, labelled=True)
        world = load_scenario('feature_adaptation')
        useful = set(world.evaluation.useful_features)
        driver.spin_until(lambda: useful <= set(driver.objects[-1].input_features), 120.0,
                          'thinking to adopt the useful feature by itself')
        driver.spin_until(lambda: driver.state.phase == 0 and driver.state.cycles >= 2, 60.0,
                          'thinking to settle')
        assert set(driver.objects[-1].input_features) - useful == \
            set(world.perception.initial_features)


def test_adapt_on_an_empty_graph_collects_evidence_and_adopts_a_feature():
    """No evidence is a need of its own: the plan collects labelled episodes from the world,
    then the loop goes on as usual (the useful feature is found and verified)."""
    world = load_scenario('feature_adaptation')
    with composed_graph(GraphConfig(seed=14, thinking_overrides=SMALL)) as driver:
        driver.wait_for_graph()
        result = driver.adapt(max_cycles=4)
        first = driver.plans[0]
        assert first.need.kind == 'no_evidence' and not first.evidence_source
        collected = [e for e in driver.evidence if e.plan_id == first.plan_id]
        assert collected and len(collected[0].episode_ids) >= SMALL['evidence_batch']
        assert result.cycles >= 3 and result.accepted_updates == 1 and not result.need_open
        added = set(driver.objects[-1].input_features) - set(world.perception.initial_features)
        assert added == set(world.evaluation.useful_features)
        selected = [p for p in driver.plans if p.evidence_source]
        assert selected[0].need.kind == 'insufficient_accuracy'
        assert selected[0].evidence_source in world.evaluation.useful_features
