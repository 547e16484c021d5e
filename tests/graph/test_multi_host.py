"""The graph split across two hosts (network namespaces joined by lossy_link.py), as
docs/multi-host.md runs it: memory, learning, recognition and the recorder on host a
(`tli_graph --only`), the simulator, perception and thinking on host b with the demo attached
(`tli_demo --attach`). It must learn what the same demo learns on one host and record the same
bag, also over a lossy link with the multi-host Fast DDS profile.
"""

from __future__ import annotations

import os
import pathlib
import re
import subprocess

import pytest

from netns import skip_unless_netns, TwoHosts
from tli_bringup.demo import bag_summary
from tli_bringup.graph import executable

from ament_index_python.packages import get_package_share_directory

HOST_A = 'memory_node,learning_node,recognition_node,recorder_node'
HOST_B = 'sim_node,perception_node,thinking_node'
SEED = 7
# Topics whose count depends on timing by design: the live recognition stream counts an
# observation that arrives before O_t names a model as unrecognised, and publishes nothing.
TIMING_TOPICS = {'/tli/recognition'}


def _profile() -> str:
    return str(pathlib.Path(get_package_share_directory('tli_bringup')) / 'dds'
               / 'fastdds_multi_host.xml')


def _result(report: pathlib.Path) -> list[str]:
    """The learned result in a demo report: features, outputs, accuracy, adaptation (without
    its duration), model, and what the test episodes were called."""
    lines = []
    for line in report.read_text().splitlines():
        if line.startswith(('- active features', '- outputs', '- accuracy', '- model', '| ',
                            '- ACCEPTED')):
            lines.append(line)
        elif line.startswith('- adaptation'):
            lines.append(re.sub(r', [0-9.]+ s$', '', line))
    assert any(line.startswith('- accuracy') for line in lines), report.read_text()
    return lines


def _counts(bag: pathlib.Path) -> dict[str, int]:
    return {t: n for t, n in bag_summary(bag).items() if t not in TIMING_TOPICS}


def _demo_args(scenario: str, out: pathlib.Path) -> list[str]:
    return ['--scenario', scenario, '--seed', str(SEED), '--output', str(out)]


@pytest.fixture(scope='module')
def one_host(tmp_path_factory):
    """The demo of each scenario on one host (every node started by the demo), run once."""
    results = {}

    def run(scenario: str) -> tuple[list[str], dict[str, int]]:
        if scenario not in results:
            out = tmp_path_factory.mktemp(f'one_host_{scenario}')
            done = subprocess.run(
                [str(executable('tli_bringup', 'tli_demo')), *_demo_args(scenario, out),
                 '--state', '', '--no-thinking'],
                capture_output=True, text=True, timeout=240)
            assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
            bag = next(out.glob(f'bag_{scenario}_*'))
            results[scenario] = (_result(out / 'report.md'), _counts(bag))
        return results[scenario]
    return run


def _split(tmp_path: pathlib.Path, scenario: str, loss: float = 0.0, delay: float = 0.0,
           profile: bool = False) -> tuple[list[str], dict[str, int], str]:
    skip_unless_netns()
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    if profile:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = _profile()
    bag = tmp_path / 'bag'
    graph = str(executable('tli_bringup', 'tli_graph'))
    with TwoHosts(loss=loss, delay=delay, seed=3, max_seconds=400) as hosts:
        common = [graph, '--scenario', scenario, '--seed', str(SEED)]
        hosts.popen('a', [*common, '--only', HOST_A, '--bag', str(bag),
                          '--log-dir', str(tmp_path / 'logs_a')],
                    env={**env, 'ROS_STATIC_PEERS': hosts.address['b']})
        hosts.popen('b', [*common, '--only', HOST_B, '--log-dir', str(tmp_path / 'logs_b')],
                    env={**env, 'ROS_STATIC_PEERS': hosts.address['a']})
        demo = hosts.popen(
            'b', [str(executable('tli_bringup', 'tli_demo')), '--attach',
                  *_demo_args(scenario, tmp_path / 'demo'), '--graph-timeout', '120'],
            env={**env, 'ROS_STATIC_PEERS': hosts.address['a']},
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            output, _ = demo.communicate(timeout=300)
        except subprocess.TimeoutExpired:
            demo.kill()
            output = demo.communicate()[0]
        assert demo.returncode == 0, output[-4000:]
        assert 'attaching to a running graph (starting no node); waiting for' in output
    # the graphs stopped (the recorder closed the bag) when the hosts were closed
    recorder = (tmp_path / 'logs_a' / 'recorder_node.log').read_text()
    return _result(tmp_path / 'demo' / 'report.md'), _counts(bag), recorder


def test_split_across_two_hosts_learns_and_records_what_one_host_does(tmp_path, one_host):
    expected, counts = one_host('feature_adaptation')
    result, split_counts, _ = _split(tmp_path, 'feature_adaptation')
    assert result == expected
    assert split_counts == counts


def test_split_graph_at_30_percent_packet_loss(tmp_path, one_host):
    """Without the profile a Recall answer (one datagram of about 18 IP fragments) almost
    never arrives whole at this loss; with it DDS repeats only the lost fragments."""
    expected, counts = one_host('feature_adaptation')
    result, split_counts, recorder = _split(tmp_path, 'feature_adaptation', loss=0.3,
                                            profile=True)
    assert result == expected
    assert split_counts == counts, recorder[-2000:]
    assert 'lost before the recorder' not in recorder


def test_open_world_split_at_5_percent_loss_and_20_ms_delay(tmp_path, one_host):
    expected, counts = one_host('output_adaptation')
    result, split_counts, recorder = _split(tmp_path, 'output_adaptation', loss=0.05,
                                            delay=0.02, profile=True)
    assert result == expected
    assert split_counts == counts, recorder[-2000:]
