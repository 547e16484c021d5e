"""Does perception keep up with a camera? (issue 14: 30 Hz 320x240 colour + depth, one core)

A publisher process streams `--rate` Hz frame sets (rgb8 colour, 32FC1 depth, camera info, one
stamp each; a downward view of a table with one box-shaped object that moves to a new place
every second, depth noise 2 mm) for `--seconds`, as a camera driver does (best-effort sensor
QoS, depth 10). perception_node runs in its own process, so on its own core, with
``episode_source`` `every` (each set becomes an observation: the heaviest case) or `steady`
(one observation per still scene, the robot setting). The client counts what comes out.

    python scripts/bench_perception.py --rate 30 --seconds 20 --size 320x240
    python scripts/bench_perception.py --episode-source steady
    python scripts/bench_perception.py --core 1     # perception on one core, the camera apart

It prints frame sets published, observations received, the rate in and out, perception's own
counts of sensor messages lost before it (sequence gaps) and of sets lost in synchronisation
(its `dropped`/`late`), both logged by the node, and the CPU time perception used per second
of wall time.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))


def _frame(width: int, height: int, k: int, rng):
    """A table 0.8 m below the camera, a 9 x 6 x 5 cm box at a place that changes every k."""
    import numpy as np
    fx = 0.5 * height / np.tan(np.radians(30.0))
    cx, cy = width / 2.0, height / 2.0
    place = np.random.default_rng(k)
    x0, y0 = place.uniform(-0.1, 0.1, 2)
    u, v = np.meshgrid(np.arange(width), np.arange(height))
    x, y = (u - cx) / fx * 0.8, (v - cy) / fx * 0.8
    on_box = (np.abs(x - x0) < 0.045) & (np.abs(y - y0) < 0.03)
    depth = np.where(on_box, 0.75, 0.8) + rng.normal(0.0, 0.002, (height, width))
    rgb = np.empty((height, width, 3), dtype=np.uint8)
    rgb[:] = (120, 110, 100)
    rgb[on_box] = (200, 40, 30)
    rgb = np.clip(rgb + rng.normal(0, 3, rgb.shape), 0, 255).astype(np.uint8)
    return rgb, depth.astype(np.float32), (fx, fx, cx, cy)


def perceive(source: str, ready, stop, counts, core: int | None = None) -> None:
    """The perception process: perception_node alone on a single-threaded executor (with
    `core`, the process and every thread of it, the middleware's too, on that core only)."""
    if core is not None:
        os.sched_setaffinity(0, {core})
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from tli_common.threads import limit_blas_threads
    from tli_perception.perception_node import PerceptionNode

    limit_blas_threads()      # as perception_node's executable (run_node) does
    rclpy.init()
    node = PerceptionNode(parameter_overrides=[
        Parameter('episode_source', value=source), Parameter('use_scale', value=False)])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    ready.set()
    started, thread_started = time.process_time(), time.thread_time()
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.05)
    counts['cpu_s'] = time.process_time() - started
    counts['thread_cpu_s'] = time.thread_time() - thread_started
    counts['dropped'] = node._sync.dropped
    counts['late'] = node._sync.late
    counts['lost'] = node.lost
    counts['emitted'] = node._sync.emitted
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=30.0, help='frame sets per second')
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--size', default='320x240', help='WIDTHxHEIGHT')
    parser.add_argument('--episode-source', default='every', choices=['every', 'steady'])
    parser.add_argument('--core', type=int, default=None,
                        help="pin perception's process (all its threads) to this CPU; the "
                             'camera then runs on the others')
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split('x'))

    import numpy as np
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import CameraInfo, Image
    from tli_common import qos, topics
    from tli_msgs.msg import Observation

    ctx = multiprocessing.get_context('spawn')
    ready, stop = ctx.Event(), ctx.Event()
    counts = ctx.Manager().dict()
    worker = ctx.Process(target=perceive,
                         args=(args.episode_source, ready, stop, counts, args.core))
    worker.start()
    if args.core is not None:
        others = os.sched_getaffinity(0) - {args.core}
        if others:
            os.sched_setaffinity(0, others)

    rclpy.init()
    node = rclpy.create_node('bench_camera')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    color = node.create_publisher(Image, topics.COLOR_IMAGE, qos.SENSOR_QOS)
    depth = node.create_publisher(Image, topics.DEPTH_IMAGE, qos.SENSOR_QOS)
    info = node.create_publisher(CameraInfo, topics.CAMERA_INFO, qos.SENSOR_QOS)
    received: list[float] = []
    node.create_subscription(Observation, topics.OBSERVATIONS,
                             lambda msg: received.append(time.monotonic()), qos.EVENT_QOS)
    rng = np.random.default_rng(0)
    per_place = max(1, int(round(args.rate)))          # the object moves every second
    frames = [_frame(width, height, k // per_place, rng) for k in range(2 * per_place)]
    try:
        if not ready.wait(60.0):
            raise SystemExit('perception did not start')
        deadline = time.monotonic() + 30.0
        while (color.get_subscription_count() == 0 or depth.get_subscription_count() == 0
               or info.get_subscription_count() == 0
               or node.count_publishers(topics.OBSERVATIONS) == 0):
            if time.monotonic() > deadline:
                raise SystemExit('perception did not match the camera topics')
            executor.spin_once(timeout_sec=0.05)
        period = 1.0 / args.rate
        total = int(args.seconds * args.rate)
        start = time.monotonic()
        for k in range(total):
            rgb, d, (fx, fy, cx, cy) = frames[k % len(frames)]
            stamp = node.get_clock().now().to_msg()
            for pub, msg in ((color, Image(height=height, width=width, encoding='rgb8',
                                           step=3 * width, data=rgb.tobytes())),
                             (depth, Image(height=height, width=width, encoding='32FC1',
                                           step=4 * width, data=d.tobytes()))):
                msg.header.stamp = stamp
                msg.header.frame_id = 'camera'
                pub.publish(msg)
            cam = CameraInfo(width=width, height=height, k=[fx, 0.0, cx, 0.0, fy, cy, 0.0,
                                                             0.0, 1.0])
            cam.header.stamp = stamp
            info.publish(cam)
            while True:                                   # hold the rate, spin meanwhile
                left = start + (k + 1) * period - time.monotonic()
                if left <= 0:
                    break
                executor.spin_once(timeout_sec=min(left, 0.005))
        wall = time.monotonic() - start
        settle = time.monotonic() + 3.0
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.05)
        in_time = sum(1 for t in received if t <= start + wall + 0.5)
    finally:
        stop.set()
        worker.join(20.0)
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'{width}x{height} colour + depth at {args.rate:g} Hz for {wall:.1f} s, '
          f'episode_source {args.episode_source}')
    print(f'frame sets published        {total} ({total / wall:.1f}/s)')
    print(f'sets perception completed   {counts.get("emitted", "?")}')
    print(f'observations received       {len(received)} ({in_time / wall:.1f}/s during the '
          f'stream)')
    print(f'lost before perception      {counts.get("lost", "?")} sensor messages (the '
          f"publisher's sequence gaps: transport, or a full reader queue)")
    print(f'lost in synchronisation     dropped {counts.get("dropped", "?")}, '
          f'late {counts.get("late", "?")}')
    print(f'perception CPU              {counts.get("cpu_s", float("nan")) / wall:.2f} s per s '
          f'(its executor thread {counts.get("thread_cpu_s", float("nan")) / wall:.2f}), '
          + (f'pinned to core {args.core}' if args.core is not None else 'not pinned'))


if __name__ == '__main__':
    main()
