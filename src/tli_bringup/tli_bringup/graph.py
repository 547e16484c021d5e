"""Start the TLI node graph: each node its own process (default) or composed in one executor.

This is the launch layer (launch/launch_ros are not available as wheels); what the graph runs,
with which parameters, is `tli_bringup.graph_config`.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import pathlib
import signal
import subprocess
import sys
import time
import weakref
from collections.abc import Mapping
from typing import Any

import yaml
from ament_index_python.packages import get_package_prefix
from tli_bringup.graph_config import (ALL_NODES, GraphConfig, is_device_scenario,
                                      node_parameters, node_remaps, only_nodes, remap_args)


def node_classes() -> dict[str, type]:
    from tli_bringup.live_view import LiveView
    from tli_bringup.recorder_node import RecorderNode
    from tli_learning.learning_node import LearningNode
    from tli_learning.recognition_node import RecognitionNode
    from tli_memory.memory_node import MemoryNode
    from tli_perception.display_node import DisplayNode
    from tli_perception.perception_node import PerceptionNode
    from tli_sim.device_sim_node import DeviceSimNode
    from tli_sim.sim_node import SimNode
    from tli_thinking.thinking_node import ThinkingNode

    return {'memory_node': MemoryNode, 'learning_node': LearningNode,
            'thinking_node': ThinkingNode, 'perception_node': PerceptionNode,
            'recognition_node': RecognitionNode,
            'sim_node': SimNode, 'display_node': DisplayNode,
            'device_sim_node': DeviceSimNode, 'recorder_node': RecorderNode,
            'live_view': LiveView}


# Handlers make_lean took out of a node's wait set, until `destroy` (node -> handlers).
_LEAN_HANDLERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def make_lean(node) -> None:
    """Take a node's default QoS-event handlers out of its executor's wait set.

    rclpy gives every publisher and subscription handlers that only log incompatible QoS or
    types; a single-threaded executor rebuilds its wait set from every entity of every node at
    each turn, and in a composed graph of our own nodes (whose QoS match by construction) these
    handlers were about half of the entities: about 15 % of an experiment round went into that
    bookkeeping. The handlers stay owned by their publisher or subscription; `destroy` gives
    them back to the node first (rclpy's destroy_node removes them from its waitables).
    Nothing else of the node changes."""
    from rclpy.event_handler import EventHandler

    handlers = [w for w in node.waitables if isinstance(w, EventHandler)]
    for handler in handlers:
        node.remove_waitable(handler)
    _LEAN_HANDLERS.setdefault(node, []).extend(handlers)


def compose(context, executor, params: Mapping[str, Mapping[str, Any]],
            remaps: Mapping[str, Mapping[str, str]] | None = None,
            overrides: bool = True, lean: bool = False) -> list:
    """Create every node of `params` in `context` and add it to `executor` (one process).

    overrides: the parameters are given to each node as overrides (they win over any parameter
    file); False: the context's arguments carry them (a parameters file the user's own
    ``--ros-args`` may override, as in processes mode). lean: nodes without parameter services
    (`ros2 param` cannot reach them) and without default QoS-event handlers (`make_lean`).
    The process's BLAS is limited to one thread, as in every node process (`tli_common.threads`).
    """
    from rclpy.parameter import Parameter
    from tli_common.threads import limit_blas_threads

    limit_blas_threads()

    classes = node_classes()
    nodes = []
    order = [n for _, _, n in ALL_NODES if n in params]
    for name in order:
        given = [Parameter(k, value=v) for k, v in params[name].items()] if overrides else []
        extra = {}
        if remaps and remaps.get(name):
            # node-local remaps; the context's global arguments (a namespace) still apply
            extra = {'cli_args': ['--ros-args', *remap_args(remaps[name])]}
        if lean:
            extra['start_parameter_services'] = False
        node = classes[name](context=context, parameter_overrides=given, **extra)
        unknown = sorted(k for k in params[name] if overrides and not node.has_parameter(k))
        if unknown:   # an override the node never declared would be silently ignored
            node.destroy_node()
            destroy(executor, nodes)
            raise ValueError(f'{name} has no parameter(s) {unknown}')
        if lean:
            make_lean(node)
        executor.add_node(node)
        nodes.append(node)
    return nodes


def destroy(executor, nodes) -> None:
    for node in reversed(nodes):
        executor.remove_node(node)
        for handler in _LEAN_HANDLERS.pop(node, []):
            node.add_waitable(handler)
        node.destroy_node()


@contextlib.contextmanager
def composed_graph(config: GraphConfig, quiet: bool = False):
    """The whole graph plus a driver in one process, own context and executor.

    The driver is a DeviceDriver for device scenarios, else a WorldDriver.

    Yields the driver; every node is destroyed (the bag closed) and the context shut down on
    exit. quiet keeps the nodes' logs to warnings and errors.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.logging import LoggingSeverity

    from tli_bringup.device_driver import DeviceDriver
    from tli_bringup.driver import WorldDriver

    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes = []
    quietened = []
    try:
        nodes = compose(context, executor, node_parameters(config), node_remaps(config),
                        lean=config.lean)
        if quiet:
            # Logger levels are process-wide by name: the same names are given back on exit.
            quietened = [node.get_logger() for node in nodes]
            for logger in quietened:
                logger.set_level(LoggingSeverity.WARN)
        if config.device:
            from tli_bringup.device_driver import WorldDeviceDriver
            driver_class = WorldDeviceDriver
        else:
            driver_class = DeviceDriver if is_device_scenario(config.scenario) else WorldDriver
        driver = driver_class(spin_once=lambda t: executor.spin_once(timeout_sec=t),
                              context=context, **({'start_parameter_services': False}
                                                  if config.lean else {}))
        if config.lean:
            make_lean(driver)
        executor.add_node(driver)
        driver.peers = list(nodes)
        nodes.append(driver)
        yield driver
    finally:
        destroy(executor, nodes)
        executor.shutdown()
        rclpy.try_shutdown(context=context)
        for logger in quietened:
            logger.set_level(LoggingSeverity.UNSET)


def executable(package: str, name: str) -> pathlib.Path:
    """The installed executable as `ros2 run` finds it: <prefix>/lib/<package>/<name>."""
    path = pathlib.Path(get_package_prefix(package)) / 'lib' / package / name
    if not path.exists():
        raise FileNotFoundError(f'{path} does not exist; build the workspace (make build)')
    return path


def params_yaml(params: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """A ROS parameters file's content: each node's section keyed ``/**/<node>`` so that it
    applies in whatever namespace the node runs."""
    return {f'/**/{name}': {'ros__parameters': dict(values)} for name, values in params.items()}


def namespace_args(namespace: str) -> list[str]:
    """ROS arguments that put a node in `namespace`, its simulated clock with it ('' : none)."""
    namespace = namespace.strip()
    if not namespace or namespace == '/':
        return []
    if not namespace.startswith('/'):
        namespace = '/' + namespace
    return ['-r', f'__ns:={namespace.rstrip("/")}', '-r', f'/clock:={namespace.rstrip("/")}/clock']


def user_ros_args(args: list[str]) -> list[str]:
    """The arguments after ``--ros-args`` (without it); anything else is refused by name."""
    if not args:
        return []
    if args[0] != '--ros-args':
        raise SystemExit(f'tli_graph: unknown arguments {args} (ROS arguments go after '
                         f'--ros-args)')
    return [a for a in args[1:] if a != '--ros-args']


def start_processes(params: Mapping[str, Mapping[str, Any]], log_dir: pathlib.Path,
                    env: Mapping[str, str] | None = None,
                    remaps: Mapping[str, Mapping[str, str]] | None = None,
                    ros_args: list[str] | None = None) -> dict[str, subprocess.Popen]:
    """Start each node as its own process with a ROS parameters file; logs go to log_dir.

    ``ros_args`` (namespace, remaps, ``-p``, ``--params-file``) go to every node after its own
    parameters file, so they override it, as with ``ros2 run ... --ros-args``. Each node runs in
    its own session: a terminal's Ctrl-C reaches only this process, which stops every node
    once (`stop_processes`)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    processes = {}
    environment = dict(os.environ if env is None else env)
    environment.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    for package, exe, name in ALL_NODES:
        if name not in params:
            continue
        param_file = log_dir / f'{name}.params.yaml'
        param_file.write_text(yaml.safe_dump(params_yaml({name: params[name]})))
        log = open(log_dir / f'{name}.log', 'w')  # noqa: SIM115 (kept open for the process)
        processes[name] = subprocess.Popen(
            [str(executable(package, exe)), '--ros-args', '--params-file', str(param_file),
             *remap_args((remaps or {}).get(name, {})), *(ros_args or [])],
            stdout=log, stderr=subprocess.STDOUT, env=environment, start_new_session=True)
    return processes


def stop_processes(processes: Mapping[str, subprocess.Popen], timeout: float = 5.0) -> None:
    """SIGINT to every node once; whoever has not exited after `timeout` s is killed."""
    for proc in processes.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for proc in processes.values():
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class Stopped(Exception):
    """SIGTERM or SIGINT arrived (`raise_stopped` as their handler): stop what runs."""


def raise_stopped(signum, frame) -> None:
    raise Stopped(signal.Signals(signum).name)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description='Run the TLI node graph until Ctrl-C or SIGTERM. Arguments after '
                    '--ros-args (remaps, -p, --params-file) go to every node.')
    parser.add_argument('--scenario', default='feature_adaptation')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--strategy', default='proposed',
                        help='thinking strategy (device worlds: also rl)')
    parser.add_argument('--mode', choices=('processes', 'composed'), default='processes')
    parser.add_argument('--namespace', default='',
                        help='namespace of every node (and its /clock), e.g. /robot1')
    parser.add_argument('--bag', default='', help='record events to this new bag directory')
    parser.add_argument('--record-sensors', action='store_true')
    parser.add_argument('--live', nargs='?', type=int, const=8765, default=-1, metavar='PORT',
                        help='also serve the run to Foxglove (live_view) on PORT (8765)')
    parser.add_argument('--autonomous', action='store_true',
                        help='let thinking start cycles by itself as labelled evidence arrives')
    parser.add_argument('--log-dir', default=str(pathlib.Path('output') / 'logs' / 'graph'),
                        help='processes mode: where each node logs')
    parser.add_argument('--state', default='', metavar='DIR',
                        help="keep K_t (memory's journal) and thinking's O_t and Phi_t in DIR "
                             "('' : in memory only)")
    parser.add_argument('--only', default='', metavar='NODE[,NODE...]',
                        help='start only these nodes of the graph, with the parameters the '
                             'whole graph gives them (the rest runs on other hosts)')
    argv = sys.argv[1:] if argv is None else argv
    ours, ros = (argv[:argv.index('--ros-args')], argv[argv.index('--ros-args'):]) \
        if '--ros-args' in argv else (argv, [])
    args = parser.parse_args(ours)
    ros_args = namespace_args(args.namespace) + user_ros_args(ros)
    config = GraphConfig(scenario=args.scenario, seed=args.seed, strategy=args.strategy,
                         bag=args.bag, record_sensors=args.record_sensors,
                         thinking_overrides={'autonomous': args.autonomous},
                         live_port=args.live, state_dir=args.state)
    params = node_parameters(config)
    if args.only:
        try:
            params = only_nodes(params, args.only)
        except ValueError as err:
            parser.error(str(err))
    if args.mode == 'processes':
        log_dir = pathlib.Path(args.log_dir)
        previous = {s: signal.signal(s, raise_stopped) for s in (signal.SIGINT, signal.SIGTERM)}
        processes = {}
        try:
            processes = start_processes(params, log_dir, remaps=node_remaps(config),
                                        ros_args=ros_args)
            print(f'started {", ".join(processes)}; logs in {log_dir}; Ctrl-C stops',
                  flush=True)
            while all(p.poll() is None for p in processes.values()):
                time.sleep(0.2)
            failed = [n for n, p in processes.items() if p.poll() is not None]
            print(f'tli_graph: {", ".join(failed)} exited; stopping the graph', file=sys.stderr)
        except Stopped:
            pass
        finally:
            for s in previous:   # a second signal must not interrupt the stopping
                signal.signal(s, signal.SIG_IGN)
            stop_processes(processes)
        return
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from tli_common.dds import use_large_frames
    from tli_common.node_main import signals_held, spin

    log_dir = pathlib.Path(args.log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    param_file = log_dir / 'graph.params.yaml'
    param_file.write_text(yaml.safe_dump(params_yaml(params)))
    transport = use_large_frames()
    rclpy.init(args=['--ros-args', '--params-file', str(param_file), *ros_args])
    print(transport, flush=True)
    executor = SingleThreadedExecutor()
    nodes = compose(rclpy.get_default_context(), executor, params, node_remaps(config),
                    overrides=False)
    print(f'composed {", ".join(n.get_name() for n in nodes)}; Ctrl-C stops', flush=True)
    try:
        spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:   # noqa: BLE001
        if rclpy.ok():   # not a callback cut short by a signal's shutdown: a real error
            raise
    finally:
        with signals_held('tli_graph'):
            destroy(executor, nodes)
            rclpy.try_shutdown()


if __name__ == '__main__':
    main(sys.argv[1:])
