"""Helpers of the simulator tests: the sensor topics, a probe node, a simulator started for a
scenario."""

from geometry_msgs.msg import WrenchStamped
from rclpy.action import ActionClient
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image

from tli_common import topics
from tli_common.qos import EVENT_QOS, SENSOR_QOS
from tli_msgs.action import ExecuteActions
from tli_msgs.msg import Episode, LabelFeedback
from tli_msgs.srv import EpisodeTruth, PlaceObject, ResetWorld
from tli_sim.sim_node import SimNode


SENSORS = {'color': (Image, topics.COLOR_IMAGE), 'depth': (Image, topics.DEPTH_IMAGE),
           'info': (CameraInfo, topics.CAMERA_INFO),
           'wrench': (WrenchStamped, topics.SCALE_WRENCH)}


class Probe:
    """A test node that records everything the sim node publishes and calls its services."""

    def __init__(self, graph) -> None:
        self.graph = graph
        self.node = graph.node('sim_probe')
        self.got: dict[str, list] = {k: [] for k in (*SENSORS, 'episode', 'label', 'clock')}
        for key, (kind, topic) in SENSORS.items():
            self.node.create_subscription(kind, topic, self.got[key].append, SENSOR_QOS)
        self.node.create_subscription(Episode, topics.EPISODES, self.got['episode'].append,
                                      EVENT_QOS)
        self.node.create_subscription(LabelFeedback, topics.LABELS, self.got['label'].append,
                                      EVENT_QOS)
        self.node.create_subscription(Clock, '/clock', self.got['clock'].append, 10)
        self.place = self.node.create_client(PlaceObject, topics.PLACE_OBJECT)
        self.reset = self.node.create_client(ResetWorld, topics.RESET_WORLD)
        self.truth = self.node.create_client(EpisodeTruth, topics.EPISODE_TRUTH)
        self.actions = ActionClient(self.node, ExecuteActions, topics.EXECUTE_ACTIONS)

    def wait_connected(self, sim: SimNode) -> None:
        def connected():
            pubs = [sim._pub_color, sim._pub_depth, sim._pub_info, sim._pub_wrench,
                    sim._pub_episode, sim._pub_label]
            return all(p.get_subscription_count() > 0 for p in pubs)
        assert self.graph.spin_until(connected, 10.0), 'probe did not connect'

    def place_frame(self, name: str = '', label: bool = False) -> PlaceObject.Response:
        counts = {k: len(v) for k, v in self.got.items()}
        response = self.graph.call(self.place, PlaceObject.Request(object_name=name,
                                                                   provide_label=label))
        if response.success:
            keys = [*SENSORS, 'episode'] + (['label'] if label else [])
            assert self.graph.spin_until(
                lambda: all(len(self.got[k]) > counts[k] for k in keys), 10.0), 'frame missing'
        return response

    def run_goal(self, actions: list[str], cancel: bool = False):
        assert self.actions.wait_for_server(timeout_sec=5.0)
        feedback = []
        sent = self.actions.send_goal_async(
            ExecuteActions.Goal(routine_name='test', actions=actions),
            feedback_callback=lambda msg: feedback.append(msg.feedback))
        assert self.graph.spin_until(sent.done, 10.0)
        handle = sent.result()
        assert handle.accepted
        if cancel:
            cancelled = handle.cancel_goal_async()
            assert self.graph.spin_until(cancelled.done, 10.0)
        result = handle.get_result_async()
        assert self.graph.spin_until(result.done, 30.0), 'goal did not finish'
        return result.result().status, result.result().result, feedback


def start_sim(ros_graph, scenario: str):
    """A sim_node of the scenario (seed 3) and a Probe connected to it."""
    node = ros_graph.add(SimNode, scenario=scenario, seed=3)
    probe = Probe(ros_graph)
    probe.wait_connected(node)
    return node, probe
