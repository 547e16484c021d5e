"""The Jazzy-safe main() shared by every TLI node executable, its spin loop, and the action
servers and clients a node destroys with itself."""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.action import ActionClient, ActionServer
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from tli_common.threads import limit_blas_threads

# Longest an executor waits before it looks at its context again (seconds).
SHUTDOWN_CHECK_PERIOD = 1.0


def destroy_actions(node: Node) -> None:
    """Destroy the node's action servers and clients (call it in destroy_node, before the
    base class's).

    rclpy's destroy_node destroys publishers, subscriptions, services, clients and timers but
    leaves a node's waitables to the garbage collector: until that ran, an action server's
    services and topics stayed on the graph, and in one process a later graph on the same
    domain found the earlier graphs' PerformTask servers beside its own (its client then waited
    on them, and a test of five device graphs in a row timed out at the fourth)."""
    for waitable in list(node.waitables):
        if isinstance(waitable, (ActionServer, ActionClient)):
            waitable.destroy()


def spin(executor: Executor) -> None:
    """`executor.spin()`, each wait bounded by SHUTDOWN_CHECK_PERIOD, until its context is shut
    down (ExternalShutdownException as from spin()).

    rclpy's signal thread wakes the executors (a guard condition) and shuts the context down in
    C, where the context's on_shutdown callbacks (the executor's own wake-up) do not run. An
    executor woken before the shutdown lands sees its context still ok, goes back to an
    unbounded wait, and a stopped node then waits for a second signal (seen here: memory_node
    after a burst, 1 stop in 5). A bounded wait sees the shut-down context within a period.
    """
    context = executor.context
    while context.ok():
        executor.spin_once(timeout_sec=SHUTDOWN_CHECK_PERIOD)
    raise ExternalShutdownException()


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> None:
    limit_blas_threads()
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:   # noqa: BLE001
        # a signal shut the context down while a callback ran (its publish or call then
        # fails): a normal stop, not an error; anything else is one
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
