"""The live view as Foxglove sees it: a real WebSocket client speaking the Foxglove WebSocket
protocol (subprotocol, channel advertisements, subscribe, message data) against live_view fed
over real topics."""

import base64
import contextlib
import json
import pathlib
import struct
import time

from geometry_msgs.msg import Point32, Polygon, PolygonStamped
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
import pytest
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from tli_common import qos, topics
from tli_common.conversions import ns_to_stamp
from tli_common.plain import to_plain
from tli_msgs.msg import (ActionStep, DisplayReading, LearningObjects, Recognition,
                          RoutineExecution, VerificationResult)
from websockets.sync.client import connect

from tli_bringup.live_view import LiveView, SeriesState, verdict_view

# what the Foxglove app offers (the SDK's server takes the first and refuses the classic alone)
SUBPROTOCOLS = ['foxglove.sdk.v1', 'foxglove.websocket.v1']
WIDTH, HEIGHT = 64, 48
CHANNELS = ('/tli/camera/image', '/tli/camera/annotations', '/tli/objects', '/tli/thinking',
            '/tli/plans', '/tli/evidence', '/tli/candidates', '/tli/verdicts', '/tli/series',
            '/tli/device/panel')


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


def test_plain_values_of_a_message_are_json_and_stamps_are_seconds():
    plain = to_plain(Header(stamp=ns_to_stamp(1_500_000_000), frame_id='cam'))
    assert plain == {'stamp': 1.5, 'frame_id': 'cam'}
    with pytest.raises(TypeError):
        to_plain(object())


def test_the_unexplained_share_is_over_the_recent_recognitions():
    series = SeriesState()
    for explained in (True, True, False, True):
        series.recognition(Recognition(label='a', confidence=0.8, explained=explained))
    assert series.sample()['unexplained_share'] == pytest.approx(0.25)


# --- over the wire ------------------------------------------------------------------------------

class FoxgloveClient:
    """The parts of the Foxglove WebSocket protocol a panel uses."""

    def __init__(self, port: int) -> None:
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(
            f'ws://127.0.0.1:{port}', subprotocols=SUBPROTOCOLS, open_timeout=10,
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
