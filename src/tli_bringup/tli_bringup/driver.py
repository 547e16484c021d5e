"""The world-side driver used by the demo and the experiments (an evaluator, not the robot).

It presents episodes through the world's services, sends the Adapt goal to thinking, asks for
recognitions and compares them with the world's ground truth. It owns no learning state.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import time
from typing import Any

from rclpy.action import ActionClient
from rclpy.node import Node
from std_srvs.srv import Trigger
from tli_common import ros_async, topics
from tli_common.node_main import destroy_actions
from tli_common.qos import EVENT_LIVE_QOS, LATCHED_QOS
from tli_common.readiness import endpoint_state, unmatched
from tli_msgs.action import Adapt
from tli_msgs.msg import (CandidateUpdate, Evidence, LearningObjects, LearningPlan, Observation,
                          OpenSetCheck, ThinkingState, VerificationResult)
from tli_msgs.srv import EpisodeTruth, PlaceObject, Recall, Recognize


ACTION_SERVICES = ('send_goal', 'cancel_goal', 'get_result')   # an action's parts (ROS 2)
ACTION_TOPICS = ('feedback', 'status')
# A read (Recall, Recognize) unanswered this long [s] is sent again.
REPEAT_AFTER = 10.0


class DriverError(RuntimeError):
    """The graph did not answer in time or answered with a failure."""


class GraphDriver(Node):
    """What every driver does: bounded waits, service calls, and the graph's events it keeps
    (O_t revisions, thinking state, plans, candidates, verifications)."""

    def __init__(self, name: str, spin_once: Callable[[float], None] | None = None,
                 **kwargs) -> None:
        super().__init__(name, **kwargs)
        self._spin_once = spin_once
        # the graph's other nodes when they are all in this process (`settle`), else None
        self.peers: list[Node] | None = None
        self.objects: list[LearningObjects] = []
        self.state: ThinkingState | None = None
        self.plans: list[LearningPlan] = []
        self.candidates: list[CandidateUpdate] = []
        self.verifications: list[VerificationResult] = []
        self.create_subscription(LearningObjects, topics.LEARNING_OBJECTS, self.objects.append,
                                 LATCHED_QOS)
        self.create_subscription(ThinkingState, topics.THINKING_STATE, self._on_state,
                                 LATCHED_QOS)
        self.create_subscription(LearningPlan, topics.PLANS, self.plans.append, EVENT_LIVE_QOS)
        self.create_subscription(CandidateUpdate, topics.CANDIDATES, self.candidates.append,
                                 EVENT_LIVE_QOS)
        self.create_subscription(VerificationResult, topics.VERIFICATIONS,
                                 self.verifications.append, EVENT_LIVE_QOS)

    def destroy_node(self) -> None:
        destroy_actions(self)
        super().destroy_node()

    def _on_state(self, msg: ThinkingState) -> None:
        self.state = msg

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str,
                   cause: Callable[[], str] | None = None, say: bool = True) -> None:
        """Spin until predicate() holds; DriverError after `timeout` s. With `say`, a wait
        longer than ros_async.SAY_AFTER s is said on the console, with `cause()` when
        given."""
        started = time.monotonic()
        deadline = started + timeout
        say_at = started + ros_async.SAY_AFTER if say else None
        while not predicate():
            now = time.monotonic()
            if now > deadline:
                raise DriverError(f'timed out after {timeout:.0f} s waiting for {what}'
                                  + (f' ({cause()})' if cause else ''))
            if say_at is not None and now >= say_at:
                self.get_logger().warning(f'waiting {now - started:.0f} s for {what}'
                                          + (f': {cause()}' if cause else ''))
                say_at = now + ros_async.SAY_EVERY
            self._spin_once(0.05)

    def service_cause(self, client) -> str:
        """Why a call may still be unanswered (`tli_common.ros_async.service_cause`)."""
        return ros_async.service_cause(self, client)

    def call(self, client, request, timeout: float = 60.0, repeat_after: float = 0.0):
        """The checked answer to one request. `repeat_after` > 0 (requests that are safe to
        repeat: a read): sent again after that many seconds without an answer, so that a
        request lost on the way, or while the link was down, does not end the run."""
        cause = lambda: self.service_cause(client)   # noqa: E731
        self.spin_until(client.service_is_ready, timeout, f'service {client.srv_name}', cause)
        deadline = time.monotonic() + timeout
        while True:
            future = client.call_async(request)
            patience = deadline - time.monotonic()
            if repeat_after > 0:
                patience = min(patience, repeat_after)
            try:
                self.spin_until(future.done, max(0.05, patience),
                                f'an answer from {client.srv_name}', cause)
            except DriverError:
                client.remove_pending_request(future)
                if repeat_after <= 0 or time.monotonic() >= deadline:
                    raise DriverError(f'timed out after {timeout:.0f} s waiting for an answer '
                                      f'from {client.srv_name} ({cause()})') from None
                continue
            return self._checked(client, future.result())

    def call_many(self, client, requests: Sequence[Any], timeout: float = 60.0,
                  window: int = 8) -> list:
        """The answers to `requests` (in their order), up to `window` of them in flight at once
        (a service's request queue keeps the last 10: more in flight could lose some), each
        checked as `call` checks one; `timeout` bounds each answer's wait."""
        self.spin_until(client.service_is_ready, timeout, f'service {client.srv_name}')
        answers: list[Any] = [None] * len(requests)
        pending: dict[int, Any] = {}
        sent = 0
        while sent < len(requests) or pending:
            while sent < len(requests) and len(pending) < window:
                pending[sent] = client.call_async(requests[sent])
                sent += 1
            self.spin_until(lambda: any(f.done() for f in pending.values()), timeout,
                            f'an answer from {client.srv_name}',
                            lambda: self.service_cause(client))
            for index in [i for i, f in pending.items() if f.done()]:
                answers[index] = self._checked(client, pending.pop(index).result())
        return answers

    @staticmethod
    def _checked(client, response):
        if hasattr(response, 'success') and not response.success:
            raise DriverError(f'{client.srv_name}: {response.message}')
        return response

    def action_endpoints(self, client: ActionClient) -> tuple[bool, str]:
        """(does the graph show a server behind each of the action's services and topics,
        a description of what it shows), for a client whose `server_is_ready` says no."""
        base = f'{self.resolve_service_name(client._action_name)}/_action/'
        servers = {s: self.count_services(base + s) for s in ACTION_SERVICES}
        publishers = {t: self.count_publishers(base + t) for t in ACTION_TOPICS}
        shown = ', '.join([f'{s}: {n} server(s)' for s, n in servers.items()]
                          + [f'{t}: {n} publisher(s)' for t, n in publishers.items()])
        return min(*servers.values(), *publishers.values()) > 0, shown

    def wait_for_action_server(self, client: ActionClient, what: str,
                               timeout: float = 60.0) -> None:
        """Until rcl finds the action server available. rcl's check is stricter than a goal
        needs: for each of the action's services it also wants as many request readers as
        response writers in the whole ROS domain, and the client's own matches alike, which an
        endpoint of another graph coming or going upsets for a while. If the graph shows a
        server behind every service and topic after `timeout`, the goal is sent anyway with a
        warning (its acceptance is the test then); if not, DriverError says what is missing."""
        try:
            self.spin_until(client.server_is_ready, timeout, what)
        except DriverError as err:
            present, shown = self.action_endpoints(client)
            if not present:
                raise DriverError(f'{err} ({shown})') from None
            self.get_logger().warning(f'{what} is not ready by the rcl check after '
                                      f'{timeout:.0f} s although the graph shows it ({shown}); '
                                      'sending the goal')

    def wait_for_subscribers(self, wanted: Sequence[tuple[str, int]], timeout: float) -> None:
        """Until each (topic, count) has at least that many subscribers."""
        for topic, minimum in wanted:
            self.spin_until(lambda: self.count_subscribers(topic) >= minimum, timeout,
                            f'{minimum} subscriber(s) of {topic}')

    def wait_ready(self, nodes: Sequence[str], timeout: float,
                   own: Sequence[Any] = ()) -> None:
        """The start-up handshake: until each node's ``<node>/ready`` (`tli_common.readiness`)
        answers success, and the driver's own endpoints in `own` have matched their peers; a
        timeout names what was still waiting."""
        deadline = time.monotonic() + timeout
        for name in nodes:
            client = self.create_client(Trigger, f'{name}/ready')
            try:
                answer = None
                while True:
                    left = deadline - time.monotonic()
                    self.spin_until(client.service_is_ready, max(0.1, left),
                                    f'service {client.srv_name}')
                    # a request sent before the reply path matched gets no answer: asked
                    # again after a second
                    future = client.call_async(Trigger.Request())
                    patience = min(deadline, time.monotonic() + 1.0)
                    while not future.done() and time.monotonic() < patience:
                        self._spin_once(0.05)
                    if future.done():
                        answer = future.result()
                        if answer.success:
                            break
                    else:
                        client.remove_pending_request(future)
                    if time.monotonic() > deadline:
                        raise DriverError(f'{name} not ready after {timeout:.0f} s:\n'
                                          + (answer.message if answer is not None
                                             else 'no answer'))
                    self._pause(0.1)
            finally:
                self.destroy_client(client)
        for endpoint in own:
            self.spin_until(lambda e=endpoint: endpoint_state(self, e)[0],
                            max(0.1, deadline - time.monotonic()),
                            endpoint_state(self, endpoint)[1])

    def _pause(self, seconds: float) -> None:
        until = time.monotonic() + seconds
        while time.monotonic() < until:
            self._spin_once(min(0.05, max(0.0, until - time.monotonic())))

    def settle(self, seconds: float = 1.0) -> None:
        """A moment for endpoints to match: discovery shows one slightly before the publishers
        have matched it. With `peers` set (a composed graph: every node is in this process)
        the moment ends as soon as every endpoint pair among them has matched; `seconds` bounds
        it either way (a pair whose QoS cannot match never does)."""
        deadline = time.monotonic() + seconds
        nodes = None if self.peers is None else [*self.peers, self]

        def done() -> bool:
            return time.monotonic() > deadline or (nodes is not None and not unmatched(nodes))

        self.spin_until(done, seconds + 5.0, 'endpoint matching')


class WorldDriver(GraphDriver):
    """Drives an episode protocol against a running TLI graph, with bounded waits."""

    # the nodes wait_for_graph waits for
    GRAPH_NODES = ('sim_node', 'perception_node', 'memory_node', 'learning_node',
                   'thinking_node')

    def __init__(self, spin_once: Callable[[float], None] | None = None, **kwargs) -> None:
        super().__init__('tli_driver', spin_once, **kwargs)
        self.observations: dict[str, Observation] = {}
        self.evidence: list[Evidence] = []
        self.open_set_checks: list[OpenSetCheck] = []
        self._observations = self.create_subscription(Observation, topics.OBSERVATIONS,
                                                      self._on_observation, EVENT_LIVE_QOS)
        self.create_subscription(Evidence, topics.EVIDENCE, self.evidence.append, EVENT_LIVE_QOS)
        self.create_subscription(OpenSetCheck, topics.OPEN_SET_CHECKS,
                                 self.open_set_checks.append, EVENT_LIVE_QOS)
        self._place = self.create_client(PlaceObject, topics.PLACE_OBJECT)
        self._truth = self.create_client(EpisodeTruth, topics.EPISODE_TRUTH)
        self._recognize = self.create_client(Recognize, topics.RECOGNIZE)
        self._recall = self.create_client(Recall, topics.RECALL)
        self._adapt = ActionClient(self, Adapt, topics.ADAPT)

    # ------------------------------------------------------------------ spinning
    def _on_observation(self, msg: Observation) -> None:
        self.observations[msg.episode_id] = msg

    def wait_for_graph(self, timeout: float = 60.0) -> None:
        for client in (self._place, self._recognize, self._recall):
            self.spin_until(client.service_is_ready, timeout, f'service {client.srv_name}')
        self.wait_for_action_server(self._adapt, 'the Adapt action server', timeout)
        self.spin_until(lambda: bool(self.objects), timeout, 'the latched learning objects')
        # Episodes published before perception and memory have matched them would be lost:
        # the handshake (the simulator's streams, perception's, memory's, and the driver's own
        # observations subscription), in separate processes as in one.
        self.wait_ready(('sim_node', 'perception_node', 'memory_node'), timeout,
                        own=(self._observations,))
        # the endpoints no handshake covers (a device beside the world, thinking's events)
        self.settle()

    # ------------------------------------------------------------------ protocol steps
    def present(self, count: int, labelled: bool,
                progress: Callable[[int], None] | None = None,
                max_outstanding: int = 8, object_name: str = '',
                anomaly: str = '') -> list[str]:
        """Present `count` new episodes; returns their ids once perception observed them all.

        At most `max_outstanding` episodes wait for perception at any time (flow control).
        object_name asks the world for that object ('' : the world chooses); anomaly for that
        anomaly of the first frame set ('' : as the world draws; 'none': a normal one).
        """
        ids = []
        for _ in range(count):
            self.spin_until(
                lambda: sum(i not in self.observations for i in ids) < max_outstanding, 60.0,
                'perception to catch up')
            response = self.call(self._place, PlaceObject.Request(
                provide_label=labelled, object_name=object_name, anomaly=anomaly))
            ids.append(response.episode_id)
            if progress:
                progress(1)
        self.spin_until(lambda: all(i in self.observations for i in ids), 60.0,
                        f'observations of {len(ids)} episodes')
        return ids

    def wait_in_memory(self, ids: Sequence[str], labelled: bool, timeout: float = 30.0) -> None:
        def stored() -> bool:
            response = self.call(self._recall, Recall.Request(
                kind=Recall.Request.KIND_OBSERVATIONS, episode_ids=list(ids),
                labelled_only=labelled), repeat_after=REPEAT_AFTER)
            return len(response.observations) == len(ids)
        self.spin_until(stored, timeout, f'{len(ids)} episodes in memory')

    def adapt(self, max_cycles: int = 0, feedback: Callable[[Adapt.Feedback], None] | None = None,
              timeout: float = 900.0, episode_ids: Sequence[str] = (), restart: bool = False,
              initial_features: Sequence[str] = (), max_problems: int = 0) -> Adapt.Result:
        """Send an Adapt goal and wait for its result (and the O_t it ends with)."""
        self.wait_for_action_server(self._adapt, 'the Adapt action server')
        goal_future = self._adapt.send_goal_async(
            Adapt.Goal(max_cycles=max_cycles, episode_ids=list(episode_ids), restart=restart,
                       initial_features=list(initial_features), max_problems=max_problems),
            feedback_callback=(lambda fb: feedback(fb.feedback)) if feedback else None)
        self.spin_until(goal_future.done, 60.0, 'the Adapt goal to be accepted')
        handle = goal_future.result()
        if not handle.accepted:
            raise DriverError('thinking rejected the Adapt goal')
        result_future = handle.get_result_async()
        self.spin_until(result_future.done, timeout, 'the Adapt result', say=False)
        result = result_future.result().result
        if not result.success:
            raise DriverError(f'adaptation failed after {result.cycles} cycle(s), '
                              f'{result.accepted_updates} accepted update(s) (O_t revision '
                              f'{result.revision}, kept): {result.message}')
        # The final O_t is published before the result; make sure it arrived here too.
        self.spin_until(lambda: self.objects and self.objects[-1].revision >= result.revision,
                        30.0, f'learning objects revision {result.revision}')
        return result

    def recognize(self, ids: Sequence[str], model_id: str = '') -> list[str]:
        return self.recognize_open(ids, model_id, open_set=False)[0]

    def recognize_open(self, ids: Sequence[str], model_id: str = '',
                       open_set: bool = True) -> tuple[list[str], list[bool]]:
        """Labels and, with open_set, whether the model's outputs explain each episode."""
        request = Recognize.Request(observations=[self.observations[i] for i in ids],
                                    model_id=model_id, open_set=open_set)
        response = self.call(self._recognize, request, repeat_after=REPEAT_AFTER)
        return list(response.labels), [bool(v) for v in response.explained]

    def novelty_scores(self, ids: Sequence[str], model_id: str = '') -> list[float]:
        """The open-set novelty score of each episode under a model (higher: less explained)."""
        request = Recognize.Request(observations=[self.observations[i] for i in ids],
                                    model_id=model_id, open_set=True)
        return [float(v) for v in self.call(self._recognize, request,
                                            repeat_after=REPEAT_AFTER).novelty_scores]

    def truths(self, ids: Sequence[str]) -> list[EpisodeTruth.Response]:
        """The world's whole truth of each episode (category, object, anomaly, ...): one
        pipelined lookup per episode."""
        return self.call_many(self._truth, [EpisodeTruth.Request(episode_id=i) for i in ids])

    def truth(self, ids: Sequence[str]) -> list[str]:
        return [t.category for t in self.truths(ids)]

    def truth_objects(self, ids: Sequence[str]) -> list[str]:
        """The world's object name of each episode (several objects may share a category)."""
        return [t.object_name for t in self.truths(ids)]

    def truth_anomalies(self, ids: Sequence[str]) -> list[str]:
        """The world's anomaly of each episode's first frame ('' none)."""
        return [t.anomaly for t in self.truths(ids)]
