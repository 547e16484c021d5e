"""The nodes' spin loop stops once its context is shut down, even when nothing wakes it.

rclpy's signal thread shuts the context down in C, where the executor's on_shutdown wake-up
does not run; an executor that woke just before that used to wait for a second signal."""

import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from tli_common.node_main import SHUTDOWN_CHECK_PERIOD, spin


def _spin_in_thread(executor):
    outcome = {}

    def run():
        try:
            spin(executor)
        except ExternalShutdownException:
            outcome['stopped'] = time.monotonic()
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, outcome


def test_spin_stops_when_the_context_is_shut_down_without_waking_it():
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    node = rclpy.create_node('idle_node', context=context)
    executor.add_node(node)
    try:
        thread, outcome = _spin_in_thread(executor)
        time.sleep(0.3)               # the executor is in its wait now, nothing due
        assert thread.is_alive()
        shut = time.monotonic()
        context.handle.shutdown()     # as rclpy's signal thread does: no on_shutdown callbacks
        thread.join(SHUTDOWN_CHECK_PERIOD + 2.0)
        assert not thread.is_alive(), 'spin did not see its context shut down'
        assert outcome['stopped'] - shut <= SHUTDOWN_CHECK_PERIOD + 0.5
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        context.try_shutdown()


def test_spin_runs_callbacks_until_shutdown():
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    node = rclpy.create_node('ticking_node', context=context)
    ticks = []
    node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    executor.add_node(node)
    try:
        thread, outcome = _spin_in_thread(executor)
        time.sleep(0.5)
        context.try_shutdown()        # the Python shutdown wakes the executor at once
        thread.join(2.0)
        assert not thread.is_alive() and 'stopped' in outcome
        assert len(ticks) >= 20, len(ticks)
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
