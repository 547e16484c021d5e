"""Does perception keep up with a camera? Frame sets published, observations made, sets lost.

Three processes, as on a robot: the camera (scripts/camera_stream.py: a plain rclpy driver,
no TLI import or setting, sensor-data QoS, rgb8 colour + 32FC1 or 16UC1 depth + camera info),
perception_node started as `ros2 run tli_perception perception_node` starts it (its own
defaults, the transport TLI's nodes give themselves), and this script, which counts the
observations. Perception is not pinned to a core.

    python scripts/bench_perception.py --size 640x480 --rate 30 --seconds 20
    python scripts/bench_perception.py --size 1280x720 --depth-encoding 16UC1
    python scripts/bench_perception.py --camera-transport tli   # the driver with the docs' line
    python scripts/bench_perception.py --episode-source steady

`--camera-transport default` runs the camera with Fast DDS's defaults (a driver as it comes);
`tli` gives it the one setting docs/cameras.md adds to a driver's launch
(FASTRTPS_DEFAULT_PROFILES_FILE=.../fastdds_large_frames.xml).

It prints the sets the camera published, the observations received (in `every` mode one per
set), the sets lost (published, never observed), perception's own counts from its log (sets
lost before it, sets it dropped because it was behind) and the CPU time perception used per
second of the stream (from /proc, all its threads).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import re
import signal
import subprocess
import sys
import tempfile
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))

ROOT = pathlib.Path(__file__).resolve().parent.parent
CAMERA = ROOT / 'scripts' / 'camera_stream.py'


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process, all its threads [s]."""
    fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def camera_environment(transport: str) -> dict[str, str]:
    """The camera's environment: the user's shell without any Fast DDS setting of TLI's, and
    with `tli` the one line the docs give."""
    from tli_common.dds import profile_path, USER_SETTINGS
    env = {k: v for k, v in os.environ.items() if k not in USER_SETTINGS}
    if transport == 'tli':
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile_path())
    return env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--size', default='640x480', help='WIDTHxHEIGHT (640x480, 1280x720)')
    parser.add_argument('--rate', type=float, default=30.0, help='frame sets per second')
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--depth-encoding', default='32FC1', choices=['32FC1', '16UC1'])
    parser.add_argument('--episode-source', default='every', choices=['every', 'steady'])
    parser.add_argument('--camera-transport', default='default', choices=['default', 'tli'])
    args = parser.parse_args()

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from tli_bringup.graph import executable
    from tli_common import qos, topics
    from tli_msgs.msg import Observation

    logs = pathlib.Path(tempfile.mkdtemp(prefix='bench_perception_'))
    perception_log = open(logs / 'perception.log', 'w')   # noqa: SIM115 - closed below
    perception = subprocess.Popen(
        [str(executable('tli_perception', 'perception_node')), '--ros-args',
         '-p', f'episode_source:={args.episode_source}', '-p', 'use_scale:=false'],
        stdout=perception_log, stderr=subprocess.STDOUT)
    rclpy.init()
    node = rclpy.create_node('bench_perception')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    observed: dict[str, float] = {}
    node.create_subscription(
        Observation, topics.OBSERVATIONS,
        lambda msg: observed.setdefault(msg.episode_id, time.monotonic()), qos.EVENT_QOS)
    stamps_file = logs / 'stamps.txt'
    camera = None
    summary = ''
    try:
        deadline = time.monotonic() + 60.0
        while node.count_publishers(topics.OBSERVATIONS) == 0:
            if time.monotonic() > deadline or perception.poll() is not None:
                raise SystemExit(f'perception did not start; its log: {logs / "perception.log"}')
            executor.spin_once(timeout_sec=0.1)
        executor.spin_once(timeout_sec=1.0)     # let its subscriptions and ours match
        camera = subprocess.Popen(
            [sys.executable, str(CAMERA), '--size', args.size, '--rate', str(args.rate),
             '--seconds', str(args.seconds), '--depth-encoding', args.depth_encoding,
             '--stamps', str(stamps_file), '--wait-for-subscribers', '1'],
            env=camera_environment(args.camera_transport), stdout=subprocess.PIPE, text=True)
        os.set_blocking(camera.stdout.fileno(), False)
        started = cpu_start = None
        while camera.poll() is None or started is None:
            executor.spin_once(timeout_sec=0.01)
            line = camera.stdout.readline()
            if 'published' in line:
                summary = line.strip()
            if 'streaming' in line:
                started, cpu_start = time.monotonic(), cpu_seconds(perception.pid)
            if camera.poll() is not None and started is None:
                raise SystemExit(f'the camera stopped before streaming: {line}')
        wall = time.monotonic() - started
        cpu = cpu_seconds(perception.pid) - cpu_start
        summary = (summary + camera.stdout.read()).strip()
        settle = time.monotonic() + 3.0
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.05)
    finally:
        if camera is not None and camera.poll() is None:
            camera.kill()
        perception.send_signal(signal.SIGINT)
        try:
            perception.wait(20.0)
        except subprocess.TimeoutExpired:
            perception.kill()
        perception_log.close()
        node.destroy_node()
        rclpy.try_shutdown()
    published = [int(v) for v in stamps_file.read_text().split()]
    seen = sum(1 for s in published if f'stamp-{s}' in observed)
    log = (logs / 'perception.log').read_text()
    reports = re.findall(r'so far: (\d+) lost, (\d+) dropped', log)
    lost_before, dropped = (int(v) for v in reports[-1]) if reports else (0, 0)
    hinted = 'FASTRTPS_DEFAULT_PROFILES_FILE' in log
    print(f'{args.size} rgb8 + {args.depth_encoding} at {args.rate:g} Hz for {wall:.1f} s, '
          f'episode_source {args.episode_source}, camera transport {args.camera_transport}')
    print(f'  {summary}')
    print(f'sets published              {len(published)} ({len(published) / wall:.1f}/s)')
    print(f'observations received       {len(observed)} ({len(observed) / wall:.1f}/s)')
    if args.episode_source == 'every':
        print(f'sets lost                   {len(published) - seen} (published, never observed)')
    print(f"perception's own count      {lost_before} sets lost before it, {dropped} dropped "
          f'while behind{"; it named the camera-side setting" if hinted else ""}')
    print(f'perception CPU              {cpu / wall:.2f} s per s (all its threads, not pinned)')
    print(f'logs                        {logs}')


if __name__ == '__main__':
    main()
