"""Recorder throughput: Observation events (6 features each) at a fixed rate into recorder_node,
beside a bare rclpy subscriber on the same topic, both separate processes as `ros2 run` starts
them. Prints, per rate: published, received by the bare subscriber, in the bag, the recorder's
CPU share of one core and its peak RSS.

    source scripts/env.sh && python scripts/bench_recorder.py [--rates 1000 2000 5000 10000]
        [--seconds 60] [--compression none]

The publisher sends pre-serialized messages (each with its own episode id) in bursts on a
fixed schedule; the recorder is stopped with SIGINT at the end (it closes its bag), after the
bare subscriber has stopped counting.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))

BARE = """
import signal, sys, rclpy
from rclpy.executors import ExternalShutdownException
from tli_common.qos import EVENT_QOS
from tli_msgs.msg import Observation
rclpy.init()
node = rclpy.create_node('bare_subscriber')
count = [0]
def on_message(data):
    count[0] += 1
node.create_subscription(Observation, sys.argv[1], on_message, EVENT_QOS, raw=True)
print('ready', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
print(count[0], flush=True)
"""


def cpu_seconds(pid: int) -> float:
    fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def peak_rss_mb(pid: int) -> float:
    for line in pathlib.Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) / 1024
    return float('nan')


def run(rate: int, seconds: float, compression: str, folder: pathlib.Path,
        depth: int = 0) -> dict:
    import rclpy
    from rclpy.qos import QoSProfile
    from rclpy.serialization import serialize_message

    from tli_bringup.graph import executable
    from tli_common.bag_reader import BagReader
    from tli_common.qos import EVENT_QOS
    from tli_msgs.msg import Feature, Observation

    topic = '/tli/observations'
    bag = folder / f'rate_{rate}'
    recorder = subprocess.Popen(
        [str(executable('tli_bringup', 'recorder_node')), '--ros-args', '-p', f'output:={bag}',
         '-p', f'compression:={compression}'],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    bare = subprocess.Popen([sys.executable, '-c', BARE, topic], stdout=subprocess.PIPE,
                            text=True)
    assert bare.stdout.readline().strip() == 'ready'
    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    qos = EVENT_QOS
    if depth:
        qos = QoSProfile(history=EVENT_QOS.history, depth=depth,
                         reliability=EVENT_QOS.reliability, durability=EVENT_QOS.durability)
    pub = node.create_publisher(Observation, topic, qos)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert pub.get_subscription_count() >= 2, 'recorder and bare subscriber did not match'
    total = int(rate * seconds)
    payloads = [serialize_message(Observation(
        episode_id=f'bench-{i:08d}',
        features=[Feature(name=f'f{k}', values=[float(i + k)]) for k in range(6)]))
        for i in range(min(total, 20000))]
    cpu0 = cpu_seconds(recorder.pid)
    start = time.monotonic()
    burst = max(1, rate // 200)           # 200 bursts a second
    sent = 0
    while sent < total:
        for _ in range(min(burst, total - sent)):
            pub.publish(payloads[sent % len(payloads)])
            sent += 1
        time.sleep(max(0.0, start + sent / rate - time.monotonic()))
    elapsed = time.monotonic() - start
    time.sleep(2.0)                        # let both drain what is in flight
    cpu = cpu_seconds(recorder.pid) - cpu0
    rss = peak_rss_mb(recorder.pid)
    bare.send_signal(signal.SIGINT)
    received = int(bare.communicate(timeout=30)[0].split()[-1])
    recorder.send_signal(signal.SIGINT)
    recorder.communicate(timeout=30)
    node.destroy_node()
    rclpy.shutdown()
    with BagReader(bag) as reader:
        in_bag = sum(c.count for c in reader.connections if c.topic == topic)
    return {'rate': rate, 'sent': sent, 'achieved': sent / elapsed, 'bare': received,
            'bag': in_bag, 'cpu': cpu / (elapsed + 2.0), 'rss_mb': rss}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--rates', type=int, nargs='+', default=[1000, 2000, 5000, 10000])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--compression', default='none', choices=['none', 'zstd'])
    parser.add_argument('--publisher-depth', type=int, default=0,
                        help="the publisher's queue depth (0: the graph's event QoS)")
    args = parser.parse_args()
    print(f'{"rate/s":>8} {"sent":>8} {"achieved/s":>10} {"bare sub":>9} {"in bag":>8} '
          f'{"bag/bare":>8} {"dropped":>8} {"rec. CPU":>8} {"rec. RSS":>9}')
    with tempfile.TemporaryDirectory() as tmp:
        for rate in args.rates:
            r = run(rate, args.seconds, args.compression, pathlib.Path(tmp),
                    args.publisher_depth)
            print(f'{r["rate"]:>8} {r["sent"]:>8} {r["achieved"]:>10.0f} {r["bare"]:>9} '
                  f'{r["bag"]:>8} {r["bag"] / max(1, r["bare"]):>8.3f} '
                  f'{r["sent"] - r["bag"]:>8} {100 * r["cpu"]:>7.0f}% '
                  f'{r["rss_mb"]:>7.0f}MB', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
