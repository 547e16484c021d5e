"""Fuzzing a running graph's interfaces with hypothesis: every topic it subscribes to, every
service and every action it offers gets generated messages of its type.

`message_strategy` builds a hypothesis strategy for any ROS message class from its introspected
fields: floats with NaN and infinities, integers over their whole range, strings empty, unicode,
100 kB long or shaped like the graph's ids, sequences empty, short or of 10^6 elements. What is
generated is always a valid message of the type (the middleware would refuse anything else);
what is malformed is its content. `Fuzzer` discovers the endpoints of a graph on its domain and
sends one generated message per example; it counts what it sent. Whoever runs it checks that the
graph's processes are alive and that good records still get through
(`scripts/fuzz_graph.py`, `tests/graph/test_fuzz_graph.py`).
"""

from __future__ import annotations

import array
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
import importlib
import math
import re
import time
from typing import Any

from hypothesis import strategies as st

HUGE = 10**6                 # elements of a huge sequence
LONG = 100_000               # characters of a long string
INTS = {'int8': (-2**7, 2**7 - 1), 'uint8': (0, 2**8 - 1), 'byte': (0, 2**8 - 1),
        'int16': (-2**15, 2**15 - 1), 'uint16': (0, 2**16 - 1),
        'int32': (-2**31, 2**31 - 1), 'uint32': (0, 2**32 - 1),
        'int64': (-2**63, 2**63 - 1), 'uint64': (0, 2**64 - 1)}
FLOATS = {'float': 32, 'double': 64}
ARRAY_CODES = {'float': 'f', 'double': 'd', 'int8': 'b', 'uint8': 'B', 'int16': 'h',
               'uint16': 'H', 'int32': 'i', 'uint32': 'I', 'int64': 'q', 'uint64': 'Q'}
# strings that look like what the graph exchanges, so that some lookups hit
LIKELY = ('', 'e1', 'shape', 'size', 'colour', 'texture', 'weight', 'position', 'quick',
          'random_forest', 'plan-1', 'model-0', 'press:power', 'wait', 'observe', 'apple',
          'feature_adaptation', 'washing_machine', '/tmp/x.yaml', 'ünïcødé ✓ 🤖', '\x00',
          'a' * 300)
SKIPPED_SERVICES = ('describe_parameters', 'get_parameters', 'get_parameter_types',
                    'list_parameters', 'set_parameters', 'set_parameters_atomically',
                    'get_type_description')
SKIPPED_TOPICS = ('/rosout', '/parameter_events', '/clock')

_SEQUENCE = re.compile(r'^sequence<(.+?)(?:, *(\d+))?>$')
_ARRAY = re.compile(r'^(.+)\[(\d+)\]$')
_BOUNDED_STRING = re.compile(r'^w?string<(\d+)>$')


def _rarely(usual: st.SearchStrategy, rare: st.SearchStrategy,
            one_in: int = 20) -> st.SearchStrategy:
    """`usual`, and once in `one_in` draws `rare` (a huge array, a long string)."""
    return st.integers(0, one_in - 1).flatmap(lambda k: rare if k == 0 else usual)


def _strings(bound: int | None = None) -> st.SearchStrategy:
    out = _rarely(st.one_of(st.sampled_from(LIKELY), st.text(max_size=40)),
                  st.just('x' * LONG))
    if bound is not None:
        out = out.map(lambda s: s[:bound])
    return out


def _primitive(name: str) -> st.SearchStrategy | None:
    if name == 'boolean':
        return st.booleans()
    if name in FLOATS:
        edges = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e30, -1e30])
        return st.one_of(st.floats(width=FLOATS[name]), edges)
    if name in INTS:
        low, high = INTS[name]
        return st.one_of(st.integers(low, high), st.sampled_from([low, high, 0, 1]))
    if name == 'char':
        return st.integers(0, 255)
    if name in ('string', 'wstring'):
        return _strings()
    bounded = _BOUNDED_STRING.match(name)
    if bounded:
        return _strings(int(bounded.group(1)))
    return None


def type_strategy(name: str, depth: int = 0) -> st.SearchStrategy:
    """A strategy for one field type as `get_fields_and_field_types` names it."""
    sequence = _SEQUENCE.match(name)
    if sequence:
        element, bound = sequence.group(1), sequence.group(2)
        inner = type_strategy(element, depth + 1)
        if bound:
            return st.lists(inner, max_size=int(bound))
        usual = st.lists(inner, max_size=0 if depth > 2 else 6)
        if element in ARRAY_CODES:          # a huge numeric array, cheaply
            code = ARRAY_CODES[element]
            return _rarely(usual, st.just(None).map(lambda _, c=code: array.array(c, bytes(
                array.array(c, [0]).itemsize * HUGE))))
        return usual
    fixed = _ARRAY.match(name)
    if fixed:
        inner = type_strategy(fixed.group(1), depth + 1)
        n = int(fixed.group(2))
        return st.lists(inner, min_size=n, max_size=n)
    primitive = _primitive(name)
    if primitive is not None:
        return primitive
    return message_strategy(message_class_of(name), depth + 1)


def message_class_of(name: str) -> type:
    """'pkg/Name' or 'pkg/msg/Name' -> the message class."""
    parts = name.split('/')
    package, kind, cls = (parts[0], 'msg', parts[1]) if len(parts) == 2 else parts
    return getattr(importlib.import_module(f'{package}.{kind}'), cls)


def message_strategy(cls: type, depth: int = 0) -> st.SearchStrategy:
    fields = cls.get_fields_and_field_types()
    if depth > 4:
        return st.just(cls())
    return st.fixed_dictionaries({k: type_strategy(v, depth) for k, v in fields.items()}).map(
        lambda values: cls(**values))


@dataclass
class Endpoint:
    kind: str                       # 'topic', 'service', 'action'
    name: str
    type_name: str                  # 'pkg/msg/Name', 'pkg/srv/Name', 'pkg/action/Name'
    cls: Any = None                 # message (topic), request class (service), goal class
    handle: Any = None              # publisher, client, action client


def _type_class(type_name: str) -> Any:
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


@dataclass
class Fuzzer:
    """Sends generated messages to a graph's endpoints from one rclpy node."""

    node: Any
    spin_once: Callable[[float], None]
    call_timeout: float = 3.0
    endpoints: list[Endpoint] = field(default_factory=list)
    sent: Counter = field(default_factory=Counter)
    unanswered: Counter = field(default_factory=Counter)

    def discover(self, settle: float = 3.0) -> list[Endpoint]:
        """Every topic some node subscribes to, every service and action of the graph."""
        from rclpy.action import ActionClient, get_action_names_and_types
        from rclpy.qos import DurabilityPolicy, QoSProfile

        from tli_common.qos import EVENT_QOS

        deadline = time.monotonic() + settle
        while time.monotonic() < deadline:
            self.spin_once(0.1)
        own = self.node.get_fully_qualified_name()
        found = []
        actions = dict(get_action_names_and_types(self.node))
        for name, types in self.node.get_topic_names_and_types():
            if name in SKIPPED_TOPICS or '/_action/' in name or not types:
                continue
            if self.node.count_subscribers(name) == 0:
                continue
            cls = _type_class(types[0])
            # reliable as the graph's events, but a short queue (huge messages are not kept);
            # latched where a subscriber asks for it
            latched = any(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          for i in self.node.get_subscriptions_info_by_topic(name))
            qos = QoSProfile(history=EVENT_QOS.history, depth=8,
                             reliability=EVENT_QOS.reliability,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                             else EVENT_QOS.durability)
            found.append(Endpoint('topic', name, types[0], cls,
                                  self.node.create_publisher(cls, name, qos)))
        for name, types in self.node.get_service_names_and_types():
            if name.rsplit('/', 1)[-1] in SKIPPED_SERVICES or '/_action/' in name \
                    or name.startswith(own) or not types:
                continue
            cls = _type_class(types[0])
            found.append(Endpoint('service', name, types[0], cls.Request,
                                  self.node.create_client(cls, name)))
        for name, types in actions.items():
            cls = _type_class(types[0])
            found.append(Endpoint('action', name, types[0], cls.Goal,
                                  ActionClient(self.node, cls, name)))
        self.endpoints = sorted(found, key=lambda e: (e.kind, e.name))
        # every client matched before the first example (else it only counts 'not ready')
        self._wait(lambda: all(e.handle.service_is_ready() for e in self.endpoints
                               if e.kind == 'service')
                   and all(e.handle.server_is_ready() for e in self.endpoints
                           if e.kind == 'action'), timeout=30.0)
        return self.endpoints

    def example_strategy(self) -> st.SearchStrategy:
        """(endpoint, message) pairs over every discovered endpoint."""
        return st.sampled_from(self.endpoints).flatmap(
            lambda e: st.tuples(st.just(e), message_strategy(e.cls)))

    def send(self, endpoint: Endpoint, message: Any) -> None:
        """One message: published, a service called (its answer awaited up to `call_timeout`),
        or an action goal sent (and cancelled once accepted)."""
        self.sent[endpoint.kind] += 1
        self.sent[f'{endpoint.kind} {endpoint.name}'] += 1
        if endpoint.kind == 'topic':
            endpoint.handle.publish(message)
            self.spin_once(0.0)
            return
        if endpoint.kind == 'service':
            if not endpoint.handle.service_is_ready():
                self.unanswered['service not ready'] += 1
                return
            future = endpoint.handle.call_async(message)
            if not self._wait(future.done):
                endpoint.handle.remove_pending_request(future)
                self.unanswered[endpoint.name] += 1
            return
        client = endpoint.handle
        if not client.server_is_ready():
            self.unanswered['action server not ready'] += 1
            return
        goal = client.send_goal_async(message)
        if not self._wait(goal.done):
            self.unanswered[endpoint.name] += 1
            return
        handle = goal.result()
        if handle is not None and handle.accepted:
            cancel = handle.cancel_goal_async()
            self._wait(cancel.done)

    def _wait(self, done: Callable[[], bool], timeout: float | None = None) -> bool:
        deadline = time.monotonic() + (self.call_timeout if timeout is None else timeout)
        while not done():
            if time.monotonic() > deadline:
                return False
            self.spin_once(0.02)
        return True


# --- a fuzzing run over a graph in separate processes ------------------------------------------

REJECTION = re.compile(r'reject|refus|skip|ignor|not recognised|failed|invalid|bad |cannot|'
                       r'unknown|must|malformed|non-finite', re.IGNORECASE)


@dataclass
class FuzzReport:
    calls: Counter
    unanswered: Counter
    crashed: list[str]             # node processes that died
    rejections_logged: int         # log lines of the nodes that reject or refuse something
    good_sent: int
    good_lost: int
    client_errors: Counter
    endpoints: int


def fuzz_graph(n: int, seed: int, workdir, domain: int,
               progress: Callable[[int], None] | None = None) -> FuzzReport:
    """Start the simulated graph as separate processes (as `tli_graph` does), send `n`
    generated messages over every endpoint, then check every process is alive and that good
    observations with labels still reach memory."""
    import os
    import pathlib

    from hypothesis import given, HealthCheck, Phase, seed as fixed_seed, settings
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from tli_bringup.graph import start_processes, stop_processes
    from tli_bringup.graph_config import GraphConfig, node_parameters
    from tli_common import topics
    from tli_common.node_main import destroy_actions
    from tli_common.qos import EVENT_QOS
    from tli_msgs.msg import Feature, LabelFeedback, Observation
    from tli_msgs.srv import Recall

    workdir = pathlib.Path(workdir)
    params = node_parameters(GraphConfig(seed=seed))
    logs = workdir / 'logs'
    processes = start_processes(params, logs, env={**os.environ, 'ROS_DOMAIN_ID': str(domain)})
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    executor = SingleThreadedExecutor(context=context)
    node = rclpy.create_node('tli_fuzzer', context=context)
    executor.add_node(node)
    fuzzer = Fuzzer(node, lambda t: executor.spin_once(timeout_sec=t))
    client_errors: Counter = Counter()
    done = [0]
    try:
        # the graph is up once its handshake answers; then every endpoint is discovered once
        # (discover creates a publisher or client per endpoint)
        from tli_bringup.health import DEFAULT_NODES
        fuzzer._wait(lambda: all(any(n.endswith(f'/{name}/ready') for n, _ in
                                     node.get_service_names_and_types())
                                 for name in DEFAULT_NODES), timeout=60.0)
        fuzzer.discover(settle=2.0)

        @fixed_seed(seed)
        @settings(max_examples=n, database=None, deadline=None, phases=[Phase.generate],
                  suppress_health_check=list(HealthCheck))
        @given(fuzzer.example_strategy())
        def one(example):
            try:
                fuzzer.send(*example)
            except Exception as exc:  # noqa: BLE001 - counted: the client could not send it
                client_errors[type(exc).__name__] += 1
            done[0] += 1
            if progress:
                progress(done[0])

        one()
        crashed = [name for name, p in processes.items() if p.poll() is not None]
        # good records after the storm: observations with labels, on the real topics
        obs_pub = node.create_publisher(Observation, topics.OBSERVATIONS, EVENT_QOS)
        label_pub = node.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)
        recall = node.create_client(Recall, topics.RECALL)
        good = [f'fuzzcheck-{seed}-{i:03d}' for i in range(40)]
        fuzzer._wait(lambda: obs_pub.get_subscription_count() > 0
                     and label_pub.get_subscription_count() > 0)
        for i, episode in enumerate(good):
            obs_pub.publish(Observation(episode_id=episode, features=[
                Feature(name='fuzzcheck_a', values=[float(i), 1.0]),
                Feature(name='fuzzcheck_b', values=[0.5])]))
            label_pub.publish(LabelFeedback(episode_id=episode, label='fuzzcheck'))
        found: list[str] = []
        deadline = time.monotonic() + 60
        while len(found) < len(good) and time.monotonic() < deadline:
            if recall.service_is_ready():
                future = recall.call_async(Recall.Request(
                    kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=good,
                    labelled_only=True, without_features=True))
                if fuzzer._wait(future.done) and future.result() is not None:
                    found = list(future.result().episode_ids)
            executor.spin_once(timeout_sec=0.2)
        crashed += [name for name, p in processes.items()
                    if p.poll() is not None and name not in crashed]
    finally:
        executor.remove_node(node)
        destroy_actions(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
        stop_processes(processes)
    rejections = sum(1 for path in logs.glob('*') if path.is_file()
                     for line in path.read_text(errors='replace').splitlines()
                     if REJECTION.search(line))
    return FuzzReport(calls=Counter({k: v for k, v in fuzzer.sent.items() if ' ' not in k}),
                      unanswered=fuzzer.unanswered, crashed=crashed,
                      rejections_logged=rejections, good_sent=len(good),
                      good_lost=len(good) - len(set(found) & set(good)),
                      client_errors=client_errors, endpoints=len(fuzzer.endpoints))
