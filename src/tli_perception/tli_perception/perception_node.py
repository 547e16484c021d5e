"""perception_node: turns colour, depth, camera info and scale data into Observation messages.

An *episode* is one synchronised frame set (colour, depth, camera info; the scale when there is
one). Which frame sets become episodes (``episode_source``):

* ``steady`` (the default: a camera on a robot): a set once the scene has changed and then
  stayed still for ``steady_frames`` sets (at most ``steady_share`` of the pixels moved by
  more than ``steady_change`` in depth from one set to the next), one per still scene;
* ``service``: the next complete set after each call of ``tli/perception/capture``
  (std_srvs/Trigger; its answer names the episode id or says why there is none);
* ``topic``: the sets whose stamp an Episode message on ``tli/world/episode`` carries (the
  simulator's, or any stack that announces its episodes); the episode id is the message's;
* ``every``: every set.

In ``every`` and ``steady``, a complete set that waited longer than ``max_lag`` after its last
message arrived is dropped on purpose (perception is behind the camera: the newest sets are
the ones worth its time); ``topic`` and ``service`` never drop one. Every few seconds the node
logs what it lost: frame sets that never completed (a message missing by the publisher's
sequence numbers: the transport) and sets dropped while behind; and, until every stream it
needs arrives, which streams it waits for.

Outside ``topic`` the id is ``stamp-<ns>``. Subscriptions are best effort by default
(``sensor_qos``), which matches both camera drivers' sensor-data QoS and reliable publishers; the
simulator graph asks for ``reliable`` (it publishes reliably and no frame set may be lost).
``sync_slop`` lets a set gather streams whose stamps differ a little (drivers that stamp colour
and depth apart); keep it under half the frame period.

With ``publish_outline`` (default on) each observation's object outline, the convex hull of its
segmented pixels in image coordinates, goes out on ``tli/perception/outline``
(geometry_msgs/PolygonStamped, x right and y down in pixels, the colour image's header): for
display (the live view draws it on the camera image); nothing downstream learns from it.

Colour constancy (``colour_reference_window``, default 25 sets): the support the objects rest on
keeps its colour from one set to the next, the camera's white balance and the light may not. A
set whose support's median colour differs from its median over the last sets is corrected back
to it per channel before colour and texture are measured (a white-balance glitch of one frame
does not change what the object looks like); a lasting change becomes the reference within half
the window. Set it to 0 for a camera that looks at another surface in every set.
"""

from __future__ import annotations

import time
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point32, Polygon, PolygonStamped, WrenchStamped
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger
from tli_common import dds, qos, topics
from tli_common.conversions import observation_to_msg, stamp_to_ns
from tli_common.features import FeatureSet, validate_features
from tli_common.node_main import run_node
from tli_common.readiness import Readiness
from tli_common.parameters import assign, Param, ParameterTable
from tli_common.sequence import PublisherCounts, SequenceGaps
from tli_msgs.msg import Episode, Observation

from tli_perception.features import (
    canonical_features, ColourReference, extract_features, FEATURE_NAMES, Intrinsics,
    object_outline, PerceptionError)
from tli_perception.stream_report import StreamReport
from tli_perception.sync import StampSynchronizer, SyncedSet

COLOR = 'color'
DEPTH = 'depth'
INFO = 'camera_info'
WEIGHT = 'weight'
EPISODE = 'episode'
EPISODE_SOURCES = ('steady', 'service', 'topic', 'every')
DROPPING_SOURCES = ('steady', 'every')    # the sources that may drop a set perception is late for
FAST_DDS_VENDOR = (0x01, 0x0F)            # the first bytes of an endpoint GID made by Fast DDS
STREAM_NAMES = {'color': 'colour'}        # how the log names a stream
SENSOR_RELIABILITY = {'best_effort': ReliabilityPolicy.BEST_EFFORT,
                      'reliable': ReliabilityPolicy.RELIABLE}

RGB_ENCODINGS = {'rgb8': [0, 1, 2], 'bgr8': [2, 1, 0]}  # channel order that gives RGB
DEPTH_ENCODINGS = {'32FC1': (np.float32, 1.0), '16UC1': (np.uint16, 0.001)}  # dtype, to metres


# Message -> core conversion (the only place here that knows the message layouts).

def _image_array(msg: Image, dtype: type, channels: int) -> np.ndarray:
    """View an Image's buffer as (H, W[, C]) of dtype, honouring step and endianness."""
    item = np.dtype(dtype).newbyteorder('>' if msg.is_bigendian else '<')
    row_bytes = msg.width * channels * item.itemsize
    if msg.width == 0 or msg.height == 0:
        raise PerceptionError(f'{msg.encoding} image is empty ({msg.width}x{msg.height})')
    if msg.step < row_bytes or msg.step % item.itemsize:
        raise PerceptionError(f'{msg.encoding} image step {msg.step} does not fit width '
                              f'{msg.width} ({row_bytes} bytes per row needed)')
    if len(msg.data) < msg.step * msg.height:
        raise PerceptionError(f'{msg.encoding} image has {len(msg.data)} bytes, '
                              f'{msg.step * msg.height} expected for {msg.height} rows')
    flat = np.frombuffer(msg.data, dtype=item, count=msg.step * msg.height // item.itemsize)
    rows = flat.reshape(msg.height, msg.step // item.itemsize)[:, :msg.width * channels]
    return rows.reshape(msg.height, msg.width, channels) if channels > 1 else rows


def rgb_from_msg(msg: Image) -> np.ndarray:
    """(H, W, 3) uint8 RGB from an rgb8 or bgr8 Image."""
    order = RGB_ENCODINGS.get(msg.encoding)
    if order is None:
        raise PerceptionError(f'colour image encoding {msg.encoding!r} is not supported; '
                              f'use one of {sorted(RGB_ENCODINGS)}')
    return _image_array(msg, np.uint8, 3)[:, :, order]


def depth_from_msg(msg: Image) -> np.ndarray:
    """(H, W) depth [m] from a 32FC1 [m] or 16UC1 [mm] Image; missing pixels become NaN."""
    spec = DEPTH_ENCODINGS.get(msg.encoding)
    if spec is None:
        raise PerceptionError(f'depth image encoding {msg.encoding!r} is not supported; '
                              f'use one of {sorted(DEPTH_ENCODINGS)}')
    dtype, to_metres = spec
    depth = _image_array(msg, dtype, 1).astype(float) * to_metres
    depth[depth <= 0.0] = np.nan  # 0 marks a missing pixel in both encodings
    return depth


def intrinsics_from_msg(msg: CameraInfo, width: int, height: int) -> Intrinsics:
    """Pinhole intrinsics from CameraInfo.k, checked against the image size."""
    if (msg.width, msg.height) != (0, 0) and (msg.width, msg.height) != (width, height):
        raise PerceptionError(f'camera info is for {msg.width}x{msg.height} images but the '
                              f'images are {width}x{height}')
    return Intrinsics.from_k(msg.k)


def force_from_msg(msg: WrenchStamped) -> float:
    """Load on the scale [N]."""
    return float(msg.wrench.force.z)


PARAMETERS = ParameterTable((
    Param('features', tuple(FEATURE_NAMES),
          f'candidate features to compute, any of {list(FEATURE_NAMES)}', array=True,
          check=lambda v: '' if v else 'name at least one feature'),
    Param('use_scale', True, 'read the scale for the weight feature'),
    Param('episode_source', 'steady',
          'which frame sets become episodes: a set once the scene is still, the next set after '
          'a capture call, the stamps Episode messages announce, every set',
          choices=tuple(EPISODE_SOURCES)),
    Param('report_period', 5.0,
          'how often the node logs what it lost and which streams it still waits for [s]',
          low=0.1, high=3600.0),
    Param('max_lag', 0.25,
          'episode_source steady or every: a complete frame set that waited longer than this '
          'after its last message arrived is dropped (perception is behind the camera) [s]; '
          '0: never drop', low=0.0, high=3600.0, dynamic=True),
    Param('sensor_qos', 'best_effort',
          'reliability of the sensor subscriptions: best_effort (matches best-effort and '
          'reliable publishers) or reliable (only reliable ones; none of their sets lost)',
          choices=tuple(SENSOR_RELIABILITY)),
    Param('sync_slop', 0.0, 'largest stamp difference within one frame set [s]; 0: exact',
          low=0.0, high=1.0, dynamic=True),
    Param('steady_frames', 5, 'episode_source steady: still sets in a row before one is taken',
          low=1, high=10_000, dynamic=True),
    Param('steady_change', 0.01,
          'episode_source steady: a pixel whose depth changes more than this between sets has '
          'moved [m] (above the depth noise)', low=0.0, high=1.0, dynamic=True),
    Param('steady_share', 0.005,
          'episode_source steady: the scene has changed when more than this share of the '
          'pixels moved, and is still otherwise', low=0.0, high=1.0, dynamic=True),
    Param('capture_timeout', 5.0,
          'episode_source service: how long a capture call waits for a complete frame set [s]',
          low=0.1, high=600.0, dynamic=True),
    Param('min_object_pixels', 50, 'smallest object region accepted [px]', low=1,
          high=10_000_000, dynamic=True),
    Param('colour_reference_window', 25,
          'colour constancy: frames over which the median colour of the support is its '
          'usual colour; a frame whose support differs (a white-balance glitch, other light) '
          'is corrected back to it before colour and texture are measured; 0: colours as the '
          'camera gives them (a camera that looks at another surface in every frame)',
          low=0, high=10_000),
    Param('plane_threshold', 0.01, 'height above the support plane that is object [m]',
          low=0.001, high=0.5, dynamic=True),
    Param('max_pending', 32, 'stamps buffered while waiting for all streams', low=1,
          high=10_000),
    Param('optional_grace', 10,
          'messages to wait for the scale or episode of a set before going on without it',
          low=0, high=10_000),
    Param('publish_outline', True,
          'publish the object outline of each observation (for display)'),
    Param('optional_timeout', 1.0,
          'also stop waiting for them after this time, when no messages come [s]; 0: never',
          low=0.0, high=3600.0),
))
# dynamic parameter -> the attribute that holds it
RUNTIME = {'max_lag': '_max_lag', 'steady_frames': '_steady_frames',
           'steady_change': '_steady_change', 'steady_share': '_steady_share',
           'capture_timeout': '_capture_timeout', 'min_object_pixels': '_min_object_pixels',
           'plane_threshold': '_plane_threshold'}


class PerceptionNode(Node):
    """Publishes one Observation of candidate features per synchronized set of sensor data."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('perception_node', **kwargs)
        v = PARAMETERS.declare(self)
        features, use_scale, reliability = v['features'], v['use_scale'], v['sensor_qos']
        self._source = v['episode_source']
        self._report_period = v['report_period']
        assign(self, v, RUNTIME)
        window = v['colour_reference_window']
        self._reference = ColourReference(window) if window > 0 else None
        max_pending, grace = v['max_pending'], v['optional_grace']
        outline, timeout, slop = v['publish_outline'], v['optional_timeout'], v['sync_slop']

        sensor_qos = QoSProfile(depth=qos.SENSOR_QOS.depth, history=qos.SENSOR_QOS.history,
                                durability=qos.SENSOR_QOS.durability,
                                reliability=SENSOR_RELIABILITY[reliability])
        self._features = canonical_features(features)
        self._use_scale = bool(use_scale) and 'weight' in self._features
        # The episode id is not optional when it is required: a set waits for its Episode
        # (bounded by max_pending), whatever order the executor takes the topics in.
        optional = [WEIGHT] if self._use_scale else []
        required = (COLOR, DEPTH, INFO) + ((EPISODE,) if self._source == 'topic' else ())
        self._sync = StampSynchronizer(required=required, optional=optional,
                                       max_pending=max_pending, grace_messages=grace,
                                       slop_ns=int(round(slop * 1e9)))
        self._captures: list[Future] = []      # service: calls waiting for the next set
        self._last_depth: np.ndarray | None = None   # steady: the previous set's depth
        self._still = 0                        # steady: still sets in a row
        self._changed = True                   # steady: the scene changed since the last take
        self.skipped = 0                       # sets that were no episode (service, steady)
        # sensor messages lost before they reached this node (transport, or the reader queue
        # overwritten while the node fell behind), per stream; and sets the buffer dropped
        self.gaps = SequenceGaps()
        self._publisher_count = PublisherCounts(self.count_publishers)
        self._warned_behind = False
        self._hinted_transport = False

        self._pub = self.create_publisher(Observation, topics.OBSERVATIONS, qos.EVENT_QOS)
        self._outline = (self.create_publisher(PolygonStamped, topics.OUTLINES, qos.EVENT_QOS)
                         if outline else None)
        inputs = [
            self.create_subscription(Image, topics.COLOR_IMAGE, self._on_color, sensor_qos),
            self.create_subscription(Image, topics.DEPTH_IMAGE, self._on_depth, sensor_qos),
            self.create_subscription(CameraInfo, topics.CAMERA_INFO, self._on_info,
                                     sensor_qos)]
        if self._use_scale:
            inputs.append(self.create_subscription(WrenchStamped, topics.SCALE_WRENCH,
                                                   self._on_wrench, sensor_qos))
        # the names as resolved (namespace, remappings): whose publishers to count
        self._topics = dict(zip((COLOR, DEPTH, INFO, WEIGHT), (s.topic_name for s in inputs)))
        if self._source == 'topic':
            inputs.append(self.create_subscription(Episode, topics.EPISODES, self._on_episode,
                                                   qos.EVENT_LIVE_QOS))
            self._topics[EPISODE] = inputs[-1].topic_name
        streams = {stream: self._topics[stream] for stream in required + tuple(optional)}
        self.report = StreamReport(streams, required, said=STREAM_NAMES)
        # ready once the sensors reach it and its observations reach their subscribers
        self.readiness = Readiness(self, inputs + [self._pub])
        if self._source == 'service':
            # its own group: a waiting call must not hold back the sensor callbacks
            self.create_service(Trigger, topics.CAPTURE, self._on_capture,
                                callback_group=MutuallyExclusiveCallbackGroup())
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if timeout > 0.0:
            # Steady clock: a paused simulation clock must not stall the safety net.
            self.create_timer(timeout, self._on_timeout, clock=steady)
        self.create_timer(self._report_period, self._on_report, clock=steady)
        PARAMETERS.on_change(self, self._on_parameters, attributes=RUNTIME)
        needs = ', '.join(f'{_said(s)} {self._topics[s]}' for s in required)
        self.get_logger().info(
            f'computing {list(self._features)}; episodes: {self._source}; sensors '
            f'{reliability}; needs {needs}'
            + (f'; optional {", ".join(f"{_said(s)} {self._topics[s]}" for s in optional)}'
               if optional else ''))
        self._on_report()

    def destroy_node(self) -> None:
        # what the last period lost is said too (the graph may be gone: a signal shut the
        # context down, so no question to it)
        self._report_losses()
        super().destroy_node()

    def _on_parameters(self, changes: dict[str, Any]) -> None:
        if 'sync_slop' in changes:
            self._sync.slop_ns = int(round(changes['sync_slop'] * 1e9))

    def _on_color(self, msg: Image, info: dict | None) -> None:
        self._sensor(COLOR, msg, info)

    def _on_depth(self, msg: Image, info: dict | None) -> None:
        self._sensor(DEPTH, msg, info)

    def _on_info(self, msg: CameraInfo, info: dict | None) -> None:
        self._sensor(INFO, msg, info)

    def _on_wrench(self, msg: WrenchStamped, info: dict | None) -> None:
        self._sensor(WEIGHT, msg, info)

    def _sensor(self, stream: str, msg: Any, info: dict | None) -> None:
        publishers = self._publisher_count(self._topics[stream]) if info else 0
        self.report.received(stream, self.gaps.see(stream, info, publishers))
        self._feed(stream, msg.header.stamp, msg, (info or {}).get('received_timestamp'))

    @property
    def lost(self) -> int:
        """Sensor messages lost before they reached perception, all streams."""
        return self.gaps.total

    @property
    def sets_lost(self) -> int:
        """Frame sets that never completed (a stream's message missing), so far."""
        return self._sync.dropped

    def _on_episode(self, msg: Episode) -> None:
        self.report.received(EPISODE)
        self._feed(EPISODE, msg.header.stamp, msg)

    def _on_timeout(self) -> None:
        # Sets that waited through a whole period without any message arriving.
        for synced in self._sync.quiet_tick():
            self._process(synced)

    def _feed(self, stream: str, stamp: Time, msg: Any, received_ns: int | None = None) -> None:
        for synced in self._sync.add(stream, stamp_to_ns(stamp), msg):
            if self._late(received_ns):
                continue
            self._process(synced)

    def _late(self, received_ns: int | None) -> bool:
        """Whether a set completed by a message received at `received_ns` (system time) waited
        so long that perception drops it (it is behind the camera)."""
        if (self._max_lag <= 0.0 or self._source not in DROPPING_SOURCES
                or not received_ns):
            return False
        waited = (time.time_ns() - int(received_ns)) * 1e-9
        if waited <= self._max_lag:
            return False
        self.report.fell_behind()
        if not self._warned_behind:
            self._warned_behind = True
            self.get_logger().warning(
                f'perception is behind the camera: a complete frame set waited {waited:.2f} s '
                f'(max_lag {self._max_lag:g} s); the oldest sets are dropped until it catches '
                f'up (counted in the report every {self._report_period:g} s)')
        return True

    def _on_report(self) -> None:
        """Every report_period: which streams are still awaited, and what was lost."""
        publishers = {s: self.count_publishers(t) for s, t in self._topics.items()}
        status = self.report.status(publishers)
        if status is not None:
            self.get_logger().info(status)
        lossy = self._report_losses() + self.report.starved(publishers)
        images = [s for s in lossy if s in (COLOR, DEPTH)]
        if images and not self._hinted_transport:
            self._hinted_transport = True
            self.get_logger().warning(self._transport_hint(images[0]))

    def _report_losses(self) -> list[str]:
        """Log the period's losses, if any; the streams that lost messages in it."""
        self.report.incomplete_sets(self._sync.dropped, self._sync.missing)
        line, lossy = self.report.summary(self._report_period)
        if line is not None:
            self.get_logger().warning(line)
        return lossy

    def _transport_hint(self, stream: str) -> str:
        """What to do about frames lost in transport, from who publishes them."""
        topic = self._topics[stream]
        publishers = self.get_publishers_info_by_topic(topic)
        ours = [i for i in self.get_publishers_info_by_topic(self._pub.topic_name)
                if i.node_name == self.get_name() and i.node_namespace == self.get_namespace()]
        fast_dds = [i for i in publishers if tuple(i.endpoint_gid[:2]) == FAST_DDS_VENDOR]
        here = bool(ours) and any(tuple(i.endpoint_gid[2:4]) == tuple(ours[0].endpoint_gid[2:4])
                                  for i in fast_dds)
        lead = f'{_said(stream)} messages on {topic} are lost on the way to perception'
        if fast_dds and here:
            profile = dds.profile_path()
            where = (str(profile) if profile is not None else
                     f'$(ros2 pkg prefix tli_common)/share/tli_common/dds/{dds.PROFILE_NAME}')
            return (f'{lead}: its publisher ({fast_dds[0].node_name}) runs on Fast DDS on this '
                    'host, whose shared-memory segment (512 kB unless configured) holds less '
                    'than one large frame set, and overwrites what it needs. Start the camera '
                    f'driver with FASTRTPS_DEFAULT_PROFILES_FILE={where} (a 32 MB segment; '
                    'or raise segment_size in its own profile): docs/cameras.md')
        if fast_dds:
            return (f'{lead}: its publisher ({fast_dds[0].node_name}) is on another host; '
                    'large frames over a network need the transport settings of '
                    "docs/multi-host.md, or perception on the camera's host")
        return (f'{lead} (transport; the publisher is not on Fast DDS): give its middleware '
                'buffers for several frame sets, docs/cameras.md')

    async def _on_capture(self, request: Trigger.Request,
                          response: Trigger.Response) -> Trigger.Response:
        """episode_source service: the next complete frame set becomes an episode."""
        future = Future()
        self._captures.append(future)

        def expire() -> None:
            timer.cancel()
            if not future.done():
                self._captures.remove(future)
                future.set_result((False, f'no complete frame set within '
                                          f'{self._capture_timeout:.1f} s (are the camera '
                                          f'topics published?)'))

        timer = self.create_timer(self._capture_timeout, expire,
                                  clock=Clock(clock_type=ClockType.STEADY_TIME))
        try:
            response.success, response.message = await future
        finally:
            self.destroy_timer(timer)
        return response

    def _takes(self, synced: SyncedSet) -> bool:
        """Whether this frame set is an episode (see the module docstring)."""
        if self._source in ('topic', 'every'):
            return True
        if self._source == 'service':
            if self._captures:
                return True
            self.skipped += 1
            return False
        try:   # steady: a set once the scene changed and then stayed still
            depth = depth_from_msg(synced.messages[DEPTH])
        except ValueError:
            return True   # _observe rejects it with the reason
        previous, self._last_depth = self._last_depth, depth
        if previous is None or previous.shape != depth.shape:
            self._still = 0
            return False
        # a pixel moved: its depth changed beyond the noise, or it appeared or vanished
        moved = np.abs(depth - previous) > self._steady_change
        moved |= np.isfinite(depth) != np.isfinite(previous)
        if float(np.mean(moved)) > self._steady_share:
            self._changed, self._still = True, 0
        else:
            self._still += 1
        if self._changed and self._still >= self._steady_frames:
            self._changed, self._still = False, 0
            return True
        self.skipped += 1
        return False

    def _process(self, synced: SyncedSet) -> None:
        if not self._takes(synced):
            return
        start = time.perf_counter()
        try:
            msg, outline = self._observe(synced)
        except ValueError as error:  # PerceptionError included
            self.get_logger().warning(f'stamp {synced.stamp_ns}: set rejected: {error}')
            self._answer_capture(False, f'frame set rejected: {error}')
            return
        self._pub.publish(msg)
        self.report.observed()
        if outline is not None:
            self._outline.publish(outline)
        self._answer_capture(True, msg.episode_id)
        self.get_logger().debug(
            f'stamp {synced.stamp_ns}: episode {msg.episode_id!r}, {len(msg.features)} '
            f'features in {1000.0 * (time.perf_counter() - start):.1f} ms')

    def _observe(self, synced: SyncedSet) -> tuple[Observation, PolygonStamped | None]:
        """Convert a synchronized set to an Observation (and the object's outline when it is
        published); raises ValueError for bad input."""
        color = synced.messages[COLOR]
        episode_id = self._episode_id(synced)
        rgb = rgb_from_msg(color)
        depth = depth_from_msg(synced.messages[DEPTH])
        intrinsics = intrinsics_from_msg(synced.messages[INFO], rgb.shape[1], rgb.shape[0])
        force = None
        if WEIGHT in synced.messages:
            force = force_from_msg(synced.messages[WEIGHT])
        elif self._use_scale:
            self.get_logger().warning(
                f'stamp {synced.stamp_ns}: no scale reading with this stamp; weight left out')
        segmentations = []
        extracted = extract_features(rgb, depth, intrinsics, force_n=force,
                                     offered=self._features,
                                     plane_threshold=self._plane_threshold,
                                     min_object_pixels=self._min_object_pixels,
                                     segmented=segmentations.append,
                                     reference=self._reference)
        values = validate_features(episode_id, [(n, f.values) for n, f in extracted.items()])
        feature_set = FeatureSet(episode_id=episode_id, stamp_ns=synced.stamp_ns, features=values)
        observation = observation_to_msg(
            feature_set, frame_id=color.header.frame_id,
            components={n: list(f.components) for n, f in extracted.items()},
            units={n: f.unit for n, f in extracted.items()})
        outline = None
        if self._outline is not None and segmentations:
            # the observation's header: a display joins it with the recognition by stamp
            outline = PolygonStamped(header=observation.header, polygon=Polygon(points=[
                Point32(x=float(x), y=float(y), z=0.0)
                for x, y in object_outline(segmentations[0].mask)]))
        return observation, outline

    def _answer_capture(self, success: bool, message: str) -> None:
        if self._source == 'service' and self._captures:
            self._captures.pop(0).set_result((success, message))

    def _episode_id(self, synced: SyncedSet) -> str:
        if self._source != 'topic':
            return f'stamp-{synced.stamp_ns}'
        episode = synced.messages.get(EPISODE)
        if episode is None:
            raise PerceptionError('no Episode message with this stamp (episode_source topic)')
        if not episode.episode_id:
            raise PerceptionError('the Episode message with this stamp has an empty episode_id')
        return episode.episode_id


def _said(stream: str) -> str:
    return STREAM_NAMES.get(stream, stream)


def main(args: list[str] | None = None) -> None:
    run_node(PerceptionNode, args=args)
