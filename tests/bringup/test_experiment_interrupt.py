"""`tli_experiment` with a worker pool stops on Ctrl-C within 10 s, leaves no worker behind,
and the same command resumes with the rounds that were complete (real processes)."""

import json
import os
import pathlib
import signal
import subprocess
import time

from tli_bringup.graph import executable


def _children(pid: int) -> set[int]:
    found = subprocess.run(['pgrep', '-P', str(pid)], capture_output=True, text=True)
    return {int(p) for p in found.stdout.split()}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return pathlib.Path(f'/proc/{pid}').exists() and \
        'Z' not in pathlib.Path(f'/proc/{pid}/stat').read_text().split()[2]


def _interruptible() -> None:
    """SIGINT as a terminal's foreground job has it: a test suite started in the background
    of a non-interactive shell ignores it, and its children would inherit that."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_stops_the_pool_and_the_next_run_resumes(tmp_path):
    command = [str(executable('tli_bringup', 'tli_experiment')), 'routine_adaptation',
               '--rounds', '4', '--methods', 'fixed', '--jobs', '2', '--no-bags',
               '--output', str(tmp_path)]
    rounds = tmp_path / 'routine_adaptation' / 'rounds' / 'fixed'
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True, preexec_fn=_interruptible)
    try:
        deadline = time.monotonic() + 240.0
        while not list(rounds.glob('round_*.json')):
            assert proc.poll() is None, proc.communicate()[0]
            assert time.monotonic() < deadline, 'no round finished'
            time.sleep(0.2)
        workers = set()
        for pid in _children(proc.pid):     # the pool's workers (and its resource tracker)
            workers |= {pid} | _children(pid)
        assert len(workers) >= 2
        started = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)    # what a terminal's Ctrl-C does
        out, _ = proc.communicate(timeout=30)
        stopped = time.monotonic() - started
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert stopped < 10.0, stopped
    assert proc.returncode == 130, out
    assert 'the same command resumes' in out
    time.sleep(0.5)
    assert not [p for p in workers if _alive(p)], 'workers left running'
    done = sorted(p.name for p in rounds.glob('round_*.json'))
    assert 1 <= len(done) < 4
    assert all(json.loads((rounds / n).read_text())['complete'] for n in done)
    kept = {n: (rounds / n).read_text() for n in done}

    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stdout + again.stderr
    assert sorted(p.name for p in rounds.glob('round_*.json')) == [
        f'round_{i:02d}.json' for i in range(4)]
    assert all((rounds / n).read_text() == text for n, text in kept.items())   # not redone
    assert 'done earlier' in again.stderr


def test_workers_end_when_the_runner_is_killed(tmp_path):
    """kill -9 of `tli_experiment` (no chance to stop its pool): the workers notice within
    seconds and end, instead of going on in the ROS domains the next run takes."""
    command = [str(executable('tli_bringup', 'tli_experiment')), 'routine_adaptation',
               '--rounds', '4', '--methods', 'fixed', '--jobs', '2', '--no-bags',
               '--output', str(tmp_path)]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    workers = set()
    try:
        deadline = time.monotonic() + 120.0
        while len(workers) < 2:
            assert proc.poll() is None and time.monotonic() < deadline
            workers = {p for p in _children(proc.pid)
                       if 'spawn_main' in pathlib.Path(f'/proc/{p}/cmdline').read_text()}
            time.sleep(0.2)
        time.sleep(3.0)                        # the workers are in their rounds
        proc.kill()
        proc.wait(10)
        deadline = time.monotonic() + 10.0
        while [p for p in workers if _alive(p)] and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not [p for p in workers if _alive(p)], 'workers left running'
    finally:
        for p in workers:
            if _alive(p):
                os.kill(p, signal.SIGKILL)
