"""`tli_experiment --ray` on a two-node Ray cluster on this machine (loopback only, token
authentication on): the same round files as `--jobs 2`, a worker node killed mid-round,
Ctrl-C and resume, a worker with other code refused, bad addresses and requests."""

import fcntl
import os
import pathlib
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import pytest

from tli_bringup.experiments.domains import block, lock_folder
from tli_bringup.graph import executable

ROOT = pathlib.Path(__file__).resolve().parents[2]
DOMAINS = 9          # the test's domain block: ROS_DOMAIN_ID + 1 .. + 9 (conftest gives 10)
# the shortest rounds (4-6 s): experiment 3's random and rl baselines, experiment 1's fixed
# and random ones
ROUTINE = ['routine_adaptation', '--rounds', '1', '--methods', 'random,rl']
FEATURE = ['feature_adaptation', '--rounds', '1', '--methods', 'fixed,random']


class TwoNodes:
    """A head and a worker node of one CPU each, every server on 127.0.0.1."""

    def __init__(self) -> None:
        self.folder = pathlib.Path(tempfile.mkdtemp(prefix='tli_ray_'))
        token = self.folder / 'token'
        token.write_text(secrets.token_hex(32))
        token.chmod(0o600)
        # Ray's own files in the test's folder (the cluster's address file goes to
        # $RAY_TMPDIR/ray, which must exist); everything on loopback, set before ray is
        # imported; the token the nodes and every driver share
        (self.folder / 'ray').mkdir()
        self.environment = {'RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER': '0',
                            'RAY_USAGE_STATS_ENABLED': '0', 'RAY_TMPDIR': str(self.folder),
                            'RAY_AUTH_TOKEN_PATH': str(token)}
        self.saved = {k: os.environ.get(k) for k in self.environment}
        os.environ.update(self.environment)
        from ray.cluster_utils import Cluster

        self.cluster = Cluster(initialize_head=True, head_node_args=dict(
            num_cpus=1, node_ip_address='127.0.0.1', include_dashboard=False,
            temp_dir=str(self.folder / 'ray')))
        self.worker = self.add()

    def add(self):
        node = self.cluster.add_node(num_cpus=1, node_ip_address='127.0.0.1')
        self.cluster.wait_for_nodes()
        return node

    @property
    def address(self) -> str:
        return self.cluster.address

    def close(self) -> None:
        self.cluster.shutdown()
        shutil.rmtree(self.folder, ignore_errors=True)
        for key, value in self.saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@pytest.fixture(scope='module')
def nodes():
    cluster = TwoNodes()
    try:
        yield cluster
    finally:
        cluster.close()


def _command(args, output, ray=None):
    tail = ['--ray', ray, '--ray-domains', str(DOMAINS)] if ray is not None else ['--jobs', '2']
    return [str(executable('tli_bringup', 'tli_experiment')), *args, '--output', str(output),
            *tail]


def _run(args, output, ray=None, timeout=300):
    done = subprocess.run(_command(args, output, ray), capture_output=True, text=True,
                          timeout=timeout)
    return done.returncode, done.stdout + done.stderr


def _same(first, second, rounds: int = 2) -> None:
    """`scripts/compare_rounds.py` finds `rounds` rounds in both, every one the same."""
    done = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'compare_rounds.py'),
                           str(first), str(second)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f'{rounds} of {rounds} rounds the same' in done.stdout, done.stdout


def _held() -> list[int]:
    """The test block's domains some round on this machine holds now."""
    held = []
    for domain in block(int(os.environ['ROS_DOMAIN_ID']), DOMAINS):
        path = lock_folder() / f'domain_{domain:03d}.lock'
        if not path.exists():
            continue
        with open(path, 'a') as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                fcntl.flock(f, fcntl.LOCK_UN)
            except BlockingIOError:
                held.append(domain)
    return held


def _until(check, timeout, what):
    deadline = time.monotonic() + timeout
    while not check():
        assert time.monotonic() < deadline, what
        time.sleep(0.1)


@pytest.fixture(scope='module')
def reference(tmp_path_factory):
    """The same rounds with a `--jobs 2` pool."""
    out = tmp_path_factory.mktemp('jobs')
    for args in (ROUTINE, FEATURE):
        code, text = _run(args, out)
        assert code == 0, text
    return out


def test_the_clusters_servers_listen_on_the_loopback_address_only(nodes):
    listening = subprocess.run(['ss', '-ltnpH'], capture_output=True, text=True).stdout
    servers = [line.split()[3] for line in listening.splitlines()
               if '"raylet"' in line or '"gcs_server"' in line]
    assert len(servers) >= 3, listening                 # the GCS and two raylets
    assert all(a.startswith(('127.0.0.1:', '[::ffff:127.0.0.1]:')) for a in servers), servers


def test_rounds_on_two_nodes_equal_those_of_a_pool(nodes, reference, tmp_path):
    code, text = _run(ROUTINE, tmp_path, nodes.address)
    assert code == 0, text
    code, text2 = _run(FEATURE + ['--no-bags'], tmp_path, nodes.address)
    assert code == 0, text2
    for name in ('routine_adaptation', 'feature_adaptation'):
        _same(reference / name, tmp_path / name)
    # both nodes ran rounds, each said at the end; the bags came back through Ray
    assert text.count('routine_adaptation: node ') == 2, text
    bags = sorted(p.relative_to(tmp_path) for p in
                  (tmp_path / 'routine_adaptation' / 'bags').glob('*/round_*'))
    assert [str(p) for p in bags] == [f'routine_adaptation/bags/{m}/round_00'
                                      for m in ('random', 'rl')]
    for bag in bags:
        assert list((tmp_path / bag).glob('*.mcap')), bag
    assert (tmp_path / 'routine_adaptation' / 'results.md').is_file()
    # a pool run on the same output resumes: every round is done already, none runs again
    written = {p: p.stat().st_mtime_ns for p in tmp_path.glob('*/rounds/*/*.json')}
    code, text = _run(FEATURE + ['--no-bags'], tmp_path)
    assert code == 0 and '(done earlier)' in text, text
    assert {p: p.stat().st_mtime_ns for p in tmp_path.glob('*/rounds/*/*.json')} == written


def test_a_worker_node_killed_mid_round_runs_the_round_again_elsewhere(nodes, reference,
                                                                        tmp_path):
    proc = subprocess.Popen(_command(ROUTINE + ['--no-bags'], tmp_path, nodes.address),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        _until(lambda: len(_held()) == 2, 120, 'two rounds never ran at once')
        nodes.cluster.remove_node(nodes.worker, allow_graceful=False)    # SIGKILL its raylet
        out, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
        nodes.worker = nodes.add()
    assert proc.returncode == 0, out
    rounds = sorted(p.name for p in (tmp_path / 'routine_adaptation' / 'rounds').glob('*/*'))
    assert rounds == ['round_00.json', 'round_00.json']
    _same(reference / 'routine_adaptation', tmp_path / 'routine_adaptation')


def _interruptible() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_cancels_every_task_and_the_same_command_resumes(nodes, reference, tmp_path):
    command = _command(ROUTINE + ['--no-bags'], tmp_path, nodes.address)
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True, preexec_fn=_interruptible)
    try:
        _until(lambda: len(_held()) == 2, 120, 'two rounds never ran at once')
        started = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        stopped = time.monotonic() - started
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, out
    assert stopped < 10.0, stopped
    assert 'the same command resumes' in out
    # the cancelled tasks' workers are gone: their rounds hold no domain any more
    _until(lambda: not _held(), 15, f'rounds still hold domains {_held()}')
    code, text = _run(ROUTINE + ['--no-bags'], tmp_path, nodes.address)
    assert code == 0, text
    _same(reference / 'routine_adaptation', tmp_path / 'routine_adaptation')


def test_a_worker_with_other_code_refuses_the_round_and_says_what_to_do(nodes):
    import ray

    from tli_bringup.experiments.cluster import fingerprint, run_on_worker, WorkspaceMismatch
    from tli_bringup.experiments.protocol import RoundTask

    driver = {**fingerprint(), 'code': '0' * 16}
    ray.init(address=nodes.address, log_to_driver=False)
    try:
        task = ray.remote(run_on_worker).options(num_cpus=1, max_retries=0)
        with pytest.raises(ray.exceptions.RayTaskError) as caught:
            ray.get(task.remote(RoundTask('routine_adaptation', 'washing_machine'), 'fixed', 0,
                                driver, block(int(os.environ['ROS_DOMAIN_ID']), DOMAINS),
                                0, False), timeout=120)
    finally:
        ray.shutdown()
    assert isinstance(caught.value.cause, WorkspaceMismatch)
    text = str(caught.value.cause)
    assert 'runs other code than the driver' in text
    assert 'make setup build' in text and 'ray start' in text


def test_a_round_that_raises_is_reported_with_where_and_the_others_go_on(nodes, tmp_path):
    world = tmp_path / 'no_such_world.yaml'
    code, text = _run(['routine_adaptation', '--rounds', '2', '--methods', 'random',
                       '--scenario', str(world), '--no-bags'], tmp_path, nodes.address)
    assert code == 1, text
    for index, seed in ((0, 1000), (1, 1001)):
        assert f'random round {index} (seed {seed}) on node ' in text, text
    assert str(world) in text and 'the same command runs the failed ones again' in text


def test_bad_requests_are_refused_before_any_round(nodes, tmp_path):
    code, text = _run(ROUTINE, tmp_path, '127.0.0.1:1', timeout=60)
    assert code == 2 and "no Ray cluster at '127.0.0.1:1'" in text, text
    code, text = _run(ROUTINE, tmp_path, 'ray://127.0.0.1:1', timeout=60)
    assert code == 2 and ('Ray Client' in text or 'no Ray cluster' in text), text
    code, text = _run(ROUTINE + ['--ray-cpus', '3'], tmp_path, nodes.address, timeout=120)
    assert code == 2 and 'has 2 CPU(s); a round asks for 3' in text, text
    command = _command(ROUTINE, tmp_path, nodes.address) + ['--jobs', '2']
    done = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and 'exclude each other' in done.stderr
    assert not (tmp_path / 'routine_adaptation' / 'rounds').exists()
