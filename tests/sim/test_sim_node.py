"""sim_node over real rclpy: frame sets with one stamp, labels on request, services, actions."""

import numpy as np
import pytest
from action_msgs.msg import GoalStatus

from tli_common.conversions import stamp_to_ns
from tli_msgs.srv import EpisodeTruth, ResetWorld
from tli_sim.scenario import load_scenario
from tli_sim.sim_node import camera_info_msg, color_msg, depth_msg, wrench_msg
from sim_helpers import SENSORS, start_sim







@pytest.fixture
def sim(ros_graph):
    return start_sim(ros_graph, 'feature_adaptation')


def test_place_object_publishes_one_stamped_frame_set_and_a_label_only_when_asked(sim,
                                                                                  ros_graph):
    node, probe = sim
    response = probe.place_frame(label=False)
    assert response.success and response.episode_id
    stamp = stamp_to_ns(response.stamp)
    assert stamp > 0
    episode = probe.got['episode'][-1]
    assert episode.episode_id == response.episode_id and not episode.labelled
    for key in (*SENSORS, 'episode'):
        assert stamp_to_ns(probe.got[key][-1].header.stamp) == stamp, key
    ros_graph.spin_for(0.3)
    assert probe.got['label'] == []

    color, depth, info = probe.got['color'][-1], probe.got['depth'][-1], probe.got['info'][-1]
    camera = load_scenario('feature_adaptation').world.camera
    assert (color.width, color.height, color.encoding) == (camera.width, camera.height, 'rgb8')
    assert (depth.width, depth.height, depth.encoding) == (camera.width, camera.height, '32FC1')
    assert color.header.frame_id == depth.header.frame_id == 'camera_color_optical_frame'
    metres = np.frombuffer(bytes(depth.data), dtype=np.float32)
    assert 0.3 < float(np.median(metres)) < 0.6
    assert info.k[0] > 0 and info.distortion_model == 'plumb_bob' and not any(info.d)
    assert probe.got['wrench'][-1].header.frame_id == 'scale_link'
    assert probe.got['wrench'][-1].wrench.force.z > 0.5

    labelled = probe.place_frame(label=True)
    label = probe.got['label'][-1]
    assert label.episode_id == labelled.episode_id
    assert stamp_to_ns(label.header.stamp) == stamp_to_ns(labelled.stamp) > stamp
    assert probe.got['episode'][-1].labelled
    truth = ros_graph.call(probe.truth, EpisodeTruth.Request(episode_id=labelled.episode_id))
    assert truth.success and truth.category == label.label
    assert probe.got['clock'] and stamp_to_ns(probe.got['clock'][-1].clock) >= stamp


def test_bad_requests_are_refused_and_the_node_keeps_answering(sim, ros_graph):
    _, probe = sim
    bad = probe.place_frame('unicorn')
    assert not bad.success and 'unicorn' in bad.message and 'banana' in bad.message
    good = probe.place_frame('apple', label=True)
    assert good.success and probe.got['label'][-1].label == 'apple'
    missing = ros_graph.call(probe.truth, EpisodeTruth.Request(episode_id='nope'))
    assert not missing.success and 'nope' in missing.message


def test_reset_keeps_time_monotonic(sim, ros_graph):
    _, probe = sim
    first = probe.place_frame()
    reset = ros_graph.call(probe.reset, ResetWorld.Request(seed=21))
    assert reset.success
    second = probe.place_frame()
    assert stamp_to_ns(second.stamp) > stamp_to_ns(first.stamp)
    assert second.episode_id != first.episode_id


def test_execute_home_and_observe(sim, ros_graph):
    _, probe = sim
    placed = probe.place_frame()
    episodes = len(probe.got['episode'])
    status, result, feedback = probe.run_goal(['home', 'observe'])
    assert status == GoalStatus.STATUS_SUCCEEDED and result.success
    assert result.executed_steps == 2 and len(result.outcomes) == 2
    assert [(f.step, f.action) for f in feedback] == [(0, 'home'), (1, 'observe')]
    assert list(result.step_success) == [True, True] and list(result.attempts) == [1, 1]
    assert stamp_to_ns(result.end_stamp) == stamp_to_ns(feedback[-1].stamp) > 0
    assert ros_graph.spin_until(lambda: len(probe.got['episode']) > episodes, 5.0)
    observed = probe.got['episode'][-1]
    assert observed.episode_id == placed.episode_id
    assert stamp_to_ns(observed.header.stamp) > stamp_to_ns(placed.stamp)
    assert ros_graph.spin_until(
        lambda: stamp_to_ns(probe.got['color'][-1].header.stamp)
        == stamp_to_ns(observed.header.stamp), 5.0)


def test_execute_place_object_is_labelled(sim, ros_graph):
    _, probe = sim
    status, result, _ = probe.run_goal(['place_object'])
    assert status == GoalStatus.STATUS_SUCCEEDED
    assert ros_graph.spin_until(lambda: probe.got['label'], 5.0)
    assert probe.got['label'][-1].episode_id in result.outcomes[0]


def test_unknown_action_aborts_with_a_message(sim):
    _, probe = sim
    status, result, feedback = probe.run_goal(['home', 'fly'])
    assert status == GoalStatus.STATUS_ABORTED and not result.success
    assert 'fly' in result.message and 'observe' in result.message
    assert feedback == [] and result.executed_steps == 0


def test_cancelled_goal_is_cancelled(sim):
    _, probe = sim
    probe.place_frame()
    status, result, feedback = probe.run_goal(['observe'] * 200, cancel=True)
    assert status == GoalStatus.STATUS_CANCELED and not result.success
    assert len(feedback) < 200 and 'cancelled' in result.message


def test_message_conversions():
    from builtin_interfaces.msg import Time
    stamp = Time(sec=3, nanosec=5)
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    msg = color_msg(rgb, stamp, 'cam')
    assert (msg.height, msg.width, msg.step) == (2, 3, 9)
    assert np.array_equal(np.frombuffer(bytes(msg.data), np.uint8).reshape(2, 3, 3), rgb)
    depth = np.full((2, 3), 0.75, dtype=np.float32)
    dmsg = depth_msg(depth, stamp, 'cam')
    assert dmsg.step == 12 and np.allclose(np.frombuffer(bytes(dmsg.data), np.float32), 0.75)
    info = camera_info_msg((3, 2, 10.0, 11.0, 1.5, 0.5), stamp, 'cam')
    assert list(info.k) == [10.0, 0.0, 1.5, 0.0, 11.0, 0.5, 0.0, 0.0, 1.0]
    assert list(info.p)[:4] == [10.0, 0.0, 1.5, 0.0] and info.header.frame_id == 'cam'
    assert wrench_msg(2.5, stamp).wrench.force.z == 2.5
    with pytest.raises(ValueError):
        color_msg(depth, stamp, 'cam')
