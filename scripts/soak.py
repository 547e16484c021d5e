"""Soak: observations with labels at a steady rate (1 kHz) for a minute into memory_node (with a
journal and snapshots) and recorder_node, both separate processes. Prints what was sent, what
memory holds and what the bag holds (drops: target 0), and each node's RSS over the run: the
recorder's should stay flat (growth <= 10 % after warm-up); memory's grows with the K_t it
keeps, so it is printed per stored observation as well.

    source scripts/env.sh && python scripts/soak.py [--rate 1000] [--seconds 60]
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

sys.path.insert(0, str(pathlib.Path(__file__).parent))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 20))

from bench_recorder import cpu_seconds  # noqa: E402


def rss_mb(pid: int) -> float:
    for line in pathlib.Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024
    return float('nan')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--rate', type=int, default=1000)
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--warmup', type=float, default=10.0,
                        help='seconds of the run before the first RSS sample')
    args = parser.parse_args()

    import rclpy
    from rclpy.serialization import serialize_message

    from tli_bringup.graph import executable
    from tli_common.bag_reader import BagReader
    from tli_common import topics
    from tli_common.qos import EVENT_QOS
    from tli_msgs.msg import Feature, LabelFeedback, Observation
    from tli_msgs.srv import Recall

    with tempfile.TemporaryDirectory(prefix='tli_soak_') as tmp:
        bag = pathlib.Path(tmp) / 'bag'
        memory = subprocess.Popen(
            [str(executable('tli_memory', 'memory_node')), '--ros-args', '-p',
             f'store:={tmp}/k.sqlite'], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        recorder = subprocess.Popen(
            [str(executable('tli_bringup', 'recorder_node')), '--ros-args', '-p',
             f'output:={bag}'], stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        rclpy.init()
        node = rclpy.create_node('soak_publisher')
        obs_pub = node.create_publisher(Observation, topics.OBSERVATIONS, EVENT_QOS)
        label_pub = node.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)
        recall = node.create_client(Recall, topics.RECALL)
        deadline = time.monotonic() + 30
        while (obs_pub.get_subscription_count() < 2 or label_pub.get_subscription_count() < 2
               or not recall.service_is_ready()) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        total = int(args.rate * args.seconds)
        samples: dict[str, list[tuple[float, float]]] = {'memory': [], 'recorder': []}
        cpu0 = {n: cpu_seconds(p.pid) for n, p in (('memory', memory), ('recorder', recorder))}
        start = time.monotonic()
        next_sample = start + args.warmup
        burst = max(1, args.rate // 100)
        for i in range(total):
            episode = f'soak-{i:07d}'
            obs_pub.publish(serialize_message(Observation(episode_id=episode, features=[
                Feature(name=f'f{k}', values=[float(i % 97) + k]) for k in range(6)])))
            label_pub.publish(LabelFeedback(episode_id=episode, label=f'c{i % 5}'))
            if i % burst == burst - 1:
                time.sleep(max(0.0, start + (i + 1) / args.rate - time.monotonic()))
            if time.monotonic() >= next_sample:
                for name, proc in (('memory', memory), ('recorder', recorder)):
                    samples[name].append((time.monotonic() - start, rss_mb(proc.pid)))
                next_sample += 5.0
        elapsed = time.monotonic() - start
        held = 0
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            future = recall.call_async(Recall.Request(kind=Recall.Request.KIND_OBSERVATIONS,
                                                      without_features=True, max_results=1))
            rclpy.spin_until_future_complete(node, future, timeout_sec=10)
            answer = future.result()
            if answer is not None:
                held, labelled = answer.total_observations, answer.total_labelled
                if held >= total and labelled >= total:
                    break
            time.sleep(0.5)
        for name, proc in (('memory', memory), ('recorder', recorder)):
            samples[name].append((time.monotonic() - start, rss_mb(proc.pid)))
        cpu = {n: (cpu_seconds(p.pid) - cpu0[n]) / (time.monotonic() - start)
               for n, p in (('memory', memory), ('recorder', recorder))}
        for proc in (recorder, memory):
            proc.send_signal(signal.SIGINT)
            proc.wait(60)
        node.destroy_node()
        rclpy.shutdown()
        with BagReader(bag) as reader:
            in_bag = {c.topic: c.count for c in reader.connections}
    obs_topic = '/' + topics.OBSERVATIONS
    print(f'sent:      {total} observations and {total} labels in {elapsed:.1f} s '
          f'({total / elapsed:.0f}/s)')
    print(f'memory:    {held} observations, {labelled} labelled '
          f'(dropped: {total - held} observations, {total - labelled} labels)')
    print(f'bag:       {in_bag.get(obs_topic, 0)} observations, '
          f'{in_bag.get("/" + topics.LABELS, 0)} labels '
          f'(dropped: {total - in_bag.get(obs_topic, 0)})')
    for name, series in samples.items():
        first, last = series[0][1], series[-1][1]
        shown = ', '.join(f'{t:.0f} s {r:.0f}' for t, r in series)
        print(f'{name + " RSS":<13} {first:.0f} MB after warm-up -> {last:.0f} MB at the end '
              f'({100 * (last / first - 1):+.1f} %; MB: {shown}); CPU {100 * cpu[name]:.0f} %')
    grown = samples['memory'][-1][1] - samples['memory'][0][1]
    stored = max(1, held - int(args.rate * args.warmup))
    print(f'memory grows with K_t: {1e6 * grown / stored:.0f} bytes of RSS per observation '
          'stored after warm-up (with its label and journal row)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
