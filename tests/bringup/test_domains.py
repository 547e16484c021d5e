"""ROS domains shared out among the rounds of one machine by lock files (no ROS)."""

import os
import signal
import subprocess
import sys
import time

import pytest

from tli_bringup.experiments.domains import block, domain_lease, NoFreeDomain


def test_a_block_is_the_domains_above_the_base_wrapping_below_the_limit():
    assert block(40, 3) == [41, 42, 43]
    assert block(228, 3) == [229, 0, 1]
    with pytest.raises(ValueError):
        block(40, 0)


def test_holders_get_distinct_domains_and_a_full_block_waits_then_says_so(tmp_path):
    domains = [201, 202]
    with domain_lease(domains, folder=tmp_path) as first, \
            domain_lease(domains, folder=tmp_path) as second:
        assert {first, second} == {201, 202}
        started = time.monotonic()
        with pytest.raises(NoFreeDomain, match='201..202'):
            with domain_lease(domains, wait=0.5, folder=tmp_path):
                pass
        assert 0.5 <= time.monotonic() - started < 5.0
    with domain_lease(domains, wait=0.0, folder=tmp_path) as again:
        assert again == 201                          # free again once released


def test_a_holder_that_is_killed_leaves_its_domain_free(tmp_path):
    code = ('import sys, time\n'
            'from tli_bringup.experiments.domains import domain_lease\n'
            f'with domain_lease([211], folder={str(tmp_path)!r}) as d:\n'
            '    print(d, flush=True)\n'
            '    time.sleep(60)\n')
    holder = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == '211'
        with pytest.raises(NoFreeDomain):
            with domain_lease([211], wait=0.3, folder=tmp_path):
                pass
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait(10)
        with domain_lease([211], wait=5.0, folder=tmp_path) as domain:
            assert domain == 211
    finally:
        if holder.poll() is None:
            holder.kill()
            holder.wait()


def test_a_round_error_keeps_what_where_and_the_log_tail_through_pickling():
    import pickle

    from tli_bringup.experiments.cluster import RoundError

    error = RoundError('rl', 3, 1003, 'abcdef0123456789', 'host-b', 'ValueError: bad',
                       'line 1\nline 2')
    again = pickle.loads(pickle.dumps(error))
    assert str(again) == str(error)
    assert 'rl round 3 (seed 1003) on node abcdef012345 (host-b): ValueError: bad' in str(error)
    assert str(error).endswith('line 1\nline 2')


def test_what_a_round_writes_to_its_file_descriptors_is_kept_and_passed_on(capfd):
    from tli_bringup.experiments.cluster import _Captured

    captured = _Captured()
    with captured:
        os.write(1, b'on stdout\n')
        os.write(2, b'on stderr\n')
    assert captured.text == 'on stdout\non stderr\n'
    assert captured.tail(1) == 'on stderr'
    assert capfd.readouterr().err == 'on stdout\non stderr\n'     # passed on afterwards


def test_the_work_folders_of_rounds_whose_worker_is_gone_are_removed(tmp_path):
    from tli_bringup.experiments.cluster import sweep_work_folders, WORK_PREFIX

    gone = subprocess.Popen([sys.executable, '-c', 'pass'])
    gone.wait()
    dead = tmp_path / f'{WORK_PREFIX}{gone.pid}_abc'
    alive = tmp_path / f'{WORK_PREFIX}{os.getpid()}_def'
    other = tmp_path / 'tli_ray_round_x'
    for path in (dead, alive, other):
        (path / 'bags').mkdir(parents=True)
    assert sweep_work_folders(tmp_path) == [dead]
    assert not dead.exists() and alive.exists() and other.exists()
