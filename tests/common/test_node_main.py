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


_SLOW_STOP_NODE = '''
import pathlib, sys, time
from rclpy.node import Node
from tli_common.node_main import run_node

class SlowStop(Node):
    """Its destroy_node takes a while, as memory_node's writing a snapshot does."""
    def __init__(self):
        super().__init__('slow_stop')
        self.ticks = 0
        self.create_timer(0.05, self.tick)

    def tick(self):
        self.ticks += 1
        if self.ticks == 1:
            print('spinning', flush=True)

    def destroy_node(self):
        print('stopping', flush=True)
        out = pathlib.Path(sys.argv[1])
        with open(str(out) + '.tmp', 'w') as f:
            for i in range(15):
                f.write(f'{i}\\n')
                f.flush()
                time.sleep(0.1)
        out.with_name(out.name + '.tmp').replace(out)
        print('stopped', flush=True)
        super().destroy_node()

run_node(SlowStop)
'''


def _wait_for_line(process, line: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = process.stdout.readline()
        if got.strip() == line:
            return
        if not got and process.poll() is not None:
            break
    raise AssertionError(f'no {line!r} from the node (exit {process.poll()})')


def test_signals_during_the_stop_do_not_interrupt_it(tmp_path):
    """Ctrl-C in a terminal under ros2 launch: the node gets SIGINT from the terminal and again
    from launch (then SIGTERM after launch's timeout) while it is still stopping."""
    import signal
    import subprocess
    import sys
    script = tmp_path / 'slow_stop.py'
    script.write_text(_SLOW_STOP_NODE)
    out = tmp_path / 'written'
    process = subprocess.Popen([sys.executable, str(script), str(out)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_line(process, 'spinning')
        process.send_signal(signal.SIGINT)
        _wait_for_line(process, 'stopping')
        for sig in (signal.SIGINT, signal.SIGINT, signal.SIGTERM):
            time.sleep(0.2)
            process.send_signal(sig)
        _wait_for_line(process, 'stopped')
        assert process.wait(30) == 0
        stderr = process.stderr.read()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert 'Traceback' not in stderr and 'KeyboardInterrupt' not in stderr, stderr
    assert stderr.count('while stopping: finishing the stop first') == 3, stderr
    assert out.read_text().split() == [str(i) for i in range(15)]
    assert not (tmp_path / 'written.tmp').exists()
