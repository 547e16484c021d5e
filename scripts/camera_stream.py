"""A stand-in for a user's RGB-D camera driver: colour, registered depth and camera info.

Plain rclpy, no TLI import and no TLI setting, as a RealSense or OAK driver runs: it publishes
``camera/color/image_raw`` (rgb8), ``camera/depth/image_raw`` (32FC1 in m, or 16UC1 in mm
with ``--depth-encoding 16UC1``) and ``camera/color/camera_info`` at ``--rate`` Hz with the
sensor-data QoS (best effort, keep last 5), all three with one stamp per frame set. The scene
is a table 0.8 m below the camera with a 9 x 6 x 5 cm box that moves to a new place every
second, depth noise 2 mm.

    python scripts/camera_stream.py --size 640x480 --rate 30 --seconds 10
    python scripts/camera_stream.py --namespace robot1 --stamps sets.txt

``--stamps FILE`` writes the stamp [ns] of every frame set it published, one per line, as
the camera's own count of what it sent (a test compares it with what perception received).
``--wait-for-subscribers N`` holds the first set until N subscribers match each topic.
The last line on stdout says how many sets were published, at what rate.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

SCENE_SECONDS = 1.0     # the box moves to a new place this often


def frame(width: int, height: int, place: int, rng: np.random.Generator
          ) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float, float]]:
    """(rgb uint8 (H, W, 3), depth float32 (H, W) [m], (fx, fy, cx, cy)) of one view; the
    box's place depends on `place` only, the noise on `rng`."""
    fx = 0.5 * height / np.tan(np.radians(30.0))
    cx, cy = width / 2.0, height / 2.0
    x0, y0 = np.random.default_rng(place).uniform(-0.1, 0.1, 2)
    u, v = np.meshgrid(np.arange(width), np.arange(height))
    x, y = (u - cx) / fx * 0.8, (v - cy) / fx * 0.8
    on_box = (np.abs(x - x0) < 0.045) & (np.abs(y - y0) < 0.03)
    depth = np.where(on_box, 0.75, 0.8) + rng.normal(0.0, 0.002, (height, width))
    rgb = np.empty((height, width, 3), dtype=np.uint8)
    rgb[:] = (120, 110, 100)
    rgb[on_box] = (200, 40, 30)
    rgb = np.clip(rgb + rng.normal(0, 3, rgb.shape), 0, 255).astype(np.uint8)
    return rgb, depth.astype(np.float32), (fx, fx, cx, cy)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--size', default='640x480', help='WIDTHxHEIGHT')
    parser.add_argument('--rate', type=float, default=30.0, help='frame sets per second')
    parser.add_argument('--seconds', type=float, default=10.0, help='how long to stream')
    parser.add_argument('--depth-encoding', default='32FC1', choices=['32FC1', '16UC1'])
    parser.add_argument('--namespace', default='', help='e.g. robot1')
    parser.add_argument('--frame-id', default='camera_color_optical_frame')
    parser.add_argument('--stamps', default=None, help="write each set's stamp [ns] here")
    parser.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                        help='wait (up to 60 s) for N subscribers on every topic first')
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.lower().split('x'))

    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo, Image

    rclpy.init()
    node = rclpy.create_node('camera', namespace=args.namespace or None)
    publishers = {name: node.create_publisher(kind, f'camera/{name}', qos_profile_sensor_data)
                  for name, kind in (('color/image_raw', Image), ('depth/image_raw', Image),
                                     ('color/camera_info', CameraInfo))}
    rng = np.random.default_rng(0)
    per_scene = max(1, int(round(args.rate * SCENE_SECONDS)))
    views = []
    for k in range(2 * per_scene):              # two scenes' worth, then repeated
        rgb, depth, (fx, fy, cx, cy) = frame(width, height, k // per_scene, rng)
        if args.depth_encoding == '16UC1':
            data, step = np.round(depth * 1000.0).astype(np.uint16).tobytes(), 2 * width
        else:
            data, step = depth.tobytes(), 4 * width
        views.append((rgb.tobytes(), data, step))
    k_matrix = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
    if args.wait_for_subscribers:
        deadline = time.monotonic() + 60.0
        while min(p.get_subscription_count() for p in publishers.values()) < \
                args.wait_for_subscribers:
            if time.monotonic() > deadline:
                raise SystemExit(f'camera: fewer than {args.wait_for_subscribers} subscribers '
                                 'after 60 s')
            time.sleep(0.05)
    total = int(round(args.seconds * args.rate))
    period = 1.0 / args.rate
    stamps: list[int] = []
    print(f'camera: streaming {total} frame sets', flush=True)
    start = time.monotonic()
    try:
        for k in range(total):
            colour_bytes, depth_bytes, depth_step = views[k % len(views)]
            now = node.get_clock().now()
            stamp = now.to_msg()
            colour = Image(height=height, width=width, encoding='rgb8', step=3 * width,
                           data=colour_bytes)
            depth = Image(height=height, width=width, encoding=args.depth_encoding,
                          step=depth_step, data=depth_bytes)
            info = CameraInfo(width=width, height=height, k=k_matrix,
                              distortion_model='plumb_bob', d=[0.0] * 5)
            for msg in (colour, depth, info):
                msg.header.stamp = stamp
                msg.header.frame_id = args.frame_id
            publishers['color/image_raw'].publish(colour)
            publishers['depth/image_raw'].publish(depth)
            publishers['color/camera_info'].publish(info)
            stamps.append(now.nanoseconds)
            left = start + (k + 1) * period - time.monotonic()
            if left > 0:
                time.sleep(left)
    except KeyboardInterrupt:
        pass
    wall = time.monotonic() - start
    if args.stamps:
        with open(args.stamps, 'w', encoding='utf-8') as out:
            out.writelines(f'{s}\n' for s in stamps)
    print(f'camera: {len(stamps)} frame sets of {width}x{height} rgb8 + '
          f'{args.depth_encoding} published in {wall:.1f} s ({len(stamps) / wall:.1f}/s), '
          f'pid {os.getpid()}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
