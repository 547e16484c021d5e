"""The live view as Foxglove sees it: a real WebSocket client speaking the Foxglove WebSocket
protocol (subprotocol, channel advertisements, subscribe, message data) against live_view fed
over real topics, and each JSON channel's values checked against the JSON Schema it
advertised."""

import base64
import contextlib
import json
import pathlib
import struct
import time

from geometry_msgs.msg import Point32, Polygon, PolygonStamped
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
import jsonschema
import pytest
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rosidl_parser import definition as idl
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import ByteMultiArray, Header
from tli_common import qos, topics
from tli_common.conversions import ns_to_stamp
from tli_common.plain import field_schema, json_schema, to_plain
from tli_msgs.msg import (ActionRoutine, ActionStep, CandidateUpdate, DisplayReading, Evidence,
                          LearningNeed, LearningObjects, LearningPlan, ModelInfo, Recognition,
                          RoutineExecution, RoutineStep, ThinkingState, VerificationResult)
from unique_identifier_msgs.msg import UUID
from websockets.sync.client import connect

from tli_bringup.live_view import (channel_schemas, LiveView, objects_schema, objects_view,
                                   panel_schema, series_schema, SeriesState, verdict_schema,
                                   verdict_view)

# what the Foxglove app offers (a client offering either name alone is served too)
SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
WIDTH, HEIGHT = 64, 48
CHANNELS = ('/tli/camera/image', '/tli/camera/annotations', '/tli/objects', '/tli/thinking',
            '/tli/plans', '/tli/evidence', '/tli/candidates', '/tli/verdicts', '/tli/series',
            '/tli/device/panel')
EVERY_CHANNEL = CHANNELS + ('/tli/recognitions',)
FOXGLOVE_TYPES = {'boolean', 'string', 'number', 'integer', 'object', 'array'}


# --- the conversions (no ROS graph) -------------------------------------------------------------

def _verdict(accepted=True) -> VerificationResult:
    return VerificationResult(
        candidate_id='c1', plan_id='p1', accepted=accepted, inconclusive=False,
        mean_improvement=0.12, lower_bound=float('nan'),
        criteria=['stability', 'recall'], criterion_values=[0.9, 0.5],
        criterion_thresholds=[0.8, 0.7], criterion_passed=[True, False])


def test_a_verdict_shows_each_criterion_with_its_value_and_threshold():
    view = verdict_view(_verdict(accepted=False))
    assert view['verdict'] == 'rejected' and 'criteria' not in view
    assert view['checks'] == [
        {'criterion': 'stability', 'value': 0.9, 'threshold': 0.8, 'passed': True},
        {'criterion': 'recall', 'value': 0.5, 'threshold': 0.7, 'passed': False}]
    assert view['lower_bound'] is None                      # NaN has no JSON
    json.dumps(view, allow_nan=False)


def test_plain_values_of_a_message_are_json_and_stamps_are_sec_and_nsec():
    plain = to_plain(Header(stamp=ns_to_stamp(1_500_000_000), frame_id='cam'))
    assert plain == {'stamp': {'sec': 1, 'nsec': 500_000_000}, 'frame_id': 'cam'}
    assert to_plain(ByteMultiArray(data=[b'a', b'b']))['data'] == [97, 98]
    with pytest.raises(TypeError):
        to_plain(object())


def validate(value, schema: dict) -> None:
    """Validate as any JSON Schema validator would (the one the document's $schema names)."""
    validator = jsonschema.validators.validator_for(schema)
    validator.check_schema(schema)
    validator(schema).validate(value)


def _filled() -> list:
    """Messages with nested messages, sequences of them, fixed arrays, bytes and NaNs."""
    stamp = ns_to_stamp(1_700_000_000_123_456_789)
    return [
        Recognition(header=Header(stamp=stamp, frame_id='cam'), label='a', confidence=0.5,
                    novelty_score=float('nan'), revision=3),
        LearningObjects(header=Header(stamp=stamp), revision=2, input_features=['f'],
                        model=ModelInfo(model_id='m', validation_score=float('inf')),
                        routines=[ActionRoutine(name='r', steps=[RoutineStep(action='x',
                                                                             loop=-1)])]),
        ThinkingState(need=LearningNeed(kind='k', score=float('nan')), rejected_at_evidence=[4],
                      preference_keys=['a'], preference_values=[float('-inf')]),
        LearningPlan(plan_id='p', candidate_scores=[0.5, float('nan')]),
        Evidence(evidence_id='e', cost=2.0), CandidateUpdate(candidate_id='c'),
        DisplayReading(labels=['q'], lit=[True], brightness=[float('nan')]),
        ActionStep(index=2**32 - 1), RoutineExecution(duration=1.5),
        CameraInfo(k=[float(v) for v in range(9)], d=[0.1]),     # double[9], sequence<double>
        UUID(uuid=list(range(16))),                              # uint8[16]
        ByteMultiArray(data=[b'\x00', b'\xff']),                 # sequence<octet>
        ParameterDescriptor(floating_point_range=[FloatingPointRange(from_value=0.5)]),
    ]


@pytest.mark.parametrize('msg', _filled(), ids=lambda m: type(m).__name__)
def test_the_schema_of_a_message_type_describes_its_plain_values(msg):
    schema = json_schema(type(msg))
    plain = to_plain(msg)
    validate(plain, schema)
    assert schema['title'].endswith('/msg/' + type(msg).__name__)
    assert set(schema['properties']) == set(plain) == set(msg.get_fields_and_field_types())


def test_the_schema_refuses_what_the_message_could_not_hold():
    schema = json_schema(LearningObjects)
    good = to_plain(LearningObjects(revision=1))
    for field, bad in (('revision', -1), ('revision', 2**32), ('revision', 1.5),
                       ('input_features', 'f'), ('last_candidate_id', None), ('extra', 1)):
        with pytest.raises(jsonschema.ValidationError):
            validate({**good, field: bad}, schema)
    with pytest.raises(jsonschema.ValidationError):     # a stamp is sec and nsec, nsec < 1e9
        validate({**good, 'header': {'stamp': {'sec': 1, 'nsec': 10**9}, 'frame_id': ''}},
                 schema)
    uuid = json_schema(UUID)
    with pytest.raises(jsonschema.ValidationError):     # a fixed array has its length
        validate({'uuid': list(range(15))}, uuid)
    bounded = json_schema(ParameterDescriptor)
    ranges = bounded['properties']['floating_point_range']
    assert ranges['maxItems'] == 1 and 'minItems' not in ranges


@pytest.mark.parametrize('slot, schema', [
    (idl.BoundedString(8), {'type': 'string', 'maxLength': 8}),
    (idl.UnboundedWString(), {'type': 'string'}),
    (idl.BoundedSequence(idl.BasicType('int16'), 3), {
        'type': 'array', 'items': {'type': 'integer', 'minimum': -2**15, 'maximum': 2**15 - 1},
        'maxItems': 3}),
    (idl.Array(idl.BasicType('boolean'), 2), {
        'type': 'array', 'items': {'type': 'boolean'}, 'minItems': 2, 'maxItems': 2}),
    (idl.UnboundedSequence(idl.BasicType('float')), {
        'type': 'array', 'items': {'$ref': '#/definitions/number_or_null', 'type': 'number'}}),
    (idl.BasicType('char'), {'type': 'string', 'maxLength': 1}),
    (idl.NamespacedType(['builtin_interfaces', 'msg'], 'Duration'), {
        'type': 'object', 'title': 'duration', 'properties': {
            'sec': {'type': 'integer', 'minimum': -2**31, 'maximum': 2**31 - 1},
            'nsec': {'type': 'integer', 'minimum': 0, 'maximum': 999_999_999}},
        'required': ['sec', 'nsec'], 'additionalProperties': False}),
], ids=['bounded string', 'wstring', 'bounded sequence', 'array', 'float sequence', 'char',
        'duration'])
def test_each_kind_of_field_has_its_schema(slot, schema):
    assert field_schema(slot) == schema


def foxglove_reads(schema: dict, path: str = '') -> None:
    """What Foxglove's and Lichtblick's JSON Schema reader (parseJsonSchema) needs of each
    field, or it refuses the channel: one `type` string, `properties` in every object,
    `items` with a type in every array."""
    assert schema.get('type') == 'object' and isinstance(schema.get('properties'), dict), path
    for name, field in schema['properties'].items():
        where = f'{path}.{name}'
        assert isinstance(field.get('type'), str) and field['type'] in FOXGLOVE_TYPES, where
        if field['type'] == 'object':
            foxglove_reads(field, where)
        elif field['type'] == 'array':
            items = field['items']
            assert isinstance(items.get('type'), str) and items['type'] in FOXGLOVE_TYPES, where
            if items['type'] == 'object':
                foxglove_reads(items, where + '[]')


@pytest.mark.parametrize('name', ['objects', 'thinking', 'plans', 'evidence', 'candidates',
                                  'verdicts', 'series', 'recognitions', 'device/panel'])
def test_every_json_channel_has_a_schema_foxglove_reads_and_a_validator_checks(name):
    schema = channel_schemas()[name]
    jsonschema.validators.validator_for(schema).check_schema(schema)
    foxglove_reads(schema)


def test_the_views_that_reshape_a_message_have_the_schema_of_the_view():
    validate(verdict_view(_verdict()), verdict_schema())
    objects = LearningObjects(revision=4, routines=[ActionRoutine(
        name='wash', steps=[RoutineStep(action='press:start')], reactive=True)])
    validate(objects_view(objects), objects_schema())
    series = SeriesState()
    series.objects(objects)
    series.thinking(ThinkingState(cycles=2, evidence_cost=float('nan'), preference_keys=['a'],
                                  preference_values=[0.5]))
    series.recognition(Recognition(confidence=0.7))
    series.execution(RoutineExecution(duration=3.0, success=True, steps=[]))
    validate(series.sample(), series_schema())
    assert set(series.sample()) == set(series_schema()['properties'])
    with pytest.raises(jsonschema.ValidationError):
        validate({**verdict_view(_verdict()), 'verdict': 'maybe'}, verdict_schema())
    validate({'valid': True, 'lit': ['q'], 'lamps': [
        {'label': 'q', 'lit': True, 'brightness': None}], 'routine': 'r', 'step': 1,
        'action': 'a', 'success': True, 'outcome': ''}, panel_schema())


def test_the_unexplained_share_is_over_the_recent_recognitions():
    series = SeriesState()
    for explained in (True, True, False, True):
        series.recognition(Recognition(label='a', confidence=0.8, explained=explained))
    assert series.sample()['unexplained_share'] == pytest.approx(0.25)


# --- over the wire ------------------------------------------------------------------------------

class FoxgloveClient:
    """The parts of the Foxglove WebSocket protocol a panel uses."""

    def __init__(self, port: int, subprotocols=tuple(SUBPROTOCOLS)) -> None:
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(
            f'ws://127.0.0.1:{port}', subprotocols=list(subprotocols), open_timeout=10,
            ping_interval=None))
        self.channels: dict[str, dict] = {}
        self.by_subscription: dict[int, str] = {}
        self.info = None

    def read(self, timeout: float):
        """One message: ('json', op dict) or ('data', topic, log time, payload)."""
        raw = self.ws.recv(timeout=timeout)
        if isinstance(raw, str):
            op = json.loads(raw)
            if op['op'] == 'serverInfo':
                self.info = op
            elif op['op'] == 'advertise':
                self.channels.update({c['topic']: c for c in op['channels']})
            return 'json', op
        assert raw[0] == 0x01, f'binary opcode {raw[0]}'    # message data
        subscription, log_time = struct.unpack_from('<IQ', raw, 1)
        return 'data', self.by_subscription[subscription], log_time, raw[13:]

    def subscribe(self, names) -> None:
        subs = []
        for k, name in enumerate(names):
            subs.append({'id': k, 'channelId': self.channels[name]['id']})
            self.by_subscription[k] = name
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def close(self) -> None:
        self._stack.close()


def decode_protobuf(channel: dict, payload: bytes):
    """Decode with the schema the channel advertised (a FileDescriptorSet), as Foxglove does."""
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel['schema']))
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(channel['schemaName']))
    return cls.FromString(payload)


def _image(stamp_ns: int) -> Image:
    return Image(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id='camera'), width=WIDTH,
                 height=HEIGHT, encoding='rgb8', step=3 * WIDTH,
                 data=bytes(range(256)) * (3 * WIDTH * HEIGHT // 256))


class Robot:
    def __init__(self, ros_graph) -> None:
        node = ros_graph.node('live_view_test_robot')
        self.image = node.create_publisher(Image, topics.COLOR_IMAGE, qos.SENSOR_QOS)
        self.outline = node.create_publisher(PolygonStamped, topics.OUTLINES, qos.EVENT_QOS)
        self.recognition = node.create_publisher(Recognition, topics.RECOGNITIONS, qos.EVENT_QOS)
        self.verdict = node.create_publisher(VerificationResult, topics.VERIFICATIONS,
                                             qos.EVENT_QOS)
        self.objects = node.create_publisher(LearningObjects, topics.LEARNING_OBJECTS,
                                             qos.LATCHED_QOS)
        self.all = (self.image, self.outline, self.recognition, self.verdict, self.objects)


@pytest.fixture
def live(ros_graph):
    view = ros_graph.add(LiveView, port=0)
    robot = Robot(ros_graph)
    assert ros_graph.spin_until(lambda: all(p.get_subscription_count() for p in robot.all),
                                20.0)
    return view, robot


def _receive(ros_graph, client, until, timeout=20.0) -> list:
    """Spin the graph and read the client until `until(received)`; what was received."""
    got = []
    deadline = time.monotonic() + timeout
    while not until(got) and time.monotonic() < deadline:
        ros_graph.executor.spin_once(timeout_sec=0.01)
        try:
            got.append(client.read(timeout=0.01))
        except TimeoutError:
            pass
    return got


def _connected(ros_graph, port: int) -> FoxgloveClient:
    client = FoxgloveClient(port)
    _receive(ros_graph, client, lambda got: '/tli/verdicts' in client.channels)
    assert client.ws.subprotocol in SUBPROTOCOLS and client.info['name'] == 'tli'
    return client


def test_the_channels_appear_and_a_verdict_and_an_image_arrive(ros_graph, live):
    view, robot = live
    client = _connected(ros_graph, view.port)
    wanted = list(CHANNELS)
    assert set(wanted) <= set(client.channels)
    assert client.channels['/tli/camera/image']['schemaName'] == 'foxglove.RawImage'
    client.subscribe(wanted)
    assert ros_graph.spin_until(lambda: view._json['verdicts'].has_sinks()
                                and view._image.has_sinks(), 10.0)
    stamp = 1_700_000_000_000_000_000
    robot.image.publish(_image(stamp))
    robot.outline.publish(PolygonStamped(header=Header(stamp=ns_to_stamp(stamp)),
                                         polygon=Polygon(points=[
                                             Point32(x=10.0, y=10.0), Point32(x=30.0, y=10.0),
                                             Point32(x=30.0, y=25.0)])))
    robot.recognition.publish(Recognition(header=Header(stamp=ns_to_stamp(stamp)),
                                          episode_id='e1', label='apple', confidence=0.93,
                                          explained=True))
    robot.verdict.publish(_verdict())

    def seen(got):
        topics_seen = [g[1] for g in got if g[0] == 'data']
        return '/tli/verdicts' in topics_seen and '/tli/camera/image' in topics_seen and \
            topics_seen.count('/tli/camera/annotations') >= 2

    got = _receive(ros_graph, client, seen)
    data = [g for g in got if g[0] == 'data']
    verdict = json.loads(next(p for _, t, _, p in data if t == '/tli/verdicts'))
    assert verdict['accepted'] and verdict['verdict'] == 'accepted'
    assert [c['criterion'] for c in verdict['checks']] == ['stability', 'recall']
    log_time, payload = next((lt, p) for _, t, lt, p in data if t == '/tli/camera/image')
    image = decode_protobuf(client.channels['/tli/camera/image'], payload)
    assert (image.width, image.height, image.encoding) == (WIDTH, HEIGHT, 'rgb8')
    assert len(image.data) == 3 * WIDTH * HEIGHT and log_time == stamp
    annotations = [decode_protobuf(client.channels['/tli/camera/annotations'], p)
                   for _, t, _, p in data if t == '/tli/camera/annotations']
    labelled = annotations[-1]
    assert [(p.x, p.y) for p in labelled.points[0].points] == [(10, 10), (30, 10), (30, 25)]
    assert labelled.texts[0].text == 'apple 0.93 (explained)'
    client.close()


class EveryTopic:
    """A publisher on every topic the view shows, and a message for each that leaves no channel
    empty (NaNs where a float may be one, to be null)."""

    def __init__(self, ros_graph) -> None:
        node = ros_graph.node('live_view_test_every_topic')
        events, latched, sensors = qos.EVENT_QOS, qos.LATCHED_QOS, qos.SENSOR_QOS
        self.publishers = [node.create_publisher(t, topic, q) for t, topic, q in (
            (Image, topics.COLOR_IMAGE, sensors), (PolygonStamped, topics.OUTLINES, events),
            (Recognition, topics.RECOGNITIONS, events),
            (LearningObjects, topics.LEARNING_OBJECTS, latched),
            (ThinkingState, topics.THINKING_STATE, latched),
            (LearningPlan, topics.PLANS, events), (Evidence, topics.EVIDENCE, events),
            (CandidateUpdate, topics.CANDIDATES, events),
            (VerificationResult, topics.VERIFICATIONS, events),
            (DisplayReading, topics.DISPLAY_READINGS, sensors),
            (ActionStep, topics.ACTION_STEPS, events),
            (RoutineExecution, topics.EXECUTIONS, events))]

    def connected(self) -> bool:
        return all(p.get_subscription_count() for p in self.publishers)

    def publish(self, stamp_ns: int) -> None:
        header = Header(stamp=ns_to_stamp(stamp_ns), frame_id='camera')
        verdict = _verdict()
        verdict.header = header
        messages = [
            _image(stamp_ns),
            PolygonStamped(header=header, polygon=Polygon(points=[
                Point32(x=10.0, y=10.0), Point32(x=30.0, y=10.0), Point32(x=30.0, y=25.0)])),
            Recognition(header=header, episode_id='e1', label='apple', confidence=0.93,
                        explained=True, novelty_score=float('nan'), revision=3),
            LearningObjects(header=header, revision=3, input_features=['f1'], outputs=['a'],
                            model=ModelInfo(model_id='m3', validation_score=0.8),
                            routines=[ActionRoutine(name='wash', steps=[
                                RoutineStep(action='press:start')])]),
            ThinkingState(header=header, cycles=2, evidence_cost=float('nan'),
                          need=LearningNeed(kind='inputs', score=0.4),
                          preference_keys=['inputs/memory'], preference_values=[0.6]),
            LearningPlan(header=header, plan_id='p1', candidate_features=['f2'],
                         candidate_scores=[float('inf')]),
            Evidence(header=header, evidence_id='ev1', plan_id='p1', records=4, cost=1.5),
            CandidateUpdate(header=header, candidate_id='c1', plan_id='p1', features=['f2']),
            verdict,
            DisplayReading(header=header, valid=True, labels=['quick'], lit=[True],
                           brightness=[float('nan')], lit_labels=['quick']),
            ActionStep(header=header, routine='wash', index=1, action='press:start',
                       success=True),
            RoutineExecution(header=header, routine='wash', duration=2.5, success=True)]
        for publisher, msg in zip(self.publishers, messages):
            publisher.publish(msg)


@pytest.mark.parametrize('subprotocol', ['foxglove.websocket.v1', 'foxglove.sdk.v1'])
def test_a_client_of_either_name_gets_every_channel_and_decodes_each_by_its_schema(
        ros_graph, subprotocol):
    view = ros_graph.add(LiveView, port=0)
    graph = EveryTopic(ros_graph)
    assert ros_graph.spin_until(graph.connected, 20.0)
    client = FoxgloveClient(view.port, subprotocols=[subprotocol])
    _receive(ros_graph, client, lambda got: set(client.channels) >= set(EVERY_CHANNEL))
    assert client.ws.subprotocol == subprotocol and client.info['name'] == 'tli'
    assert set(client.channels) == set(EVERY_CHANNEL)
    client.subscribe(EVERY_CHANNEL)
    sinks = [view._image, view._annotations, *view._json.values()]
    assert ros_graph.spin_until(lambda: all(c.has_sinks() for c in sinks), 10.0)
    stamp = 1_700_000_000_250_000_000
    graph.publish(stamp)
    got = _receive(ros_graph, client, lambda got: {g[1] for g in got if g[0] == 'data'} >= set(
        EVERY_CHANNEL))
    first = {}
    for _, topic, _, payload in (g for g in got if g[0] == 'data'):
        first.setdefault(topic, payload)
    assert set(first) == set(EVERY_CHANNEL), sorted(set(EVERY_CHANNEL) - set(first))
    values = {}
    for topic, payload in first.items():
        channel = client.channels[topic]
        if channel['encoding'] == 'protobuf':
            values[topic] = decode_protobuf(channel, payload)
            continue
        assert (channel['encoding'], channel['schemaEncoding']) == ('json', 'jsonschema')
        schema = json.loads(channel['schema'])
        value = json.loads(payload)
        validate(value, schema)
        assert set(value) <= set(schema['properties']) and channel['schemaName'] == schema[
            'title'], topic
        values[topic] = value
    assert values['/tli/camera/image'].width == WIDTH
    assert values['/tli/camera/annotations'].points[0].points[1].x == 30.0
    stamp_json = {'sec': 1_700_000_000, 'nsec': 250_000_000}
    for topic in ('/tli/recognitions', '/tli/verdicts', '/tli/objects', '/tli/thinking',
                  '/tli/plans', '/tli/evidence', '/tli/candidates'):
        assert values[topic]['header']['stamp'] == stamp_json, topic
    assert values['/tli/recognitions']['novelty_score'] is None        # NaN
    assert values['/tli/verdicts']['lower_bound'] is None
    assert values['/tli/objects']['routines'][0]['length'] == 1
    assert view._front.counts['classic' if subprotocol.startswith('foxglove.websocket')
                              else 'sdk'] == 1
    client.close()


def test_a_client_that_comes_later_gets_the_latest_o_t(ros_graph, live):
    view, robot = live
    robot.objects.publish(LearningObjects(revision=7, input_features=['f1', 'f2'],
                                          outputs=['a', 'b']))
    assert ros_graph.spin_until(lambda: 'objects' in view._latest, 10.0)
    client = _connected(ros_graph, view.port)
    client.subscribe(['/tli/objects', '/tli/series'])
    got = _receive(ros_graph, client, lambda got: {g[1] for g in got if g[0] == 'data'} >= {
        '/tli/objects', '/tli/series'})
    objects = json.loads(next(g[3] for g in got if g[0] == 'data' and g[1] == '/tli/objects'))
    assert objects['revision'] == 7 and objects['input_features'] == ['f1', 'f2']
    client.close()


def test_a_client_that_never_reads_blocks_nothing_and_a_vanished_one_is_forgotten(ros_graph,
                                                                                  live):
    view, robot = live
    stuck = _connected(ros_graph, view.port)
    stuck.subscribe(['/tli/camera/image', '/tli/verdicts'])
    assert ros_graph.spin_until(view._image.has_sinks, 10.0)
    big = Image(header=Header(frame_id='camera'), width=640, height=480, encoding='rgb8',
                step=1920, data=bytes(1920 * 480))
    for k in range(200):             # 184 MB the stuck client never takes: each is handed to
        big.header.stamp = ns_to_stamp((k + 1) * 100_000_000)   # the server at once all the same
        robot.image.publish(big)
        assert ros_graph.spin_until(lambda n=k + 1: view.logged['camera/image'] >= n, 10.0), \
            view.logged
    gone = _connected(ros_graph, view.port)
    gone.subscribe(['/tli/verdicts'])
    gone.ws.socket.close()           # vanishes without a close handshake
    fresh = _connected(ros_graph, view.port)
    fresh.subscribe(['/tli/verdicts'])
    ros_graph.spin_for(0.5)
    robot.verdict.publish(_verdict())
    got = _receive(ros_graph, fresh, lambda got: any(g[0] == 'data' for g in got))
    assert [g[1] for g in got if g[0] == 'data'] == ['/tli/verdicts']
    assert view.rejected == 0
    stuck.close()
    fresh.close()


def test_the_device_panel_shows_the_lamps_and_the_step_and_the_series_the_task_time(ros_graph):
    view = ros_graph.add(LiveView, port=0)
    node = ros_graph.node('live_view_test_device')
    reading = node.create_publisher(DisplayReading, topics.DISPLAY_READINGS, qos.SENSOR_QOS)
    step = node.create_publisher(ActionStep, topics.ACTION_STEPS, qos.EVENT_QOS)
    execution = node.create_publisher(RoutineExecution, topics.EXECUTIONS, qos.EVENT_QOS)
    assert ros_graph.spin_until(lambda: all(p.get_subscription_count() for p in (
        reading, step, execution)), 20.0)
    client = _connected(ros_graph, view.port)
    client.subscribe(['/tli/device/panel', '/tli/series'])
    assert ros_graph.spin_until(lambda: view._json['device/panel'].has_sinks(), 10.0)
    reading.publish(DisplayReading(valid=True, labels=['quick', 'running'], lit=[True, False],
                                   brightness=[0.9, float('nan')], lit_labels=['quick']))
    ros_graph.spin_for(0.3)
    step.publish(ActionStep(routine='wash', index=2, action='press:start', success=True))
    execution.publish(RoutineExecution(routine='wash', duration=4.0, success=True))
    got = _receive(ros_graph, client, lambda got: sum(
        g[0] == 'data' and g[1] == '/tli/device/panel' for g in got) >= 2 and any(
        g[0] == 'data' and g[1] == '/tli/series' for g in got))
    panels = [json.loads(g[3]) for g in got if g[0] == 'data' and g[1] == '/tli/device/panel']
    assert panels[-1]['lamps'] == [{'label': 'quick', 'lit': True, 'brightness': 0.9},
                                   {'label': 'running', 'lit': False, 'brightness': None}]
    assert (panels[-1]['routine'], panels[-1]['step'], panels[-1]['action']) == (
        'wash', 2, 'press:start')
    series = json.loads(next(g[3] for g in got if g[0] == 'data' and g[1] == '/tli/series'))
    assert series['task_time'] == 4.0 and series['task_success'] is True
    client.close()


def test_a_taken_port_is_refused_by_name(ros_graph, live):
    view, _ = live
    with pytest.raises(RuntimeError, match=f'cannot serve on 127.0.0.1:{view.port}'):
        ros_graph.add(LiveView, port=view.port)


def test_destroying_the_view_closes_its_clients_and_its_port_and_ends_the_front(ros_graph):
    import socket
    import threading

    from websockets.exceptions import ConnectionClosed

    view = ros_graph.add(LiveView, port=0)
    port = view.port
    client = _connected(ros_graph, port)
    silent = socket.create_connection(('127.0.0.1', port), timeout=5.0)
    ros_graph.executor.remove_node(view)
    ros_graph.nodes.remove(view)
    view.destroy_node()
    assert not any(t.name == 'ws_front' for t in threading.enumerate())
    with pytest.raises(ConnectionClosed):
        while True:
            client.ws.recv(timeout=5)
    with contextlib.suppress(ConnectionResetError):    # closed, or reset
        assert silent.recv(16) == b''
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(('127.0.0.1', port), timeout=5.0)
    client.close()
    silent.close()


def test_camera_images_are_thinned_to_the_rate_by_their_stamps(ros_graph):
    view = ros_graph.add(LiveView, port=0, max_image_rate=10.0)
    robot = Robot(ros_graph)
    assert ros_graph.spin_until(lambda: robot.image.get_subscription_count() > 0, 20.0)
    client = _connected(ros_graph, view.port)
    client.subscribe(['/tli/camera/image'])
    assert ros_graph.spin_until(view._image.has_sinks, 10.0)
    for k in range(30):              # 1 s of a 30 Hz camera: every third image
        robot.image.publish(_image(1_000_000_000 + k * 33_333_333))
        assert ros_graph.spin_until(lambda n=k + 1: view.logged['camera/image']
                                    + view.thinned >= n, 10.0)
    assert view.logged['camera/image'] == 10 and view.thinned == 20
    client.close()


def test_the_shipped_layout_is_built_and_installed_and_shows_only_the_views_channels():
    import re

    from ament_index_python.packages import get_package_share_directory

    from tli_bringup import live_layout

    assert live_layout.main(['--check']) == 0
    shipped = pathlib.Path(get_package_share_directory('tli_bringup')) / 'foxglove' / 'tli.json'
    assert shipped.read_text() == live_layout.text()
    named = set(re.findall(r'"(/tli/[a-z/_]+)', shipped.read_text()))
    assert named == set(CHANNELS) - {'/tli/candidates', '/tli/evidence'}, named


def test_in_a_namespace_the_channels_and_the_layout_for_it_move_with_it(tmp_path):
    import re

    import rclpy
    from rclpy.context import Context

    from tli_bringup import live_layout

    context = Context()
    rclpy.init(context=context, args=['--ros-args', '-r', '__ns:=/robot1'])
    view = None
    try:
        view = LiveView(context=context, parameter_overrides=[
            rclpy.parameter.Parameter('port', value=0)])
        advertised = {c.topic() for c in (view._image, view._annotations,
                                          *view._json.values())}
        assert advertised >= {'/robot1' + c for c in CHANNELS}
    finally:
        if view is not None:
            view.destroy_node()
        rclpy.try_shutdown(context=context)
    out = tmp_path / 'robot1.json'
    assert live_layout.main(['--namespace', '/robot1', '--output', str(out)]) == 0
    named = set(re.findall(r'"(/[a-z0-9]+/tli/[a-z/_]+)', out.read_text()))
    assert named == {'/robot1' + c for c in CHANNELS} - {'/robot1/tli/candidates',
                                                          '/robot1/tli/evidence'}
