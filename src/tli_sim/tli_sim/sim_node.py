"""Simulated robot node: the pybullet world behind standard ROS sensor topics and TLI services.

Publishes colour and depth images, camera info, the scale's measured load and /clock; presents
objects on request (PlaceObject, also again: revisits), resets, answers the evaluator's
ground-truth queries and runs ExecuteActions goals. The teacher's label feedback is published only
when a request asks for it and the teacher knows the object (the scenario's `labelled`).
"""

from __future__ import annotations

import sys
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.clock import Clock as RclpyClock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image
from tli_common import topics
from tli_common.conversions import ns_to_stamp
from tli_common.node_main import destroy_actions, run_node
from tli_common.parameters import Param, ParameterTable
from tli_common.qos import EVENT_QOS, SENSOR_QOS
from tli_common.readiness import Readiness
from tli_common.ros_async import sleep
from tli_msgs.action import ExecuteActions
from tli_msgs.msg import Episode, LabelFeedback
from tli_msgs.srv import EpisodeTruth, PlaceObject, ResetWorld, SelectWorld

from tli_sim.scenario import load_scenario, ScenarioError, shown
from tli_sim.world import World

ACTIONS = ('place_object', 'observe', 'home')
SCALE_FRAME = 'scale_link'
CLOCK_TOPIC = '/clock'
# Reliable publisher: compatible with rclpy's best-effort /clock subscription and with reliable
# recorders alike.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
_BIG_ENDIAN = int(sys.byteorder == 'big')


# -- core -> message conversion (the only place of this package that builds messages) --------

def color_msg(rgb: np.ndarray, stamp: Time, frame_id: str) -> Image:
    """H x W x 3 uint8 RGB -> sensor_msgs/Image rgb8."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f'expected an H x W x 3 uint8 image, got {rgb.dtype} {rgb.shape}')
    height, width = rgb.shape[:2]
    msg = Image(height=height, width=width, encoding='rgb8', is_bigendian=_BIG_ENDIAN,
                step=width * 3, data=np.ascontiguousarray(rgb).tobytes())
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    return msg


def depth_msg(depth: np.ndarray, stamp: Time, frame_id: str) -> Image:
    """H x W depth [m] -> sensor_msgs/Image 32FC1 (native byte order, flagged in is_bigendian)."""
    if depth.ndim != 2:
        raise ValueError(f'expected an H x W depth image, got shape {depth.shape}')
    height, width = depth.shape
    msg = Image(height=height, width=width, encoding='32FC1', is_bigendian=_BIG_ENDIAN,
                step=width * 4, data=np.ascontiguousarray(depth, dtype=np.float32).tobytes())
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    return msg


def camera_info_msg(intrinsics: tuple[int, int, float, float, float, float], stamp: Time,
                    frame_id: str) -> CameraInfo:
    """(width, height, fx, fy, cx, cy) of an undistorted pinhole camera -> CameraInfo."""
    width, height, fx, fy, cx, cy = intrinsics
    msg = CameraInfo(height=int(height), width=int(width), distortion_model='plumb_bob',
                     d=[0.0] * 5, k=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
                     r=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                     p=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    return msg


def wrench_msg(force_n: float, stamp: Time) -> WrenchStamped:
    """The scale's measured load [N] as force.z in the scale frame."""
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = SCALE_FRAME
    msg.wrench.force.z = float(force_n)
    return msg


class SimulatorNode(Node):
    """What the simulated robots share: the world's file and seed parameters, the camera's
    publishers, /clock from the simulated time, and stamps kept monotonic across resets.

    A subclass loads its world into self.world (see _load_world), then creates its own
    interfaces and calls _start_clock.
    """

    def __init__(self, name: str, world_parameter: str, default_world: str, world_text: str,
                 seed_text: str, frame_text: str, step_timeout: float, **kwargs) -> None:
        super().__init__(name, **kwargs)
        self._world_parameter = world_parameter
        self.parameters = ParameterTable((
            Param(world_parameter, default_world, world_text),
            Param('seed', -1, f'world seed ({seed_text}); -1: the scenario seed', low=-1,
                  high=2**31 - 1),
            Param('frame_id', 'camera_color_optical_frame', frame_text),
            Param('clock_period', 0.1,
                  '[s] wall period of republishing the current sim time on /clock', low=0.01,
                  high=10.0),
            Param('step_timeout', step_timeout,
                  '[s] default wall-time limit of one ExecuteActions step', low=0.1, high=600.0,
                  dynamic=True),
        ))
        self.parameters.declare(self)
        self.parameters.on_change(self)
        self._frame = str(self.get_parameter('frame_id').value)
        # Offset keeping the published time monotonic across resets (the world restarts at 0).
        self._time_offset_ns = 0
        self._pub_color = self.create_publisher(Image, topics.COLOR_IMAGE, SENSOR_QOS)
        self._pub_depth = self.create_publisher(Image, topics.DEPTH_IMAGE, SENSOR_QOS)
        self._pub_info = self.create_publisher(CameraInfo, topics.CAMERA_INFO, SENSOR_QOS)
        self._pub_clock = self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)

    def _load_world(self, load, world_class):
        """self.world from the world parameter's file (load) and the seed parameter; a bad
        file is logged as fatal and raised."""
        try:
            scenario = load(self.get_parameter(self._world_parameter).value)
        except ScenarioError as exc:
            self.get_logger().fatal(str(exc))
            raise
        seed = int(self.get_parameter('seed').value)
        self.world = world_class(scenario, seed=None if seed < 0 else seed)
        return scenario

    def _start_clock(self) -> Time:
        # A wall timer: simulated time only moves when the world is stepped.
        self._clock_timer = self.create_timer(
            float(self.get_parameter('clock_period').value), self._publish_clock,
            clock=RclpyClock(clock_type=ClockType.STEADY_TIME))
        return self._publish_clock()

    def _stamp(self) -> Time:
        return ns_to_stamp(self._time_offset_ns + self.world.sim_time_ns)

    def _publish_clock(self) -> Time:
        stamp = self._stamp()
        self._pub_clock.publish(Clock(clock=stamp))
        return stamp

    def _publish_camera(self, stamp: Time) -> None:
        """The camera's colour, depth and camera info, all with this stamp."""
        rgb, depth = self.world.render()
        self._pub_color.publish(color_msg(rgb, stamp, self._frame))
        self._pub_depth.publish(depth_msg(depth, stamp, self._frame))
        self._pub_info.publish(camera_info_msg(self.world.camera_intrinsics(), stamp,
                                               self._frame))

    def _reset_world(self, request: ResetWorld.Request,
                     response: ResetWorld.Response) -> ResetWorld.Response:
        if request.reseed_only:
            if not hasattr(self.world, 'reseed'):
                response.success = False
                response.message = 'this world cannot be reseeded without a reset'
                return response
            self.world.reseed(int(request.seed))
            response.success = True
            response.message = f'world reseeded with {request.seed}'
            return response
        try:
            restart_ns = self._time_offset_ns + self.world.sim_time_ns + self.world.time_step_ns
            self.world.reset(int(request.seed))
        except (ValueError, RuntimeError) as exc:
            response.success = False
            response.message = f'reset failed: {exc}'
            self.get_logger().error(response.message)
            return response
        self._time_offset_ns = restart_ns
        self._publish_clock()
        response.success = True
        response.message = f'world reset with seed {request.seed}'
        self.get_logger().info(response.message)
        return response


class SimNode(SimulatorNode):
    """Owns one World and publishes what its camera and scale sense."""

    def __init__(self, **kwargs) -> None:
        super().__init__(
            'sim_node', 'scenario', 'feature_adaptation',
            'scenario file path, or a name in share/tli_sim/scenarios',
            'episodes, instances and sensor noise',
            'frame of the camera images and the Episode header', 10.0, **kwargs)
        scenario = self._load_world(load_scenario, World)
        # The worlds the evaluator selected, by scenario file: kept, so that a world selected
        # again resumes (episode count, every episode's object for revisits).
        self._worlds: dict[str, World] = {str(scenario.path): self.world}
        self._pub_wrench = self.create_publisher(WrenchStamped, topics.SCALE_WRENCH, SENSOR_QOS)
        self._pub_episode = self.create_publisher(Episode, topics.EPISODES, EVENT_QOS)
        self._pub_label = self.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)
        # ready once every episode stream reaches its subscribers (perception, memory)
        self.readiness = Readiness(self, [self._pub_color, self._pub_depth, self._pub_info,
                                          self._pub_wrench, self._pub_episode,
                                          self._pub_label])
        self.create_service(PlaceObject, topics.PLACE_OBJECT, self._on_place)
        self.create_service(ResetWorld, topics.RESET_WORLD, self._reset_world)
        self.create_service(EpisodeTruth, topics.EPISODE_TRUTH, self._on_truth)
        self.create_service(SelectWorld, topics.SELECT_WORLD, self._on_select)
        self._actions = ActionServer(
            self, ExecuteActions, topics.EXECUTE_ACTIONS, execute_callback=self._execute,
            goal_callback=lambda _: GoalResponse.ACCEPT,
            cancel_callback=lambda _: CancelResponse.ACCEPT)
        self._start_clock()
        self.get_logger().info(f'world {scenario.name!r} ready (seed {self.world.seed}, '
                               f'{len(scenario.objects)} objects)')

    # -- publishing -------------------------------------------------------------------------

    def _publish_frame(self, label: str) -> Time:
        """One frame set with one stamp: Episode, colour, depth, camera info, wrench (+ label).

        label: the teacher's label to publish with it ('' none).
        """
        stamp = self._publish_clock()
        episode = Episode(episode_id=self.world.episode_id, labelled=bool(label))
        episode.header.stamp = stamp
        episode.header.frame_id = self._frame
        self._pub_episode.publish(episode)
        self._publish_camera(stamp)
        self._pub_wrench.publish(wrench_msg(self.world.scale_force(), stamp))
        if label:
            feedback = LabelFeedback(episode_id=self.world.episode_id, label=label,
                                     source=LabelFeedback.SOURCE_TEACHER)
            feedback.header.stamp = stamp
            self._pub_label.publish(feedback)
        return stamp

    def _place(self, name: str, provide_label: bool, revisit: str = '',
               anomaly: str = '') -> tuple[str, Time, bool]:
        """Present an object and publish its frame set: (episode id, stamp, labelled).

        revisit: an earlier episode whose object is presented again; anomaly: '' as the world
        draws, else forced (see World.place_object). ValueError for an unknown name, episode or
        anomaly. The label is published when asked for and the teacher knows the object.
        """
        home = self.world
        if revisit:   # the object of an earlier episode, in the world it was presented in
            self._switch(self._world_of(revisit))
        try:
            truth = self.world.place_object(name or None, revisit or None, anomaly or None)
            label = self.world.label(truth.episode_id) if provide_label else ''
            return truth.episode_id, self._publish_frame(label), bool(label)
        finally:
            self._switch(home)

    def _world_of(self, episode_id: str) -> World:
        for world in self._worlds.values():
            try:
                world.truth(episode_id)
                return world
            except ValueError:
                continue
        return self.world

    def _switch(self, world: World) -> None:
        """Present from another world; the published time goes on monotonically."""
        if world is self.world:
            return
        now = self._time_offset_ns + self.world.sim_time_ns + self.world.time_step_ns
        self._time_offset_ns = now - world.sim_time_ns
        self.world = world

    def _on_select(self, request: SelectWorld.Request,
                   response: SelectWorld.Response) -> SelectWorld.Response:
        try:
            scenario = load_scenario(request.scenario)
            key = str(scenario.path)
            response.built = key not in self._worlds
            if response.built:
                self._worlds[key] = World(scenario, seed=int(request.seed))
            self._switch(self._worlds[key])
        except (ScenarioError, ValueError, RuntimeError, OSError) as exc:
            response.success = False
            response.message = f'cannot select world {shown(repr(request.scenario))}: {exc}'
            self.get_logger().warning(response.message)
            return response
        self._publish_clock()
        response.success = True
        response.message = (f'world {scenario.name!r} ' + ('built with seed '
                            f'{request.seed}' if response.built else 'resumed'))
        self.get_logger().info(response.message)
        return response

    def _observe(self) -> str:
        if not self.world.episode_id:
            return 'nothing to observe: no object has been placed yet'
        self.world.step(self.world.scenario.world.physics.observe_steps)
        self._publish_frame('')
        return f'observed episode {self.world.episode_id}'

    # -- services ---------------------------------------------------------------------------

    def _on_place(self, request: PlaceObject.Request,
                  response: PlaceObject.Response) -> PlaceObject.Response:
        try:
            response.episode_id, response.stamp, response.labelled = self._place(
                request.object_name, request.provide_label, request.revisit_episode_id,
                request.anomaly)
        except ValueError as exc:
            response.success = False
            response.message = str(exc)
            self.get_logger().warning(f'place_object refused: {exc}')
            return response
        response.success = True
        response.message = f'episode {response.episode_id} presented' + (
            f' (revisit of {request.revisit_episode_id})' if request.revisit_episode_id else '')
        return response

    def _on_truth(self, request: EpisodeTruth.Request,
                  response: EpisodeTruth.Response) -> EpisodeTruth.Response:
        try:
            truth = self._world_of(request.episode_id).truth(request.episode_id)
        except ValueError as exc:
            response.success = False
            response.message = str(exc)
            return response
        response.success = True
        response.object_name = truth.object_name
        response.category = truth.category
        response.revisit_of = truth.revisit_of
        response.anomaly = truth.anomaly
        return response

    # -- actions ----------------------------------------------------------------------------

    def _run_action(self, action: str) -> str:
        if action == 'place_object':
            episode_id, _, _ = self._place('', True)
            return f'presented episode {episode_id}'
        if action == 'observe':
            return self._observe()
        self.world.home()
        return 'arm at home'

    async def _execute(self, goal_handle: ServerGoalHandle) -> ExecuteActions.Result:
        request = goal_handle.request
        result = ExecuteActions.Result()
        unknown = [a for a in request.actions if a not in ACTIONS]
        if unknown:
            result.message = (f'routine {request.routine_name!r}: unknown action(s) {unknown}; '
                              f'supported: {list(ACTIONS)}')
            self.get_logger().warning(result.message)
            goal_handle.abort()
            return result
        timeout = request.step_timeout or float(self.get_parameter('step_timeout').value)
        result.start_stamp = result.end_stamp = self._stamp()
        for index, action in enumerate(request.actions):
            # Yield to the executor between steps, so cancel requests and services get through.
            await sleep(self, 0.0)
            if goal_handle.is_cancel_requested:
                result.message = f'cancelled after {index} of {len(request.actions)} steps'
                goal_handle.canceled()
                return result
            started = time.monotonic()
            try:
                outcome = self._run_action(action)
            except (ValueError, RuntimeError) as exc:
                result.message = f'step {index} ({action}) failed: {exc}'
                self.get_logger().error(result.message)
                goal_handle.abort()
                return result
            stamp = self._stamp()
            result.outcomes.append(outcome)
            result.step_success.append(True)
            result.attempts.append(1)
            result.effect_stamps.append(stamp)
            result.executed_steps = index + 1
            result.end_stamp = stamp
            goal_handle.publish_feedback(ExecuteActions.Feedback(
                step=index, action=action, outcome=outcome, success=True, attempts=1,
                stamp=stamp, effect_stamp=stamp))
            elapsed = time.monotonic() - started
            if elapsed > timeout:
                result.message = (f'step {index} ({action}) took {elapsed:.2f} s, over its '
                                  f'{timeout:.2f} s limit')
                self.get_logger().error(result.message)
                goal_handle.abort()
                return result
        result.success = True
        result.message = f'{result.executed_steps} action(s) executed'
        goal_handle.succeed()
        return result

    def destroy_node(self) -> None:
        destroy_actions(self)
        for world in self._worlds.values():
            world.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(SimNode, args)


if __name__ == '__main__':
    main()
