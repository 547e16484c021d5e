"""What a run of the TLI node graph is: its nodes, their parameters and remappings, derived
from a scenario file and a run configuration (`GraphConfig`).

Like a launch file reading a config, this reads the scenario only to configure the world and
perception; the nodes themselves never read it (thinking gets X_0 and the protocol sizes as
parameters). Starting the nodes is `tli_bringup.graph`.
"""

from __future__ import annotations

from collections.abc import Mapping
import dataclasses
from dataclasses import dataclass
import json
import pathlib
from typing import Any

import yaml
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
