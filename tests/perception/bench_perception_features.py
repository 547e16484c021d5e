"""Time extract_features on synthetic frames.

Run: python tests/perception/bench_perception_features.py
"""

import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).parent))

from perception_scenes import render, SHAPES  # noqa: E402

from tli_perception.features import ColourReference, extract_features  # noqa: E402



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
