"""Simulated robot node: the pybullet world behind standard ROS sensor topics and TLI services.

Publishes colour and depth images, camera info, the scale's measured load and /clock; presents
objects on request (PlaceObject), resets, answers the evaluator's ground-truth queries and runs
ExecuteActions goals. The teacher's label feedback is published only when a request asks for it.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image
from tli_common import topics
from tli_common.conversions import ns_to_stamp
from tli_common.node_main import run_node
from tli_common.qos import EVENT_QOS, SENSOR_QOS
from tli_msgs.action import ExecuteActions
from tli_msgs.msg import Episode, LabelFeedback
from tli_msgs.srv import EpisodeTruth, PlaceObject, ResetWorld

from tli_sim.scenario import load_scenario, ScenarioError
from tli_sim.world import World

ACTIONS = ('place_object', 'observe', 'home')


class SimNode(Node):
    """Owns one World and publishes what its camera and scale sense."""

    def __init__(self, **kwargs) -> None:
        super().__init__('sim_node', **kwargs)
        self.declare_parameter('scenario', 'feature_adaptation', ParameterDescriptor(
            description='scenario file path or name in share/tli_sim/scenarios', read_only=True))
        self.declare_parameter('seed', 0, ParameterDescriptor(
            description='world seed (episodes, instances and sensor noise)', read_only=True))
        self.declare_parameter('frame_id', 'camera_color_optical_frame', ParameterDescriptor(
            description='frame of the camera images', read_only=True))
        self.declare_parameter('clock_period', 0.1, ParameterDescriptor(
            description='[s] wall period of /clock republishing', read_only=True))
        try:
            scenario = load_scenario(self.get_parameter('scenario').value)
        except (ScenarioError, OSError) as exc:
            raise ScenarioError(f'sim_node cannot load its scenario: {exc}') from exc
        self._frame = self.get_parameter('frame_id').value
        self.world = World(scenario, seed=int(self.get_parameter('seed').value))

        self._pub_color = self.create_publisher(Image, topics.COLOR_IMAGE, SENSOR_QOS)
        self._pub_depth = self.create_publisher(Image, topics.DEPTH_IMAGE, SENSOR_QOS)
        self._pub_info = self.create_publisher(CameraInfo, topics.CAMERA_INFO, SENSOR_QOS)
        self._pub_wrench = self.create_publisher(WrenchStamped, topics.SCALE_WRENCH, SENSOR_QOS)
        self._pub_clock = self.create_publisher(Clock, '/clock', 10)
        self._pub_episode = self.create_publisher(Episode, topics.EPISODES, EVENT_QOS)
        self._pub_label = self.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)
        self.create_service(PlaceObject, topics.PLACE_OBJECT, self._on_place)
        self.create_service(ResetWorld, topics.RESET_WORLD, self._on_reset)
        self.create_service(EpisodeTruth, topics.EPISODE_TRUTH, self._on_truth)
        self._actions = ActionServer(
            self, ExecuteActions, topics.EXECUTE_ACTIONS, execute_callback=self._execute,
            goal_callback=lambda _: GoalResponse.ACCEPT,
            cancel_callback=lambda _: CancelResponse.ACCEPT)
        self.create_timer(float(self.get_parameter('clock_period').value), self._publish_clock)
        self._publish_clock()
        self.get_logger().info(f'world {scenario.name!r} ready (seed '
                               f'{self.get_parameter("seed").value})')

    # ------------------------------------------------------------------ publishing
    def _publish_clock(self) -> Time:
        stamp = ns_to_stamp(self.world.sim_time_ns)
        self._pub_clock.publish(Clock(clock=stamp))
        return stamp

    def _publish_frame(self, labelled: bool, category: str) -> Time:
        """One frame set: Episode, colour, depth, camera info and wrench with one stamp."""
        stamp = self._publish_clock()
        rgb, depth = self.world.render()
        width, height, fx, fy, cx, cy = self.world.camera_intrinsics()
        episode = Episode(episode_id=self.world.episode_id, labelled=labelled)
        episode.header.stamp = stamp
        episode.header.frame_id = self._frame
        self._pub_episode.publish(episode)
        color = Image(height=height, width=width, encoding='rgb8', is_bigendian=0,
                      step=width * 3, data=np.ascontiguousarray(rgb, dtype=np.uint8).tobytes())
        depth_msg = Image(height=height, width=width, encoding='32FC1', is_bigendian=0,
                          step=width * 4,
                          data=np.ascontiguousarray(depth, dtype=np.float32).tobytes())
        info = CameraInfo(height=height, width=width, distortion_model='plumb_bob',
                          d=[0.0] * 5, k=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
                          r=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                          p=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])
        for msg in (color, depth_msg, info):
            msg.header.stamp = stamp
            msg.header.frame_id = self._frame
        wrench = WrenchStamped()
        wrench.header.stamp = stamp
        wrench.header.frame_id = 'scale_link'
        wrench.wrench.force.z = float(self.world.scale_force())
        self._pub_color.publish(color)
        self._pub_depth.publish(depth_msg)
        self._pub_info.publish(info)
        self._pub_wrench.publish(wrench)
        if labelled:
            label = LabelFeedback(episode_id=self.world.episode_id, label=category)
            label.header.stamp = stamp
            self._pub_label.publish(label)
        return stamp

    # ------------------------------------------------------------------ services
    def _place(self, name: str, labelled: bool) -> tuple[str, Time]:
        truth = self.world.place_object(name or None)
        return truth.episode_id, self._publish_frame(labelled, truth.category)

    def _on_place(self, request: PlaceObject.Request, response: PlaceObject.Response):
        try:
            response.episode_id, response.stamp = self._place(request.object_name,
                                                              request.provide_label)
            response.success = True
        except ValueError as exc:
            response.success = False
            response.message = str(exc)
            self.get_logger().warning(f'place_object refused: {exc}')
        return response

    def _on_reset(self, request: ResetWorld.Request, response: ResetWorld.Response):
        try:
            self.world.reset(int(request.seed))
            self._publish_clock()
            response.success = True
            response.message = f'world reset with seed {request.seed}'
        except ValueError as exc:
            response.success = False
            response.message = str(exc)
        return response

    def _on_truth(self, request: EpisodeTruth.Request, response: EpisodeTruth.Response):
        try:
            truth = self.world.truth(request.episode_id)
        except KeyError:
            response.success = False
            response.message = f'unknown episode {request.episode_id!r}'
            return response
        response.success = True
        response.object_name = truth.object_name
        response.category = truth.category
        return response

    # ------------------------------------------------------------------ actions
    def _execute(self, goal_handle) -> ExecuteActions.Result:
        result = ExecuteActions.Result()
        unknown = [a for a in goal_handle.request.actions if a not in ACTIONS]
        if unknown:
            goal_handle.abort()
            result.message = f'unknown action(s) {unknown}; supported: {list(ACTIONS)}'
            self.get_logger().warning(result.message)
            return result
        for index, action in enumerate(goal_handle.request.actions):
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                result.message = f'cancelled after {index} steps'
                return result
            if action == 'place_object':
                episode_id, _ = self._place('', True)
                outcome = f'presented episode {episode_id}'
            elif action == 'observe':
                self.world.step(self.world.scenario.world.physics.observe_steps)
                self._publish_frame(False, '')
                outcome = f'observed episode {self.world.episode_id or "(empty scene)"}'
            else:
                self.world.home()
                outcome = 'arm at home'
            result.outcomes.append(outcome)
            result.executed_steps = index + 1
            goal_handle.publish_feedback(ExecuteActions.Feedback(step=index, action=action,
                                                                 outcome=outcome))
        goal_handle.succeed()
        result.success = True
        result.message = f'{result.executed_steps} actions executed'
        return result

    def destroy_node(self) -> None:
        self.world.close()
        super().destroy_node()


def main(args=None) -> None:
    run_node(SimNode, args)


if __name__ == '__main__':
    main()
