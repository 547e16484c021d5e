"""Does the live view slow the graph? An experiment-1 round with and without it.

Each seed runs the graph twice, once without a live view and once with one and a Foxglove
WebSocket client subscribed to every channel (reading all the while, in a process of its own,
as the Foxglove app is): the training episodes, thinking's adaptation, the test episodes with
live recognition. Prints the seconds of the adaptation and of the whole protocol, per run and
as medians, what the client received, and (processes mode) the CPU seconds the live view's
process used.
``--mode processes`` (default) runs every node in its own process as `tli_graph` and
`tli_demo --live` do; ``composed`` puts the view into the graph's one executor with every node.

    python scripts/bench_live_view.py --seeds 1 2 3 4 5 [--mode composed]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import socket
import statistics
import struct
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))

import contextlib  # noqa: E402
import pathlib  # noqa: E402
import tempfile  # noqa: E402

from tli_bringup.graph import composed_graph  # noqa: E402
from tli_bringup.graph_config import GraphConfig


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def read_all(port: int, stop, results) -> None:
    """A Foxglove client (its own process, as the Foxglove app is) that subscribes to every
    channel it is offered and reads everything until `stop` is set; puts what it got."""
    from websockets.sync.client import connect

    deadline = time.monotonic() + 30.0
    while True:
        try:
            ws = connect(f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'],
                         ping_interval=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)
    channels, counts, size = {}, collections.Counter(), 0
    with ws:
        while not stop.is_set():
            try:
                raw = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            if isinstance(raw, str):
                op = json.loads(raw)
                if op['op'] == 'advertise':
                    new = [c for c in op['channels'] if c['id'] not in channels]
                    channels.update({c['id']: c['topic'] for c in new})
                    ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                        {'id': c['id'], 'channelId': c['id']} for c in new]}))
                continue
            counts[channels.get(struct.unpack_from('<I', raw, 1)[0], '?')] += 1
            size += len(raw)
    results.put((dict(counts), size))


class Reader:
    """read_all in a process of its own."""

    def __init__(self, port: int) -> None:
        import multiprocessing
        ctx = multiprocessing.get_context('spawn')
        self.stop = ctx.Event()
        self._results = ctx.Queue()
        self._process = ctx.Process(target=read_all, args=(port, self.stop, self._results),
                                    daemon=True)
        self.counts: dict[str, int] = {}
        self.bytes = 0

    def start(self) -> None:
        self._process.start()

    def join(self, timeout: float) -> None:
        self.counts, self.bytes = self._results.get(timeout=timeout)
        self._process.join(timeout)


def cpu_seconds(pid: int) -> float:
    """User and system CPU time of a running process (Linux)."""
    fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


@contextlib.contextmanager
def processes_graph(config: GraphConfig, cpu: dict):
    """Every node in its own process (as tli_graph starts them) and a driver here; `cpu` gets
    the live view's CPU seconds before the processes stop."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from tli_bringup.driver import WorldDriver
    from tli_bringup.graph import start_processes, stop_processes
    from tli_bringup.graph_config import node_parameters

    logs = pathlib.Path(tempfile.mkdtemp(prefix='tli_bench_live_'))
    processes = start_processes(node_parameters(config), logs)
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    driver = WorldDriver(spin_once=lambda t: executor.spin_once(timeout_sec=t), context=context)
    executor.add_node(driver)
    try:
        yield driver
    finally:
        if 'live_view' in processes and processes['live_view'].poll() is None:
            cpu['live_view'] = cpu_seconds(processes['live_view'].pid)
        executor.remove_node(driver)
        driver.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
        stop_processes(processes)


def run(seed: int, live: bool, scenario: str, mode: str) -> dict:
    from tli_sim.scenario import load_scenario

    world = load_scenario(scenario)
    port = free_port() if live else -1
    config = GraphConfig(scenario=scenario, seed=seed, strategy='proposed', live_port=port)
    reader = Reader(port) if live else None
    started = time.monotonic()
    cpu: dict[str, float] = {}
    graph = (composed_graph(config, quiet=True) if mode == 'composed'
             else processes_graph(config, cpu))
    with graph as driver:
        driver.wait_for_graph()
        if reader is not None:
            reader.start()
            time.sleep(3.0)     # subscribed before the run
        began = time.monotonic()
        train = driver.present(world.protocol.train_per_round, labelled=True)
        driver.wait_in_memory(train, labelled=True)
        adapt_start = time.monotonic()
        driver.adapt()
        adapt = time.monotonic() - adapt_start
        test = driver.present(world.protocol.test_per_round, labelled=False)
        driver.recognize(test, driver.objects[-1].model.model_id)
        protocol = time.monotonic() - began
        if reader is not None:     # before the server stops
            time.sleep(1.0)
            reader.stop.set()
            reader.join(5.0)
    return {'seed': seed, 'live': live, 'adapt_s': adapt, 'protocol_s': protocol,
            'total_s': time.monotonic() - started,
            'received': dict(reader.counts) if reader else {},
            'megabytes': reader.bytes / 1e6 if reader else 0.0,
            'view_cpu_s': cpu.get('live_view')}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[1, 2, 3, 4, 5])
    parser.add_argument('--scenario', default='feature_adaptation')
    parser.add_argument('--mode', choices=('processes', 'composed'), default='processes')
    args = parser.parse_args()
    rows = []
    for seed in args.seeds:
        for live in (False, True):
            row = run(seed, live, args.scenario, args.mode)
            rows.append(row)
            print(f'seed {seed} live {str(live):5}: adapt {row["adapt_s"]:6.2f} s, protocol '
                  f'{row["protocol_s"]:6.2f} s' + (
                      f'; client got {sum(row["received"].values())} messages, '
                      f'{row["megabytes"]:.1f} MB' if live else '') + (
                      f'; live_view used {row["view_cpu_s"]:.2f} s of CPU'
                      if row['view_cpu_s'] is not None else ''), flush=True)
    for key in ('adapt_s', 'protocol_s'):
        off = statistics.median(r[key] for r in rows if not r['live'])
        on = statistics.median(r[key] for r in rows if r['live'])
        print(f'median {key[:-2]}: without {off:.2f} s, with the live view {on:.2f} s '
              f'({100.0 * (on - off) / off:+.1f} %)')
    view_cpu = [r['view_cpu_s'] for r in rows if r['view_cpu_s'] is not None]
    if view_cpu:
        print(f'median CPU of the live view process: {statistics.median(view_cpu):.2f} s')
    last = next(r for r in reversed(rows) if r['live'])
    print('what the client of the last live run received:',
          json.dumps(last['received'], sort_keys=True))


if __name__ == '__main__':
    main()
