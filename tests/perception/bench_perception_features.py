"""Time extract_features on synthetic frames.

Run: python tests/perception/bench_perception_features.py
"""

import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).parent))

from perception_scenes import Box, Cylinder, render, Sphere  # noqa: E402

from tli_perception.features import ColourReference, extract_features  # noqa: E402

SHAPES = {
    'box': [Box(0.02, 0.01, 0.12, 0.05, 0.04, (0.8, 0.1, 0.1), yaw=0.5, stripe_period=0.02)],
    'cylinder': [Cylinder(0.0, 0.0, 0.04, 0.03, (0.1, 0.7, 0.2))],
    'sphere': [Sphere(0.03, -0.02, 0.035, (0.85, 0.8, 0.1))],
    'box on scale': [Box(0.0, 0.0, 0.22, 0.18, 0.03, (0.3, 0.3, 0.3)),
                     Box(0.01, 0.0, 0.10, 0.05, 0.04, (0.1, 0.7, 0.2), base=0.03)],
}


def main(repeats: int = 30) -> None:
    for width, height in [(160, 120), (320, 240), (640, 480)]:
        for name, shapes in SHAPES.items():
            scene = render(shapes, width, height, tilt_deg=5.0)
            extract_features(scene.rgb, scene.depth, scene.intrinsics, force_n=2.0)  # warm up
            line = f'{width}x{height} {name:13s}'
            for label, reference in (('', None), ('with colour reference', ColourReference())):
                times = []
                for _ in range(repeats):
                    start = time.perf_counter()
                    extract_features(scene.rgb, scene.depth, scene.intrinsics, force_n=2.0,
                                     reference=reference)
                    times.append(time.perf_counter() - start)
                ms = 1000.0 * np.array(times)
                line += f' {label} median {np.median(ms):5.1f} ms, max {ms.max():5.1f} ms;'
            print(f'{line} over {repeats} runs')

if __name__ == '__main__':
    main()
