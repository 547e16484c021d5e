"""The environment the scripts and console commands give a node: the user's discovery range and
domain when set (a graph across hosts), LOCALHOST and domain 42 only as defaults."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
WRAPPERS = sorted((ROOT / '.venv' / 'bin').glob('tli_*'))


def _clean_env(**values) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID')}
    env.update(values)
    return env


def _after_env_sh(env: dict) -> list[str]:
    out = subprocess.run(
        ['bash', '-c', f'source {ROOT}/scripts/env.sh; echo "$ROS_AUTOMATIC_DISCOVERY_RANGE '
                       '$ROS_DOMAIN_ID"'], env=env, capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_env_sh_defaults_to_this_host():
    assert _after_env_sh(_clean_env()) == ['LOCALHOST', '42']


def test_env_sh_keeps_the_users_range_and_domain():
    assert _after_env_sh(_clean_env(ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
                                    ROS_DOMAIN_ID='7')) == ['SUBNET', '7']


@pytest.mark.skipif(not WRAPPERS, reason='no console commands in .venv/bin (make setup)')
@pytest.mark.parametrize('wrapper', WRAPPERS, ids=lambda p: p.name)
def test_console_commands_keep_the_users_range(wrapper, tmp_path):
    """Each generated command as written, its executable swapped for printenv."""
    text = wrapper.read_text()
    assert text.count('exec ') == 1, text
    probe = tmp_path / wrapper.name
    probe.write_text(text[:text.index('exec ')]
                     + 'exec printenv ROS_AUTOMATIC_DISCOVERY_RANGE ROS_DOMAIN_ID\n')
    for given, expected in (({}, ['LOCALHOST', '42']),
                            ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                              'ROS_DOMAIN_ID': '9'}, ['SUBNET', '9'])):
        out = subprocess.run(['bash', str(probe)], env=_clean_env(**given),
                             capture_output=True, text=True, check=True)
        assert out.stdout.split() == expected, (wrapper.name, given, out.stderr)
