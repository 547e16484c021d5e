"""Start the TLI node graph: each node its own process (default) or composed in one executor.

This is the launch layer (launch/launch_ros are not available as wheels): it reads a scenario
only to configure the world and perception, exactly like a launch file reading a config. The
nodes themselves never read it; thinking gets X_0 and the protocol sizes as parameters.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import pathlib
import signal
import subprocess
import sys
import time
import weakref
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import yaml
from ament_index_python.packages import get_package_prefix
from tli_common import topics

# (package, executable, node name) of every node of the graph, in start order.
NODES = (
    ('tli_memory', 'memory_node', 'memory_node'),
    ('tli_learning', 'learning_node', 'learning_node'),
    ('tli_learning', 'recognition_node', 'recognition_node'),
    ('tli_thinking', 'thinking_node', 'thinking_node'),
    ('tli_perception', 'perception_node', 'perception_node'),
    ('tli_sim', 'sim_node', 'sim_node'),
    ('tli_perception', 'display_node', 'display_node'),
    ('tli_sim', 'device_sim_node', 'device_sim_node'),
)
RECORDER = ('tli_bringup', 'recorder_node', 'recorder_node')
LIVE_VIEW = ('tli_bringup', 'live_view', 'live_view')
# every node a graph may run, in start order: the recorder first (it misses nothing)
ALL_NODES = (RECORDER,) + NODES + (LIVE_VIEW,)


@dataclass(frozen=True)
class GraphConfig:
    """What a run of the graph needs: scenario, seed, thinking strategy, recording."""

    scenario: str = 'feature_adaptation'
    seed: int = 0
    strategy: str = 'proposed'
    routine_strategy: str = ''   # device worlds: how A_t adapts ('' : strategy)
    bag: str = ''                # '' : no recorder
    record_sensors: bool = False
    use_sim_time: bool = True
    thinking_overrides: Mapping[str, Any] | None = None
    learning_overrides: Mapping[str, Any] | None = None
    state_dir: str = ''          # '' : K_t and Phi_t in RAM only; else kept there (restarts)
    device: str = ''             # a device scenario run beside a tabletop world (experiment 4)
    recognition: bool = True     # the live recognition stream (the experiments leave it out:
                                 # it adds a Recognize call per observation and no evidence)
    lean: bool = False           # composed only: no parameter services and no default QoS-event
                                 # handlers (see `make_lean`; the experiments' measured runs)
    live_port: int = -1          # >= 0: the live view (Foxglove WebSocket) on this port
    params: Mapping[str, Mapping[str, Any]] | None = None   # node -> parameter -> value, over
                                 # everything above (`tli_experiment --param`)


# A device world beside a tabletop one: its camera, clock and reset move out of the tabletop's
# way (remapped), and the tabletop's ExecuteActions server leaves the robot's name to the device.
DEVICE_CAMERA = 'device/camera'
BESIDE_TABLETOP = {
    'device_sim_node': {'camera/color/image_raw': f'{DEVICE_CAMERA}/color/image_raw',
                        'camera/depth/image_raw': f'{DEVICE_CAMERA}/depth/image_raw',
                        'camera/color/camera_info': f'{DEVICE_CAMERA}/color/camera_info',
                        '/clock': 'device/clock', topics.RESET_WORLD: topics.DEVICE_RESET},
    'display_node': {'camera/color/image_raw': f'{DEVICE_CAMERA}/color/image_raw',
                     '/clock': 'device/clock'},
    # an action's name is remapped through its services and topics (rcl does not apply a
    # remapping of the action name itself to them)
    'sim_node': {f'tli/robot/execute_actions/_action/{part}':
                 f'tli/tabletop/execute_actions/_action/{part}'
                 for part in ('send_goal', 'cancel_goal', 'get_result', 'feedback', 'status')},
}


def node_remaps(config: GraphConfig) -> dict[str, dict[str, str]]:
    """Name remappings per node (ROS `-r from:=to`) the configuration needs."""
    return BESIDE_TABLETOP if config.device else {}


def remap_args(remaps: Mapping[str, str]) -> list[str]:
    args = []
    for source, target in remaps.items():
        args += ['-r', f'{source}:={target}']
    return args


def is_device_scenario(name: str) -> bool:
    """True when `name` is a device scenario (a name in share/tli_sim/devices or a file with a
    top-level 'device' section)."""
    from tli_sim.device import available_devices

    path = pathlib.Path(name)
    if path.suffix in ('.yaml', '.yml') and path.is_file():
        data = yaml.safe_load(path.read_text())
        return isinstance(data, dict) and 'device' in data
    return name in available_devices()


def device_parameters(config: GraphConfig) -> dict[str, dict[str, Any]]:
    """Parameters of the device graph: memory, learning, thinking, display reader, device sim."""
    from tli_common.routines import routine_spec
    from tli_sim.device import load_device_scenario
    from tli_thinking.thinking_node import STRATEGIES

    scenario = load_device_scenario(config.scenario)
    sim_time = {'use_sim_time': config.use_sim_time}
    routine_strategy = config.routine_strategy or config.strategy
    thinking = {
        'strategy': config.strategy if config.strategy in STRATEGIES else 'fixed',
        'routine_strategy': routine_strategy,
        'initial_routine': json.dumps(routine_spec(scenario.robot.initial_routine)),
        'seed': int(config.seed),
        **sim_time,
    }
    thinking.update(dict(config.thinking_overrides or {}))
    params = {
        'device_sim_node': {'device': str(scenario.path), 'seed': int(config.seed)},
        'display_node': dict(sim_time),
        'memory_node': dict(sim_time),
        'learning_node': {'seed': int(config.seed), **sim_time},
        'thinking_node': thinking,
    }
    return _with_params(_with_state(_with_recorder(params, config), config), config)


def _with_recorder(params: dict[str, dict[str, Any]], config: GraphConfig):
    if config.bag:
        params['recorder_node'] = {'output': config.bag, 'record_sensors': config.record_sensors}
    if config.live_port >= 0:
        params['live_view'] = {'port': int(config.live_port)}
    return params


def _with_state(params: dict[str, dict[str, Any]], config: GraphConfig):
    """Durable K_t (memory's journal) and Phi_t + O_t (thinking's state file) in state_dir."""
    if config.state_dir:
        state = pathlib.Path(config.state_dir).resolve()
        params['memory_node']['store'] = str(state / 'memory.sqlite')
        params['thinking_node']['state_file'] = str(state / 'thinking.json')
    return params


def _with_params(params: dict[str, dict[str, Any]], config: GraphConfig):
    """The run's own parameters (GraphConfig.params) over the derived ones; a node the graph
    does not run is an error, not a parameter nobody reads."""
    for node, values in (config.params or {}).items():
        if node not in params:
            raise ValueError(f'no node {node!r} in this graph; it runs {sorted(params)}')
        params[node].update(dict(values))
    return params


def node_parameters(config: GraphConfig) -> dict[str, dict[str, Any]]:
    """Parameters of every node, derived from the scenario file and the run configuration."""
    from tli_sim.scenario import load_scenario

    if is_device_scenario(config.scenario):
        return device_parameters(config)

    scenario = load_scenario(config.scenario)
    perception = scenario.perception
    protocol = scenario.protocol
    sim_time = {'use_sim_time': config.use_sim_time}
    thinking = {
        'strategy': config.strategy,
        'initial_features': list(perception.initial_features),
        'seed': int(config.seed),
        'evidence_batch': int(protocol.evidence_batch),
        **sim_time,
    }
    if config.device:   # the routine side of the device world joins the tabletop graph
        device = device_parameters(dataclasses.replace(config, scenario=config.device,
                                                       device='', bag='', state_dir=''))
        thinking.update({k: v for k, v in device['thinking_node'].items()
                         if k in ('initial_routine', 'routine_strategy')})
    thinking.update(dict(config.thinking_overrides or {}))
    params = {
        'sim_node': {'scenario': str(scenario.path), 'seed': int(config.seed)},
        # the simulator publishes reliably and announces each episode: no frame set lost
        'perception_node': {'features': list(perception.offered_features),
                            'sensor_qos': 'reliable', 'episode_source': 'topic', **sim_time},
        'memory_node': dict(sim_time),
        # Keep every model of a run: the demo compares the first model with the last.
        'learning_node': {'seed': int(config.seed), 'max_models': 500, **sim_time},
        'thinking_node': thinking,
    }
    if config.recognition:
        params['recognition_node'] = dict(sim_time)
    params['learning_node'].update(dict(config.learning_overrides or {}))
    if config.device:
        params['device_sim_node'] = device['device_sim_node']
        params['display_node'] = {**device['display_node'], 'use_sim_time': False}
    return _with_params(_with_state(_with_recorder(params, config), config), config)


def only_nodes(params: Mapping[str, Mapping[str, Any]], only: str) -> dict[str, dict[str, Any]]:
    """The parameters of the nodes named in `only` (comma-separated), as the whole graph gives
    them: one host's share of a graph split across hosts. A name the graph does not run is an
    error that lists the ones it does (the recorder runs with --bag, the live view with --live).
    """
    names = [n.strip() for n in only.split(',') if n.strip()]
    if not names:
        raise ValueError('--only names no node')
    unknown = [n for n in names if n not in params]
    if unknown:
        hints = {'recorder_node': ' (it records with --bag)',
                 'live_view': ' (it serves with --live)'}
        raise ValueError(f'this graph runs no {", ".join(unknown)}'
                         + ''.join(hints.get(n, '') for n in unknown)
                         + f'; it runs {", ".join(sorted(params))}')
    return {n: dict(params[n]) for n in params if n in names}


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
