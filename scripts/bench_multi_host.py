"""The demo split across two hosts (network namespaces joined by a lossy link), against one host.

Host a runs memory, learning, recognition and the recorder (`tli_graph --only`). Host b runs
the simulator, perception and thinking, with `tli_demo --attach`. The link between them loses
`--loss` of the packets, delays each by `--delay` s and can be cut for a while (`--cut AT LEN`:
AT s into the training episodes, for LEN s). It prints each run's duration and exit, whether
the learned result matches the one-host demo's, and the bag's counts against one host.
Needs root (ip netns) and /dev/net/tun; nothing leaves the two namespaces.

    sudo python scripts/bench_multi_host.py --loss 0.3
    sudo python scripts/bench_multi_host.py --loss 0.3 --no-profile
    sudo python scripts/bench_multi_host.py --scenario output_adaptation --loss 0.05 --delay 0.02
    sudo python scripts/bench_multi_host.py --cut 3 60
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))

from netns import TwoHosts, unavailable  # noqa: E402

HOST_A = 'memory_node,learning_node,recognition_node,recorder_node'
HOST_B = 'sim_node,perception_node,thinking_node'


def _result(report: pathlib.Path) -> list[str]:
    import re
    keep = ('- active features', '- outputs', '- accuracy', '- model', '| ', '- ACCEPTED')
    lines = []
    for line in report.read_text().splitlines() if report.exists() else []:
        if line.startswith(keep):
            lines.append(line)
        elif line.startswith('- adaptation'):
            lines.append(re.sub(r', [0-9.]+ s$', '', line))
    return lines


def one_host(args, out: pathlib.Path) -> tuple[list[str], dict[str, int], float]:
    from tli_bringup.demo import bag_summary
    from tli_bringup.graph import executable
    started = time.monotonic()
    done = subprocess.run([str(executable('tli_bringup', 'tli_demo')), '--scenario',
                           args.scenario, '--seed', str(args.seed), '--output', str(out),
                           '--state', '', '--no-thinking'], capture_output=True, text=True)
    took = time.monotonic() - started
    if done.returncode != 0:
        raise SystemExit(f'the one-host demo failed:\n{done.stderr[-2000:]}')
    bag = next(out.glob(f'bag_{args.scenario}_*'))
    return _result(out / 'report.md'), bag_summary(bag), took


def split(args, out: pathlib.Path) -> tuple[list[str], dict[str, int], float, int, str]:
    from ament_index_python.packages import get_package_share_directory
    from tli_bringup.demo import bag_summary
    from tli_bringup.graph import executable
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    if args.profile:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(
            pathlib.Path(get_package_share_directory('tli_bringup')) / 'dds'
            / 'fastdds_multi_host.xml')
    graph = str(executable('tli_bringup', 'tli_graph'))
    common = [graph, '--scenario', args.scenario, '--seed', str(args.seed)]
    with TwoHosts(loss=args.loss, delay=args.delay, seed=args.seed, max_seconds=900) as hosts:
        env_a = {**env, 'ROS_STATIC_PEERS': hosts.address['b']}
        env_b = {**env, 'ROS_STATIC_PEERS': hosts.address['a']}
        hosts.popen('a', [*common, '--only', HOST_A, '--bag', str(out / 'bag'),
                          '--log-dir', str(out / 'logs_a')], env=env_a)
        hosts.popen('b', [*common, '--only', HOST_B, '--log-dir', str(out / 'logs_b')],
                    env=env_b)
        started = time.monotonic()
        demo = hosts.popen('b', [str(executable('tli_bringup', 'tli_demo')), '--attach',
                                 '--scenario', args.scenario, '--seed', str(args.seed),
                                 '--output', str(out / 'demo'), '--graph-timeout', '120'],
                           env=env_b, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True)
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(demo.stdout), daemon=True)
        reader.start()
        if args.cut:
            while not any('training episodes' in x for x in lines) and demo.poll() is None:
                time.sleep(0.1)
            time.sleep(args.cut[0])
            print(f'  link cut at {time.monotonic() - started:.1f} s', flush=True)
            hosts.cut()
            time.sleep(args.cut[1])
            hosts.restore()
            print(f'  link back at {time.monotonic() - started:.1f} s', flush=True)
        code = demo.wait(900)
        took = time.monotonic() - started
        reader.join(10)
    tail = ''.join(lines).strip().splitlines()[-1:] if code else []
    counts = bag_summary(out / 'bag') if (out / 'bag').exists() else {}
    return (_result(out / 'demo' / 'report.md'), counts, took, code,
            (tail[0] if tail else '') + f' [link: {hosts.link_report}]')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenario', default='feature_adaptation')
    parser.add_argument('--seed', type=int, default=7)
    parser.add_argument('--loss', type=float, default=0.0)
    parser.add_argument('--delay', type=float, default=0.0)
    parser.add_argument('--cut', type=float, nargs=2, metavar=('AT', 'LEN'))
    parser.add_argument('--no-profile', dest='profile', action='store_false',
                        help="Fast DDS's defaults instead of fastdds_multi_host.xml")
    args = parser.parse_args(argv)
    reason = unavailable()
    if reason:
        print(f'bench_multi_host: {reason}', file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix='tli_multi_host_') as tmp:
        tmp = pathlib.Path(tmp)
        expected, counts, took = one_host(args, tmp / 'one')
        print(f'one host: {took:.1f} s, {sum(counts.values())} bag messages')
        result, split_counts, took, code, note = split(args, tmp / 'split')
        print(f'two hosts (loss {args.loss:.0%}, delay {args.delay * 1000:.0f} ms'
              + (f', cut {args.cut[1]:.0f} s' if args.cut else '')
              + f', {"multi-host profile" if args.profile else "default Fast DDS"}): '
              f'{took:.1f} s, exit {code}' + (f' ({note})' if note else ''))
        print(f'  learned result as on one host: {"yes" if result == expected else "NO"}')
        for line in (x for x in expected if x not in result):
            print(f'    one host only: {line}')
        print(f'  bag messages: {sum(split_counts.values())} (one host '
              f'{sum(counts.values())})')
        for topic in sorted(set(counts) | set(split_counts)):
            if counts.get(topic, 0) != split_counts.get(topic, 0):
                print(f'    {topic}: {split_counts.get(topic, 0)} (one host '
                      f'{counts.get(topic, 0)})')
    return 0 if code == 0 and result == expected else 1


if __name__ == '__main__':
    sys.exit(main())
