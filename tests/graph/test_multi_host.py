"""The graph split across two hosts (network namespaces joined by lossy_link.py), as
docs/multi-host.md runs it: memory, learning, recognition and the recorder on host a
(`tli_graph --only`), the simulator, perception and thinking on host b with the demo attached
(`tli_demo --attach`). It must learn what the same demo learns on one host and record the same
bag, also over a lossy link with the multi-host Fast DDS profile.
"""

from __future__ import annotations

import fcntl
import json
import os
import pathlib
import re
import subprocess
import threading
import time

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


@pytest.fixture(scope='session')
def one_host(tmp_path_factory):
    """The demo of each scenario on one host (every node started by the demo), run once per
    test session: the pytest-xdist workers share it through a locked file."""
    base = tmp_path_factory.getbasetemp()
    # pytest-xdist: each worker's base is in the session's own folder
    shared = (base.parent if 'PYTEST_XDIST_WORKER' in os.environ else base) / 'tli_one_host'
    shared.mkdir(exist_ok=True)

    def run(scenario: str) -> tuple[list[str], dict[str, int]]:
        result = shared / f'{scenario}.json'
        with open(shared / f'{scenario}.lock', 'w') as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)     # one worker runs it, the others wait
            if not result.exists():
                out = shared / scenario
                done = subprocess.run(
                    [str(executable('tli_bringup', 'tli_demo')), *_demo_args(scenario, out),
                     '--state', '', '--no-thinking'],
                    capture_output=True, text=True, timeout=240)
                assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
                bag = next(out.glob(f'bag_{scenario}_*'))
                result.write_text(json.dumps([_result(out / 'report.md'), _counts(bag)]))
        lines, counts = json.loads(result.read_text())
        return lines, counts
    return run


def _split(tmp_path: pathlib.Path, scenario: str, loss: float = 0.0, delay: float = 0.0,
           profile: bool = False,
           cut: tuple[float, float] | None = None) -> tuple[list[str], dict[str, int], str]:
    """The split demo; `cut` (after, length): the link is cut `after` s into thinking's
    adaptation (its first feedback), for `length` s. (The driver's own calls wait 60 s: a cut
    of 60 s during the training episodes tests the driver, not thinking.)"""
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
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(demo.stdout), daemon=True)
        reader.start()
        if cut is not None:
            deadline = time.monotonic() + 120.0
            while not any('thinking:' in line for line in lines) and \
                    demo.poll() is None and time.monotonic() < deadline:
                time.sleep(0.1)
            time.sleep(cut[0])
            hosts.cut()
            time.sleep(cut[1])
            hosts.restore()
        try:
            demo.wait(timeout=300)
        except subprocess.TimeoutExpired:
            demo.kill()
            demo.wait()
        reader.join(10)
        output = ''.join(lines)
        assert demo.returncode == 0, output[-4000:]
        assert 'attaching to a running graph (starting no node); waiting for' in output
    # the graphs stopped (the recorder closed the bag) when the hosts were closed
    recorder = (tmp_path / 'logs_a' / 'recorder_node.log').read_text()
    return _result(tmp_path / 'demo' / 'report.md'), _counts(bag), recorder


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


def test_split_across_two_hosts_as_one_host_also_through_a_60_s_cut(tmp_path, one_host):
    """Fast DDS's defaults, no loss, but the link cut for 60 s while thinking adapts (longer
    than Fast DDS's 20 s lease, and than the 30 s a call used to wait): the split graph learns
    and records what one host does; thinking asks again until its peers are back, and the
    events published meanwhile reach memory and the bag afterwards."""
    expected, counts = one_host('feature_adaptation')
    result, split_counts, recorder = _split(tmp_path, 'feature_adaptation', cut=(1.0, 60.0))
    assert result == expected
    assert split_counts == counts, recorder[-2000:]
    thinking = (tmp_path / 'logs_b' / 'thinking_node.log').read_text()
    assert 'has not answered for' in thinking and 'the link to its host is down' in thinking
