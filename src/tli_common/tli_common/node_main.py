"""The Jazzy-safe main() shared by every TLI node executable, its spin loop, and the action
servers and clients a node destroys with itself."""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import rclpy
from rclpy.action import ActionClient, ActionServer
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import uninstall_signal_handlers

from tli_common.dds import use_large_frames
from tli_common.threads import limit_blas_threads

# Longest an executor waits before it looks at its context again (seconds).
SHUTDOWN_CHECK_PERIOD = 1.0


def destroy_actions(node: Node) -> None:
    """Destroy the node's action servers and clients (call it in destroy_node, before the
    base class's).

    rclpy's destroy_node destroys publishers, subscriptions, services, clients and timers but
    leaves a node's waitables to the garbage collector: until that ran, an action server's
    services and topics stayed on the graph, and a later graph in the same process and domain
    found the earlier graphs' action servers beside its own (and its client waited on them)."""
    for waitable in list(node.waitables):
        if isinstance(waitable, (ActionServer, ActionClient)):
            waitable.destroy()


def spin(executor: Executor) -> None:
    """`executor.spin()`, each wait bounded by SHUTDOWN_CHECK_PERIOD, until its context is shut
    down (ExternalShutdownException as from spin()).

    rclpy's signal thread wakes the executors (a guard condition) and shuts the context down in
    C, where the context's on_shutdown callbacks (the executor's own wake-up) do not run. An
    executor woken before the shutdown lands sees its context still ok, goes back to an
    unbounded wait, and a stopped node then waits for a second signal. A bounded wait sees the
    shut-down context within a period.
    """
    context = executor.context
    while context.ok():
        executor.spin_once(timeout_sec=SHUTDOWN_CHECK_PERIOD)
    raise ExternalShutdownException()


@contextmanager
def signals_held(name: str) -> Iterator[None]:
    """While a node stops: SIGINT and SIGTERM are said on stderr and otherwise ignored.

    A terminal's Ctrl-C reaches every process of its group, and `ros2 launch` sends its
    children SIGINT again (then SIGTERM after its timeout): rclpy's handler passes a second
    SIGINT on as KeyboardInterrupt, which broke off destroy_node in the middle of writing
    memory_node's snapshot. SIGKILL and SIGQUIT still end a node whose stop hangs. Outside the
    main thread (a node run from a test's thread) signals are not this code's to change."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    uninstall_signal_handlers()     # rclpy's, which shut the context down on the first signal

    def say(signum, _frame) -> None:
        sys.stderr.write(f'[{name}] {signal.Signals(signum).name} while stopping: finishing the '
                         'stop first (SIGKILL ends it at once)\n')
        sys.stderr.flush()
    previous = {sig: signal.signal(sig, say) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> None:
    limit_blas_threads()
    transport = use_large_frames()   # before rclpy.init: Fast DDS reads it then
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        node.get_logger().info(transport)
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
        with signals_held(node.get_name() if node is not None else 'tli'):
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
