"""What replay delivers to a subscriber that was already running, and what its start costs.

    python scripts/bench_replay.py [--tries 4] [--burst 2000] [--size-mb 500] [--bag BAG ...]

1. start: a short bag (1 s, 60 messages on one topic) replayed --tries times into a
   subscriber process started before each replay; received per try, with the default wait for
   matching and with --no-wait-for-matching (a player that publishes at once).
2. burst: --burst messages within a millisecond on a topic that recorded no QoS (as rosbag2's
   test bag wbag holds them); received with the history sized for the bag's rate and with a
   fixed depth of 10 (the depth a player that ignores the rate would give it).
3. plan: opening an MCAP bag of about --size-mb of 640x480 images and planning its replay
   (the pass over the message indexes that counts and sizes each topic), against reading every
   message once.
4. --bag: each bag given (any layout) replayed into a subscriber of every topic of an installed
   type, with the history sized and with a depth of 10: received against the bag's count.
Every count is what the subscriber received, printed per try.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', '91')


def _received(bag: pathlib.Path, topic: str, replay: list[str],
              specs: list[str] | None = None) -> tuple[int, float]:
    """(messages the subscriber got, seconds the replay took) for one replay of `bag`."""
    specs = specs or [f'{topic}:std_msgs/msg/String']
    listener = subprocess.Popen([sys.executable, str(ROOT / 'tests' / 'bag_listener.py'),
                                 *specs, '--quiet', '1.5', '--timeout', '60'],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert listener.stdout.readline().strip() == 'ready'
    began = time.monotonic()
    subprocess.run([*replay, str(bag)], capture_output=True, timeout=120)
    took = time.monotonic() - began
    if listener.poll() is None:
        listener.terminate()
    out, _ = listener.communicate(timeout=60)
    counts = json.loads(out.splitlines()[-1])['counts']
    return (sum(counts.values()) if topic == '*' else counts[topic]), took


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--tries', type=int, default=4)
    parser.add_argument('--burst', type=int, default=2000)
    parser.add_argument('--size-mb', type=int, default=500)
    parser.add_argument('--bag', type=pathlib.Path, nargs='+', default=[],
                        help='bags of your own to replay into a subscriber of every topic')
    args = parser.parse_args()

    from bag_fixtures import messages, write_mcap, Written
    from tli_bringup.graph import executable

    replay = [str(executable('tli_bringup', 'replay'))]
    fixed = [sys.executable, '-c', 'import sys; import tli_bringup.replay as r; '
             'r.history_depth = lambda offered, peak: 10; sys.exit(r.main(sys.argv[1:]))']
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        chatter = [w for w in messages(120) if w.topic == '/chatter']
        short = [Written(w.topic, w.msgtype, 1_000_000_000 + k * 16_666_667, w.data)
                 for k, w in enumerate(chatter)]
        write_mcap(tmp / 'short.mcap', short)
        for label, command in (('default (wait for matching)', replay),
                               ('--no-wait-for-matching', [*replay, '--no-wait-for-matching'])):
            runs = [_received(tmp / 'short.mcap', '/chatter', command)
                    for _ in range(args.tries)]
            print(f'start, {label}: received {[n for n, _ in runs]} of {len(short)} '
                  f'(replay {", ".join(f"{s:.1f}" for _, s in runs)} s)')
        burst = [Written('/chatter', 'std_msgs/msg/String', 1_000_000 + k // 4, w.data)
                 for k, w in enumerate(messages(2 * args.burst)) if w.topic == '/chatter']
        write_mcap(tmp / 'burst.mcap', burst, qos=False)
        for label, command in (('history sized for the rate', replay), ('depth 10', fixed)):
            runs = [_received(tmp / 'burst.mcap', '/chatter', command)[0]
                    for _ in range(args.tries)]
            print(f'burst of {len(burst)}, {label}: received {runs}')
        _plan(tmp, args.size_mb)
    for bag in args.bag:
        _whole_bag(bag, args.tries, replay, fixed)
    return 0


def _whole_bag(bag: pathlib.Path, tries: int, replay: list[str], fixed: list[str]) -> None:
    from tli_bringup.replay import message_type_name
    from tli_common.bag_reader import BagReader
    from tli_common.conversions import message_class

    specs, held = [], 0
    with BagReader(bag) as reader:
        for c in reader.connections:
            msgtype = message_type_name(c.msgtype)
            try:
                message_class(msgtype)
            except ValueError:
                continue
            topic = c.topic if c.topic.startswith('/') else '/' + c.topic
            if topic == '/rosout':        # the replay's own log lines arrive there too
                continue
            specs.append(f'{topic}:{msgtype}')
            held += c.count
    for label, command in (('history sized for the rate', replay), ('depth 10', fixed)):
        runs = [_received(bag, '*', command, specs)[0] for _ in range(tries)]
        print(f'{bag}, {label}: received {runs} of {held} on {len(specs)} topic(s)')


def _plan(tmp: pathlib.Path, size_mb: int) -> None:
    from mcap.writer import CompressionType, Writer

    from tli_bringup.replay import Options, plan
    from tli_common.bag_reader import BagReader

    frame = os.urandom(640 * 480 * 3)
    count = max(1, size_mb * 2**20 // len(frame))
    path = tmp / 'images.mcap'
    with path.open('wb') as f:
        writer = Writer(f, compression=CompressionType.NONE)
        writer.start(profile='ros2', library='bench')
        schema = writer.register_schema('sensor_msgs/msg/Image', 'ros2msg', b'')
        channel = writer.register_channel('/camera/color/image_raw', 'cdr', schema)
        for k in range(count):
            writer.add_message(channel, log_time=k * 33_333_333, data=frame,
                               publish_time=k * 33_333_333)
        writer.finish()
    began = time.perf_counter()
    with BagReader(path) as reader:
        opened = time.perf_counter() - began
        p = plan(reader, Options(bag=path), lambda t: True)
        planned = time.perf_counter() - began
        began = time.perf_counter()
        read = sum(len(d) for _, _, d in reader.messages())
        whole = time.perf_counter() - began
    print(f'plan: {count} images ({path.stat().st_size / 2**20:.0f} MiB): open {opened:.3f} s, '
          f'open + plan {planned:.3f} s (depth {p.topics[0].depth}), reading every message '
          f'{whole:.2f} s ({read / 2**20:.0f} MiB)')


if __name__ == '__main__':
    sys.exit(main())
