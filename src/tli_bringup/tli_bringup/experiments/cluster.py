"""Rounds as Ray tasks (`tli_experiment --ray`): a local Ray instance or a cluster's machines.

Every missing round is one task. A task runs where Ray places it, after three checks of its
own: that its machine runs the driver's code (`fingerprint`, else `WorkspaceMismatch`); that
it holds a ROS domain no other round on that machine holds (`domains.domain_lease`, in the
block the driver was given); and that discovery stays on the local host. What it makes comes
back through Ray: the round's result, and its bag's files unless they are larger than the
limit or the run leaves bags on the workers (then the result says where they are). The
driver writes them as a `--jobs` run does, so the output folder is the same and resumes the
same. A task on a node that dies runs again on another one (Ray's retries of system
failures); a round that raises is reported with its method, seed, node and log tail.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
import contextlib
import dataclasses
from dataclasses import dataclass, field
import functools
import hashlib
import importlib
import importlib.util
import os
import pathlib
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from typing import Any

from tli_bringup.experiments.domains import block, domain_lease
from tli_bringup.experiments.protocol import round_bag, RoundTask

# what the fingerprint covers: the code a round runs, and the interfaces and files it reads
PACKAGES = ('tli_bringup', 'tli_common', 'tli_learning', 'tli_memory', 'tli_perception',
            'tli_sim', 'tli_thinking')
INTERFACES = 'tli_msgs'
# parts of an installed share folder that name the machine's paths, not the project's content
MACHINE_PARTS = {'hook', 'cmake', 'environment'}
LOG_TAIL_LINES = 30
RETRIES = 3           # reruns of a task whose worker or node died


class WorkspaceMismatch(RuntimeError):
    """A worker's code differs from the driver's."""


class RoundError(RuntimeError):
    """A round raised on a worker: what, where, and the end of its log."""

    def __init__(self, method: str, index: int, seed: int | None, node: str, host: str,
                 error: str, tail: str) -> None:
        self.method, self.index, self.seed = method, index, seed
        self.node, self.host, self.error, self.tail = node, host, error, tail
        super().__init__(f'{method} round {index} (seed {seed}) on node {node[:12]} ({host}): '
                         f'{error}' + (f'\n--- its log, last lines ---\n{tail}' if tail else ''))

    def __reduce__(self):
        return (RoundError, (self.method, self.index, self.seed, self.node, self.host,
                             self.error, self.tail))


@dataclass(frozen=True)
class RayOptions:
    """How `tli_experiment --ray` runs its rounds."""
    address: str = ''            # '' a local Ray instance; 'auto', HOST:PORT, ray://HOST:PORT
    cpus: float = 1.0            # CPUs a round's task asks for
    max_bag_mb: float = 512.0    # a round's bag larger than this stays on its worker
    keep_bags: bool = False      # every bag stays on its worker
    domains: int = 16            # the block of ROS domains above ROS_DOMAIN_ID rounds take


@dataclass
class NodeStats:
    host: str = ''
    rounds: int = 0
    seconds: float = 0.0


@dataclass
class RayReport:
    """What a Ray run did per node, where bags stayed, and what Ray cost beside the rounds."""
    nodes: dict[str, NodeStats] = field(default_factory=dict)
    bags_left: list[str] = field(default_factory=list)
    worker_s: list[float] = field(default_factory=list)   # per round: task time - round time
    back_s: list[float] = field(default_factory=list)     # per round: task end -> driver

    def lines(self) -> list[str]:
        out = [f'node {node[:12]} ({s.host}): {s.rounds} round(s), mean '
               f'{s.seconds / s.rounds:.1f} s' for node, s in sorted(self.nodes.items())
               if s.rounds]
        if self.worker_s:
            out.append(f'Ray: per round {_mean(self.worker_s):.3f} s on the worker beside the '
                       f'round itself, {_mean(self.back_s):.3f} s from its end to the driver')
        if self.bags_left:
            out.append(f'{len(self.bags_left)} bag(s) left on their workers, e.g. '
                       f'{self.bags_left[0]}')
        return out


def _mean(values: Sequence[float]) -> float:
    return sum(values) / len(values) if values else float('nan')


# --- the code a machine runs ---------------------------------------------------------------

def _python_files(root: pathlib.Path) -> list[pathlib.Path]:
    return sorted(p for p in root.rglob('*.py') if '__pycache__' not in p.parts)


def _shared_files(root: pathlib.Path) -> list[pathlib.Path]:
    """An installed share folder's files, less the ones that name the machine's paths (the
    colcon hooks and environment files, package.sh and the like; package.xml stays)."""
    out = []
    for path in sorted(p for p in root.rglob('*') if p.is_file()):
        rel = path.relative_to(root)
        if rel.parts[0] in MACHINE_PARTS or (len(rel.parts) == 1 and rel.name != 'package.xml'):
            continue
        out.append(path)
    return out


def _interface_files(root: pathlib.Path) -> list[pathlib.Path]:
    return sorted(p for part in ('msg', 'srv', 'action') for p in (root / part).glob('*')
                  if p.is_file())


@functools.cache
def fingerprint() -> dict[str, str]:
    """This process's project code: {'code': a hash of the Python packages it runs, the
    installed shared files (configuration, scenarios, launch files) and the built interfaces,
    'commit': the git commit they come from ('unknown' outside a checkout)}. Two checkouts of
    one commit in different folders give the same code hash. Taken once per process: a
    process keeps the code it imported, whatever changes on disk after."""
    from ament_index_python.packages import get_package_share_directory

    roots = []
    for name in PACKAGES:
        roots.append((f'{name}/', pathlib.Path(importlib.import_module(name).__file__).parent,
                      _python_files))
        roots.append((f'share/{name}/', pathlib.Path(get_package_share_directory(name)),
                      _shared_files))
    roots.append((f'share/{INTERFACES}/', pathlib.Path(get_package_share_directory(INTERFACES)),
                  _interface_files))
    digest = hashlib.sha256()
    for label, root, files in roots:
        for path in files(root):
            digest.update(f'{label}{path.relative_to(root)}\0'.encode())
            digest.update(path.read_bytes())
            digest.update(b'\0')
    source = pathlib.Path(importlib.import_module('tli_bringup').__file__).resolve().parent
    try:
        commit = subprocess.run(['git', '-C', str(source), 'rev-parse', 'HEAD'],
                                capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        commit = ''
    return {'code': digest.hexdigest()[:16], 'commit': commit or 'unknown'}


def check_fingerprint(expected: Mapping[str, str]) -> None:
    """WorkspaceMismatch, saying what to do, when this machine's code is not `expected`."""
    here = fingerprint()
    if here['code'] == expected['code']:
        return
    same = here['commit'] == expected['commit']
    raise WorkspaceMismatch(
        f'{socket.gethostname()} runs other code than the driver: commit {here["commit"][:12]} '
        f'(code {here["code"]}) here, {expected["commit"][:12]} (code {expected["code"]}) on '
        'the driver' + (' (the same commit: uncommitted changes, or a workspace not rebuilt)'
                        if same else '') +
        f'. On this machine check out {expected["commit"][:12]}, run `make setup build`, then '
        '`ray stop` and `ray start` again')


# --- on a worker -----------------------------------------------------------------------------

class _Captured:
    """The process's stdout and stderr into a file while a round runs (the nodes log through
    the C library, past sys.stderr), copied back to them afterwards."""

    def __enter__(self) -> _Captured:
        sys.stdout.flush()
        sys.stderr.flush()
        self.file = tempfile.TemporaryFile()
        self.saved = (os.dup(1), os.dup(2))
        os.dup2(self.file.fileno(), 1)
        os.dup2(self.file.fileno(), 2)
        return self

    def __exit__(self, *exc) -> None:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(self.saved[0], 1)
        os.dup2(self.saved[1], 2)
        for fd in self.saved:
            os.close(fd)
        self.file.seek(0)
        self.text = self.file.read().decode(errors='replace')
        self.file.close()
        sys.stderr.write(self.text)
        sys.stderr.flush()

    def tail(self, lines: int = LOG_TAIL_LINES) -> str:
        return '\n'.join(self.text.splitlines()[-lines:])


WORK_PREFIX = 'tli_ray_round_'


def sweep_work_folders(folder: str | os.PathLike | None = None) -> list[pathlib.Path]:
    """Remove the work folders of rounds whose worker process is gone (a cancelled or killed
    task leaves its folder, a partial bag in it); the ones removed."""
    removed = []
    for path in pathlib.Path(folder or tempfile.gettempdir()).glob(f'{WORK_PREFIX}*_*'):
        pid = path.name[len(WORK_PREFIX):].split('_', 1)[0]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
            continue                        # its worker still runs
        except ProcessLookupError:
            pass
        except PermissionError:
            continue                        # another user's
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed


def run_on_worker(task: RoundTask, method: str, index: int, expected: Mapping[str, str],
                  domains: Sequence[int], max_bag_bytes: int, keep_bags: bool
                  ) -> dict[str, Any]:
    """One round where Ray placed it, its bag (when `task.bag_dir`, the driver's, names one)
    in a work folder of its own: {'result', 'node', 'host', 'elapsed', 'ended', 'bag_files'
    (relative path -> bytes), 'bag_left' (where the bag stayed, else '')}."""
    bags = bool(task.bag_dir)
    import ray

    node = ray.get_runtime_context().get_node_id()
    host = socket.gethostname()
    check_fingerprint(expected)
    started = time.monotonic()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    sweep_work_folders()
    work = pathlib.Path(tempfile.mkdtemp(prefix=f'{WORK_PREFIX}{os.getpid()}_'))
    try:
        with domain_lease(list(domains)) as domain:
            os.environ['ROS_DOMAIN_ID'] = str(domain)
            bag_dir = str(work / 'bags') if bags else ''
            captured = _Captured()
            try:
                with captured:
                    result = dict(dataclasses.replace(task, bag_dir=bag_dir)(method, index))
            except Exception as exc:  # noqa: BLE001 - reported to the driver with its log
                raise RoundError(method, index, task.base_seed + index, node, host,
                                 f'{type(exc).__name__}: {exc}', captured.tail()) from None
        files: dict[str, bytes] = {}
        left = ''
        if bags:
            bag = pathlib.Path(result.get('bag') or work / 'none')
            paths = [p for p in sorted(bag.rglob('*')) if p.is_file()] if bag.exists() else []
            size = sum(p.stat().st_size for p in paths)
            if keep_bags or size > max_bag_bytes:
                kept = pathlib.Path(tempfile.gettempdir()) / 'tli_ray_bags' / task.experiment \
                    / method / f'round_{index:02d}'
                if kept.exists():
                    shutil.rmtree(kept)
                kept.parent.mkdir(parents=True, exist_ok=True)
                shutil.move(str(bag), kept)
                left = f'{host}:{kept}'
            else:
                files = {str(p.relative_to(bag)): p.read_bytes() for p in paths}
        return {'result': result, 'node': node, 'host': host,
                'elapsed': time.monotonic() - started, 'ended': time.time(),
                'bag_files': files, 'bag_left': left}
    finally:
        shutil.rmtree(work, ignore_errors=True)


# --- on the driver ---------------------------------------------------------------------------

def connect(options: RayOptions) -> None:
    """ray.init: a local instance on the loopback address (with a token of its own when the
    user has none), or the cluster at options.address. What the rounds log on their workers
    (their warnings and errors, as a `--jobs` pool's workers print them) comes to this
    console."""
    os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')
    if options.address.startswith('ray://') and importlib.util.find_spec('grpc') is None:
        raise ConnectionError(f'{options.address!r} is a Ray Client address, and Ray Client '
                              "needs grpcio: pip install 'ray[client]==2.61.0' here, or run "
                              'tli_experiment on a machine of the cluster with --ray HEAD:6379')
    host = reachable(options.address) if options.address else '127.0.0.1'
    if host in LOOPBACK:
        # A cluster on this machine only: without this (read when ray is imported) Ray
        # replaces a loopback address by the machine's outward one, and a local instance
        # listens on every interface.
        if 'ray' in sys.modules and os.environ.get(CLUSTER_ENV) != '0':
            raise RuntimeError(f'ray was imported before {CLUSTER_ENV}=0 was set: a loopback '
                               'cluster needs it first')
        os.environ[CLUSTER_ENV] = '0'
    import ray

    if options.address:
        try:
            ray.init(address=options.address)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ConnectionError(f'no Ray cluster at {options.address!r}: {exc}') from exc
        return
    ensure_token()
    ray.init(num_cpus=os.cpu_count() or 1, include_dashboard=False,
             _node_ip_address='127.0.0.1')


LOOPBACK = {'127.0.0.1', 'localhost', '::1'}
CLUSTER_ENV = 'RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER'


def reachable(address: str, timeout: float = 5.0) -> str:
    """The host of a HOST:PORT or ray://HOST:PORT address once something answers on it
    within `timeout` s (ConnectionError else: Ray itself would retry for minutes); '' for
    'auto'."""
    if address == 'auto':
        return ''
    rest = address.split('://', 1)[-1]
    host, sep, port = rest.rpartition(':')
    host = host.strip('[]')
    if not sep or not host or not port.isdigit():
        raise ConnectionError(f'--ray {address!r} is no Ray address: give auto, HOST:PORT or '
                              'ray://HOST:PORT')
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise ConnectionError(f'no Ray cluster at {address!r}: nothing answers on {host} port '
                              f'{port} within {timeout:.0f} s ({exc}); is `ray start` running '
                              'there?') from exc
    return host


def ensure_token() -> None:
    """Ray's token authentication for a local instance: the user's token when there is one
    (RAY_AUTH_TOKEN, RAY_AUTH_TOKEN_PATH or ~/.ray/auth_token), else a new one there."""
    if os.environ.get('RAY_AUTH_TOKEN'):
        return
    path = pathlib.Path(os.environ.get('RAY_AUTH_TOKEN_PATH')
                        or pathlib.Path.home() / '.ray' / 'auth_token')
    if path.is_file() and path.read_text().strip():
        return
    import secrets

    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, 'w') as f:
        f.write(secrets.token_hex(32))
    os.environ['RAY_AUTH_TOKEN_PATH'] = str(path)


def ray_connected() -> bool:
    return 'ray' in sys.modules and sys.modules['ray'].is_initialized()


@contextlib.contextmanager
def session(options: RayOptions, say: Callable[[str], None] | None = None) -> Iterator[None]:
    """Connected to Ray (`connect`) for the block: one session serves every experiment of a
    run, its workers warm from one to the next. On exit the driver leaves (a local instance
    ends with it). `say` hears how long both took."""
    began = time.monotonic()
    connect(options)
    import ray

    if say:
        cpus = ray.cluster_resources().get('CPU', 0.0)
        say(f'Ray: {options.address or "a local instance"} ready in '
            f'{time.monotonic() - began:.2f} s, {len(ray.nodes())} node(s), {cpus:g} CPU(s)')
    try:
        yield
    finally:
        ended = time.monotonic()
        ray.shutdown()
        if say:
            say(f'Ray: session closed in {time.monotonic() - ended:.2f} s')


def run_rounds_ray(task: RoundTask, *, options: RayOptions, todo: Sequence[tuple[str, int]],
                   finish: Callable[[str, int, Mapping[str, Any]], None],
                   failed: Callable[[str, int, Exception], None]) -> RayReport:
    """Run `todo` as Ray tasks; `finish` each result as it arrives (bags written into
    `task.bag_dir` first), `failed` each round that raised. Ctrl-C cancels every task. Inside a
    `session` it uses that one, else it opens its own for the call."""
    owned = contextlib.ExitStack()
    if not ray_connected():
        owned.enter_context(session(options))
    import ray
    from ray.exceptions import RayTaskError

    report = RayReport()
    pending: dict[Any, tuple[str, int]] = {}
    try:
        cpus = ray.cluster_resources().get('CPU', 0.0)
        if cpus < options.cpus:
            raise ValueError(f'the Ray cluster has {cpus:g} CPU(s); a round asks for '
                             f'{options.cpus:g} (--ray-cpus)')
        expected = fingerprint()
        base = int(os.environ.get('ROS_DOMAIN_ID', '42'))
        domains = block(base, options.domains)
        remote = ray.remote(run_on_worker)
        bags = bool(task.bag_dir)
        limit = int(options.max_bag_mb * 1e6)
        for method, index in todo:
            ref = remote.options(
                name=f'tli {task.experiment} {method} {index}', num_cpus=options.cpus,
                max_retries=RETRIES, retry_exceptions=False).remote(
                task, method, index, expected, domains, limit, options.keep_bags)
            pending[ref] = (method, index)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in ready:
                method, index = pending.pop(ref)
                try:
                    answer = ray.get(ref)
                    arrived = time.time()
                except RayTaskError as exc:
                    cause = exc.cause if isinstance(exc.cause, Exception) else exc
                    failed(method, index, cause)
                    continue
                except ray.exceptions.RayError as exc:   # retries used up: nodes kept dying
                    failed(method, index, exc)
                    continue
                result = dict(answer['result'])
                if answer['bag_left']:
                    result['bag'] = answer['bag_left']
                    report.bags_left.append(answer['bag_left'])
                elif bags:
                    target = pathlib.Path(round_bag(task.bag_dir, method, index))
                    target.mkdir(parents=True, exist_ok=True)
                    for rel, data in answer['bag_files'].items():
                        (target / rel).parent.mkdir(parents=True, exist_ok=True)
                        (target / rel).write_bytes(data)
                    result['bag'] = str(target)
                stats = report.nodes.setdefault(answer['node'], NodeStats(answer['host']))
                stats.rounds += 1
                stats.seconds += answer['elapsed']
                if isinstance(result.get('elapsed_s'), (int, float)):
                    report.worker_s.append(answer['elapsed'] - result['elapsed_s'])
                report.back_s.append(max(0.0, arrived - answer['ended']))
                finish(method, index, result)
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        owned.close()
    return report
