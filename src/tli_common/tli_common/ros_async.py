"""Small helpers for awaiting inside rclpy coroutine callbacks (no blocking spins)."""

from __future__ import annotations

from collections.abc import Callable
import os
import time
from typing import Any

from rclpy.client import Client
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future

# A wait on a peer longer than this [s] is said (drivers on the console, nodes in their log),
# and again every SAY_EVERY s.
SAY_AFTER = 5.0
SAY_EVERY = 15.0


def servers_of(node: Node, service: str) -> list[str]:
    """The nodes on the graph that serve `service` (a fully qualified name)."""
    found = []
    for name, namespace in node.get_node_names_and_namespaces():
        try:
            served = node.get_service_names_and_types_by_node(name, namespace)
        except Exception:   # noqa: BLE001 - the node left the graph meanwhile
            continue
        if any(s == service for s, _ in served):
            found.append(f'{namespace.rstrip("/")}/{name}')
    return found


def service_cause(node: Node, client: Client) -> str:
    """Why a call may still be unanswered: no server discovered, or a matched one silent."""
    servers = servers_of(node, node.resolve_service_name(client.srv_name))
    if not client.service_is_ready():
        return ((f'served by {", ".join(servers)} on the graph, but not matched yet'
                 if servers else 'no node on the graph serves it')
                + ': its node stopped, or the link to its host is down, or it runs on '
                f'another ROS_DOMAIN_ID (this one: {os.environ.get("ROS_DOMAIN_ID", "0")}) or '
                'out of the discovery range (ROS_AUTOMATIC_DISCOVERY_RANGE='
                f'{os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "")}, ROS_STATIC_PEERS)')
    return (f'{", ".join(servers) or "its server"} is matched but has not answered: busy, '
            'or the network between the hosts loses the request or the answer (a lossy '
            'link, a link that is down)')


async def sleep(node: Node, seconds: float) -> None:
    """Yield to the executor for about `seconds` of wall time, without blocking it."""
    future = Future()
    timer = None

    def _done() -> None:
        timer.cancel()
        if not future.done():
            future.set_result(None)

    # A wall-clock timer, so that waiting works also while simulated time stands still.
    timer = node.create_timer(max(seconds, 1e-4), _done,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        await future
    finally:
        node.destroy_timer(timer)


async def wait_until(node: Node, predicate: Callable[[], bool], timeout: float,
                     period: float = 0.005) -> bool:
    """Poll predicate (between executor turns) until it holds or timeout [s] passes."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        await sleep(node, period)
    return True


async def _await(node: Node, future: Future, timeout: float) -> bool:
    """Await a future with a deadline (one wall-clock timer, no polling); False on timeout."""
    expired = []

    def _expire() -> None:
        if not future.done():
            expired.append(True)
            future.cancel()

    timer = node.create_timer(max(timeout, 1e-3), _expire,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        await future
    finally:
        node.destroy_timer(timer)
    return not expired


async def call(node: Node, client: Client, request: Any, timeout: float,
               retry_after: float = 0.0,
               unanswered: Callable[[float], None] | None = None) -> Any:
    """Call a service from a coroutine; raises TimeoutError naming the service.

    ``retry_after`` > 0 (idempotent services only): a request not answered within that time is
    sent again until `timeout` has passed. Right after discovery a server can receive a request
    before its response writer has matched the client (rmw: "failed to send response"); the
    answer is then lost, not late. A link that is down loses every request until it is back.
    ``unanswered(seconds)`` is told each time an attempt went unanswered."""
    started = time.monotonic()
    if not client.service_is_ready():
        ready = await wait_until(node, client.service_is_ready, timeout)
        if not ready:
            raise TimeoutError(f'service {client.srv_name} is not available')
    while True:
        left = timeout - (time.monotonic() - started)
        attempt = min(left, retry_after) if retry_after > 0 else left
        future = client.call_async(request)
        if await _await(node, future, attempt):
            return future.result()
        client.remove_pending_request(future)
        if unanswered is not None:
            unanswered(time.monotonic() - started)
        if time.monotonic() - started >= timeout - 1e-3:
            raise TimeoutError(f'service {client.srv_name} did not answer within '
                               f'{timeout:.1f} s')


async def run_action(node: Node, client: Any, goal: Any, timeout: float,
                     feedback: Callable[[Any], None] | None = None) -> Any:
    """Send an action goal from a coroutine and await its result (GetResult response:
    .status and .result); raises TimeoutError naming the action, RuntimeError if rejected."""
    name = getattr(client, '_action_name', 'action')
    if not client.server_is_ready():
        if not await wait_until(node, client.server_is_ready, timeout):
            raise TimeoutError(f'action server {name} is not available')
    sent = client.send_goal_async(goal, feedback_callback=feedback)
    if not await _await(node, sent, timeout):
        raise TimeoutError(f'action server {name} did not answer the goal within {timeout:.1f} s')
    handle = sent.result()
    if not handle.accepted:
        raise RuntimeError(f'action server {name} rejected the goal')
    result = handle.get_result_async()
    if not await _await(node, result, timeout):
        raise TimeoutError(f'action {name} did not finish within {timeout:.1f} s')
    return result.result()
