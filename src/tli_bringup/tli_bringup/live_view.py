"""live_view: watch TLI think in Foxglove, live or from a replayed bag.

``ros2 run tli_bringup live_view`` (also ``tli_graph --live``) subscribes to the graph's topics
and serves them over the Foxglove WebSocket protocol (``host`` and ``port`` parameters, default
127.0.0.1:8765). Open the URL it logs, or connect Foxglove to ``ws://<host>:<port>``, and load
``share/tli_bringup/foxglove/tli.json`` as the layout.

One foxglove-sdk server holds the channels, on 127.0.0.1 at a port of its own; on the user's
address a front (``ws_front.WsFront``) passes every connection to it. The sdk takes only the
subprotocol ``foxglove.sdk.v1``, the protocol's new name; the front serves a client that offers
only its first name ``foxglove.websocket.v1`` (the ws-protocol client, Lichtblick, older
Foxglove builds) by renaming the subprotocol in the two handshake heads, and copies everything
else unchanged, with back-pressure (a client that does not read is the sdk's to drop for, in its
per-client backlog, not the front's to hold). What it refuses (a malformed, overlong or missing
request head) it counts and logs; the node goes on.

Channels (prefixed with the node's namespace):

* ``/tli/camera/image`` (foxglove.RawImage): the colour camera (at most ``max_image_rate``
  images per second of their stamps; the others are counted, ``thinned``);
* ``/tli/camera/annotations`` (foxglove.ImageAnnotations): perception's object outline and the
  recognised label, its confidence and whether the known categories explain it;
* ``/tli/objects``: O_t (X_t, Y_t, M_t, A_t, R_t, revision), on every revision;
* ``/tli/thinking``: the thinking state (phase, need, counts, Phi_t's preferences);
* ``/tli/plans``, ``/tli/evidence``, ``/tli/candidates``: every plan, evidence batch, candidate;
* ``/tli/verdicts``: every verification, each criterion with its value and threshold;
* ``/tli/series``: one sample per event of the figures that plot well (validation accuracy,
  evidence cost, evaluated score, unexplained share, Phi_t per kind of need and source, routine
  lengths, task time);
* ``/tli/recognitions``: every recognition;
* ``/tli/device/panel``: the device's lamps, the last step and the routine it belongs to.

Each JSON channel advertises a JSON Schema of its fields (``channel_schemas``), so that a plot or
table panel offers them: generated from the message definitions where the value is a message
(``tli_common.plain.json_schema``), adjusted where a view reshapes one (``verdict_view``,
``objects_view``), written out for the values built here (the series sample, the device panel).
Stamps are ``{"sec", "nsec"}`` (what Foxglove reads as a time); a float that is not finite is
null.

The view only reads: it never calls a service of the graph, and what a slow or vanished client
cannot take is dropped by the server for that client (its per-client backlog,
``client_backlog`` messages), not held in any ROS callback.
"""

from __future__ import annotations

from collections import Counter, deque
import json
import math
import queue
from typing import Any

from geometry_msgs.msg import PolygonStamped
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image
from tli_common import qos, topics
from tli_common.node_main import run_node
from tli_common.parameters import Param, ParameterTable
from tli_common.plain import (array_schema, json_schema, message_schema, number_schema,
                              object_schema, to_plain)
from tli_msgs.msg import (ActionRoutine, ActionStep, CandidateUpdate, DisplayReading, Evidence,
                          LearningObjects, LearningPlan, ModelInfo, Recognition, RoutineExecution,
                          ThinkingState, VerificationResult)

from tli_bringup.ws_front import WsFront

IMAGE_ENCODINGS = {'rgb8', 'bgr8', 'rgba8', 'bgra8', 'mono8', 'mono16', '16UC1', '32FC1', 'uyvy',
                   'yuyv'}
OUTLINES_KEPT = 64          # outlines waiting for their recognition (by stamp)
UNEXPLAINED_WINDOW = 50     # recognitions the unexplained share is taken over
STATES = ('objects', 'thinking', 'series', 'device/panel')   # a new subscriber gets the latest
SERVER_HOST = '127.0.0.1'   # the sdk's server: only the front connects to it
# the channels, relative: resolved in the node's namespace (`channel`), as its ROS names are
IMAGE_CHANNEL = 'tli/camera/image'
ANNOTATIONS_CHANNEL = 'tli/camera/annotations'
JSON_CHANNELS = ('objects', 'thinking', 'plans', 'evidence', 'candidates', 'verdicts', 'series',
                 'recognitions', 'device/panel')   # each as tli/<name>


def channel(name: str, namespace: str = '/') -> str:
    """The Foxglove channel of a relative channel name for a live view in `namespace`."""
    return topics.resolve(name, namespace)


def foxglove_app_url(ws_url: str) -> str:
    """The Foxglove app's address that opens a connection to this WebSocket server."""
    from urllib.parse import quote
    return f'https://app.foxglove.dev/?ds=foxglove-websocket&ds.url={quote(ws_url, safe="")}'


def stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def verdict_view(msg: VerificationResult) -> dict[str, Any]:
    """A verification as the view shows it: the verdict and each criterion's value, threshold
    and outcome side by side."""
    view = to_plain(msg)
    for key in ('criteria', 'criterion_values', 'criterion_thresholds', 'criterion_passed'):
        view.pop(key)
    view['checks'] = [{'criterion': c, 'value': to_plain(float(v)),
                       'threshold': to_plain(float(t)), 'passed': bool(p)}
                      for c, v, t, p in zip(msg.criteria, msg.criterion_values,
                                            msg.criterion_thresholds, msg.criterion_passed)]
    view['verdict'] = 'accepted' if msg.accepted else (
        'inconclusive' if msg.inconclusive else 'rejected')
    return view


def objects_view(msg: LearningObjects) -> dict[str, Any]:
    """O_t as a readable state."""
    view = to_plain(msg)
    view['routines'] = [{'name': r.name, 'goal': r.goal, 'origin': r.origin,
                         'reactive': bool(r.reactive), 'length': len(r.steps),
                         'steps': to_plain(r.steps)} for r in msg.routines]
    return view


def verdict_schema() -> dict[str, Any]:
    """The schema of `verdict_view`'s values."""
    schema = message_schema(VerificationResult)
    fields = schema['properties']
    check = object_schema({'criterion': fields.pop('criteria')['items'],
                           'value': fields.pop('criterion_values')['items'],
                           'threshold': fields.pop('criterion_thresholds')['items'],
                           'passed': fields.pop('criterion_passed')['items']})
    fields.update(checks=array_schema(check),
                  verdict={'type': 'string', 'enum': ['accepted', 'inconclusive', 'rejected']})
    return json_schema(object_schema(fields), 'tli_bringup/live_view/Verdict')


def objects_schema() -> dict[str, Any]:
    """The schema of `objects_view`'s values."""
    schema = message_schema(LearningObjects)
    routine = message_schema(ActionRoutine)
    routine['properties']['length'] = {'type': 'integer', 'minimum': 0}
    schema['properties']['routines'] = array_schema(object_schema(routine['properties']))
    return json_schema(object_schema(schema['properties']), 'tli_bringup/live_view/Objects')


def series_schema() -> dict[str, Any]:
    """The schema of `SeriesState.sample`: each figure as the message field it comes from, or
    a count; every one is there once an event has given it."""
    objects, model, thinking, recognition, execution = (message_schema(t)['properties'] for t in (
        LearningObjects, ModelInfo, ThinkingState, Recognition, RoutineExecution))
    count = {'type': 'integer', 'minimum': 0}
    string = {'type': 'string'}
    fields = {
        'revision': objects['revision'], 'validation_score': model['validation_score'],
        'inputs': count, 'outputs': count,
        'routine_length': array_schema(object_schema({'routine': string, 'steps': count})),
        **{name: thinking[name] for name in ('cycles', 'evidence_cost', 'evaluated_score',
                                              'accepted_updates', 'rejected_updates')},
        'phi': array_schema(object_schema({'key': string, 'mean': number_schema()})),
        'unexplained_share': {'type': 'number', 'minimum': 0.0, 'maximum': 1.0},
        'confidence': recognition['confidence'],
        'task_time': execution['duration'], 'task_success': execution['success'],
        'executed_steps': count}
    return json_schema(object_schema(fields, required=()), 'tli_bringup/live_view/Series')


def panel_schema() -> dict[str, Any]:
    """The schema of the device panel: the last reading's lamps and the last step, each there
    once a reading or a step has given it."""
    reading, step = (message_schema(t)['properties'] for t in (DisplayReading, ActionStep))
    lamp = object_schema({'label': reading['labels']['items'], 'lit': reading['lit']['items'],
                          'brightness': reading['brightness']['items']})
    fields = {'valid': reading['valid'], 'lit': reading['lit_labels'],
              'lamps': array_schema(lamp), 'routine': step['routine'], 'step': step['index'],
              'action': step['action'], 'success': step['success'], 'outcome': step['outcome']}
    return json_schema(object_schema(fields, required=()), 'tli_bringup/live_view/DevicePanel')


def channel_schemas() -> dict[str, dict[str, Any]]:
    """The JSON Schema document of each JSON channel (by its name in JSON_CHANNELS)."""
    return {'objects': objects_schema(), 'thinking': json_schema(ThinkingState),
            'plans': json_schema(LearningPlan), 'evidence': json_schema(Evidence),
            'candidates': json_schema(CandidateUpdate), 'verdicts': verdict_schema(),
            'series': series_schema(), 'recognitions': json_schema(Recognition),
            'device/panel': panel_schema()}


class SeriesState:
    """The latest value of each figure the series channel plots (one sample per event)."""

    def __init__(self) -> None:
        self.values: dict[str, Any] = {}
        self._explained: deque[bool] = deque(maxlen=UNEXPLAINED_WINDOW)

    def objects(self, msg: LearningObjects) -> None:
        self.values.update(revision=int(msg.revision),
                           validation_score=_finite(msg.model.validation_score),
                           inputs=len(msg.input_features), outputs=len(msg.outputs))
        self.values['routine_length'] = [{'routine': r.name, 'steps': len(r.steps)}
                                         for r in msg.routines]

    def thinking(self, msg: ThinkingState) -> None:
        self.values.update(cycles=int(msg.cycles), evidence_cost=_finite(msg.evidence_cost),
                           evaluated_score=_finite(msg.evaluated_score),
                           accepted_updates=int(msg.accepted_updates),
                           rejected_updates=int(msg.rejected_updates))
        self.values['phi'] = [{'key': k, 'mean': _finite(v)}
                              for k, v in zip(msg.preference_keys, msg.preference_values)]

    def recognition(self, msg: Recognition) -> None:
        self._explained.append(bool(msg.explained))
        self.values['unexplained_share'] = 1.0 - sum(self._explained) / len(self._explained)
        self.values['confidence'] = _finite(msg.confidence)

    def execution(self, msg: RoutineExecution) -> None:
        self.values.update(task_time=_finite(msg.duration), task_success=bool(msg.success),
                           executed_steps=len(msg.steps))

    def sample(self) -> dict[str, Any]:
        return dict(self.values)


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


PARAMETERS = ParameterTable((
    Param('host', '127.0.0.1', 'address the WebSocket server listens on'),
    Param('port', 8765, 'its port (0: any free port, logged)', low=0, high=65535),
    Param('max_image_rate', 15.0,
          'camera images served per second at most (0: every one) [Hz]', low=0.0, high=1000.0,
          dynamic=True),
    Param('client_backlog', 64,
          'messages kept per client before a slow client loses the oldest', low=1,
          high=1_000_000),
))


class LiveView(Node):
    """Serves the graph's topics to Foxglove (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('live_view', **kwargs)
        import foxglove
        from foxglove.channels import ImageAnnotationsChannel, RawImageChannel

        v = PARAMETERS.declare(self)
        host, port, backlog = v['host'], v['port'], v['client_backlog']
        self._set_rate(v['max_image_rate'])
        self._last_image_ns: int | None = None
        self.thinned = 0     # camera images not served because of max_image_rate
        PARAMETERS.on_change(self, self._on_parameters)
        self._fox = foxglove.Context()   # its own: not the SDK's global one
        namespace = self.get_namespace()
        self._image = RawImageChannel(channel(IMAGE_CHANNEL, namespace), context=self._fox)
        self._annotations = ImageAnnotationsChannel(channel(ANNOTATIONS_CHANNEL, namespace),
                                                    context=self._fox)
        schemas = channel_schemas()
        self._json = {name: foxglove.Channel(
            channel(f'tli/{name}', namespace), message_encoding='json', context=self._fox,
            schema=foxglove.Schema(name=schemas[name]['title'], encoding='jsonschema',
                                   data=json.dumps(schemas[name]).encode()))
            for name in JSON_CHANNELS}
        self._outlines: dict[int, PolygonStamped] = {}
        self._series = SeriesState()
        self._panel: dict[str, Any] = {}
        self.rejected = 0    # messages the view could not show (counted, logged)
        # the latest state messages, for a client that subscribes later (as a latched topic's
        # late subscriber gets its last message): the server's thread queues the subscription,
        # a timer of this node sends
        self._latest: dict[str, dict[str, Any]] = {}
        self._subscribed: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._topics = {channel.topic(): name for name, channel in self._json.items()}
        self.logged: Counter[str] = Counter()   # messages handed to the server, per channel

        events = qos.EVENT_LIVE_QOS
        # every state change (not only the latest); sensor streams best effort, which matches
        # any camera driver's publisher
        latched = qos.LATCHED_READER_QOS
        sensors = qos_profile_sensor_data
        self.create_subscription(Image, topics.COLOR_IMAGE, self._on_image, sensors)
        self.create_subscription(PolygonStamped, topics.OUTLINES, self._on_outline, events)
        self.create_subscription(Recognition, topics.RECOGNITIONS, self._on_recognition, events)
        self.create_subscription(LearningObjects, topics.LEARNING_OBJECTS, self._on_objects,
                                 latched)
        self.create_subscription(ThinkingState, topics.THINKING_STATE, self._on_thinking,
                                 latched)
        for msg_type, topic, name in ((LearningPlan, topics.PLANS, 'plans'),
                                      (Evidence, topics.EVIDENCE, 'evidence'),
                                      (CandidateUpdate, topics.CANDIDATES, 'candidates')):
            self.create_subscription(msg_type, topic,
                                     lambda msg, n=name: self._log_json(n, to_plain(msg)),
                                     events)
        self.create_subscription(VerificationResult, topics.VERIFICATIONS,
                                 lambda msg: self._log_json('verdicts', verdict_view(msg)),
                                 events)
        self.create_subscription(DisplayReading, topics.DISPLAY_READINGS, self._on_reading,
                                 sensors)
        self.create_subscription(ActionStep, topics.ACTION_STEPS, self._on_step, events)
        self.create_subscription(RoutineExecution, topics.EXECUTIONS, self._on_execution,
                                 events)
        self._server = foxglove.start_server(
            name='tli', host=SERVER_HOST, port=0, context=self._fox,
            server_listener=_subscriptions(self._subscribed), message_backlog_size=int(backlog))
        try:
            self._front = WsFront(self._server.port, host, int(port),
                                  logger=self.get_logger()).start()
        except OSError as err:   # the port is taken, the host is not this machine's
            self._server.stop()
            self._server = None
            raise RuntimeError(f'live_view cannot serve on {host}:{port}: {err} (another '
                               'port: -p port:=N; any free one: -p port:=0)') from None
        self.create_timer(0.2, self._send_latest)
        self.url = f'ws://{host}:{self.port}'
        self.get_logger().info(f'live view on {self.url}; open {foxglove_app_url(self.url)} '
                               '(layout: share/tli_bringup/foxglove/tli.json)')

    def _set_rate(self, rate: float) -> None:
        # 10 % short of the period: a camera's stamps jitter, and a 30 Hz camera at 10 Hz should
        # give every third image, not every fourth
        self._image_period_ns = int(0.9e9 / rate) if rate > 0 else 0

    def _on_parameters(self, changes: dict[str, Any]) -> None:
        if 'max_image_rate' in changes:
            self._set_rate(float(changes['max_image_rate']))

    @property
    def port(self) -> int:
        """The port clients connect to (the front's)."""
        return int(self._front.port)

    # --- callbacks -------------------------------------------------------------------------------

    def _on_image(self, msg: Image) -> None:
        if not self._image.has_sinks():
            return
        stamp = stamp_ns(msg.header)
        if (self._image_period_ns and self._last_image_ns is not None
                and 0 <= stamp - self._last_image_ns < self._image_period_ns):
            self.thinned += 1
            return
        if msg.encoding not in IMAGE_ENCODINGS or msg.step * msg.height != len(msg.data):
            self._reject(f'image {msg.encoding!r} {msg.width}x{msg.height} step {msg.step} '
                         f'with {len(msg.data)} bytes')
            return
        from foxglove.messages import RawImage
        self._image.log(RawImage(timestamp=_timestamp(msg.header), frame_id=msg.header.frame_id,
                                 width=msg.width, height=msg.height, encoding=msg.encoding,
                                 step=msg.step, data=bytes(msg.data)),
                        log_time=stamp)
        self._last_image_ns = stamp
        self.logged['camera/image'] += 1

    def _on_outline(self, msg: PolygonStamped) -> None:
        stamp = stamp_ns(msg.header)
        self._outlines[stamp] = msg
        while len(self._outlines) > OUTLINES_KEPT:
            self._outlines.pop(next(iter(self._outlines)))
        self._annotate(msg, None)

    def _on_recognition(self, msg: Recognition) -> None:
        self._series.recognition(msg)
        self._log_json('recognitions', to_plain(msg))
        self._log_json('series', self._series.sample())
        outline = self._outlines.get(stamp_ns(msg.header))
        self._annotate(outline, msg)

    def _on_objects(self, msg: LearningObjects) -> None:
        self._series.objects(msg)
        self._log_json('objects', objects_view(msg))
        self._log_json('series', self._series.sample())

    def _on_thinking(self, msg: ThinkingState) -> None:
        self._series.thinking(msg)
        self._log_json('thinking', to_plain(msg))
        self._log_json('series', self._series.sample())

    def _on_reading(self, msg: DisplayReading) -> None:
        self._panel.update(valid=bool(msg.valid), lit=list(msg.lit_labels), lamps=[
            {'label': label, 'lit': bool(lit), 'brightness': _finite(b)}
            for label, lit, b in zip(msg.labels, msg.lit, msg.brightness)])
        self._log_json('device/panel', dict(self._panel))

    def _on_step(self, msg: ActionStep) -> None:
        self._panel.update(routine=msg.routine, step=int(msg.index), action=msg.action,
                           success=bool(msg.success), outcome=msg.outcome)
        self._log_json('device/panel', dict(self._panel))

    def _on_execution(self, msg: RoutineExecution) -> None:
        self._series.execution(msg)
        self._log_json('series', self._series.sample())

    # --- output ---------------------------------------------------------------------------------

    def _annotate(self, outline: PolygonStamped | None, recognition: Recognition | None) -> None:
        if not self._annotations.has_sinks() or (outline is None and recognition is None):
            return
        from foxglove.messages import (Color, ImageAnnotations, Point2, PointsAnnotation,
                                       PointsAnnotationType, TextAnnotation)
        header = (recognition or outline).header
        if recognition is None:
            colour = Color(r=1.0, g=1.0, b=1.0, a=1.0)
        elif recognition.explained:
            colour = Color(r=0.2, g=0.9, b=0.3, a=1.0)
        else:
            colour = Color(r=1.0, g=0.55, b=0.0, a=1.0)
        corners = [(float(p.x), float(p.y)) for p in outline.polygon.points] if outline else []
        shapes = [PointsAnnotation(timestamp=_timestamp(header),
                                   type=PointsAnnotationType.LineLoop,
                                   points=[Point2(x=x, y=y) for x, y in corners],
                                   outline_color=colour, thickness=2.0)] if corners else []
        texts = []
        if recognition is not None:
            # above the outline's top-left corner (inside the image)
            left = min(x for x, _ in corners) if corners else 4.0
            top = min(y for _, y in corners) if corners else 18.0
            where = Point2(x=left, y=max(top - 4.0, 14.0))
            verdict = 'explained' if recognition.explained else 'unknown'
            texts.append(TextAnnotation(
                timestamp=_timestamp(header), position=where, font_size=12.0,
                text=f'{recognition.label} {recognition.confidence:.2f} ({verdict})',
                text_color=colour, background_color=Color(r=0.0, g=0.0, b=0.0, a=0.6)))
        self._annotations.log(ImageAnnotations(points=shapes, texts=texts),
                              log_time=stamp_ns(header))
        self.logged['camera/annotations'] += 1

    def _log_json(self, name: str, value: dict[str, Any]) -> None:
        if name in STATES:
            self._latest[name] = value
        channel = self._json[name]
        if channel.has_sinks():
            channel.log(value)
            self.logged[name] += 1

    def _send_latest(self) -> None:
        while True:
            try:
                topic = self._subscribed.get_nowait()
            except queue.Empty:
                return
            name = self._topics.get(topic)
            if name in self._latest:
                self._json[name].log(self._latest[name])
                self.logged[name] += 1

    def _reject(self, what: str) -> None:
        self.rejected += 1
        self.get_logger().warning(f'not shown: {what} ({self.rejected} so far)',
                                  throttle_duration_sec=5.0)

    def destroy_node(self) -> None:
        front = getattr(self, '_front', None)
        if front is not None:       # first: its connections end before the server's
            front.stop()
            self._front = None
        server = getattr(self, '_server', None)
        if server is not None:
            server.stop()
            self._server = None
        super().destroy_node()


def _subscriptions(subscribed: queue.SimpleQueue):
    """The server's listener: puts the topic of each channel a client subscribes to in
    `subscribed` (it runs in the server's thread)."""
    import foxglove

    class Subscriptions(foxglove.ServerListener):
        def on_subscribe(self, client, channel) -> None:
            subscribed.put(channel.topic)

    return Subscriptions()


def _timestamp(header):
    from foxglove.messages import Timestamp
    return Timestamp(sec=int(header.stamp.sec), nsec=int(header.stamp.nanosec))


def main(args: list[str] | None = None) -> None:
    run_node(LiveView, args)


if __name__ == '__main__':
    main()
