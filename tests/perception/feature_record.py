"""The record perception changes are held to: frames of every shipped world and of full-size
synthetic scenes, with the features perception read from them when the record was written.

The frames are not stored (they are several MB of sensor noise); they are made again the same
way (the simulator with seed 1000, the synthetic renderer) and recognised by the SHA-256 of
their bytes, so a test can tell "the frames changed" from "perception reads them differently"
(within `RTOL`: the last bit of a sum depends on the CPU).

    python tests/perception/feature_record.py --write    # after a change of the features is meant

Rewrite it only when the features are meant to change, and run the experiments' tables again.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from dataclasses import dataclass
import hashlib
import json
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).parent))

from perception_scenes import render, SHAPES  # noqa: E402

from tli_perception import features  # noqa: E402

RECORD = pathlib.Path(__file__).parent / 'data' / 'feature_record.json'
EPISODES = 2        # per object of every shipped world
SEED = 1000
# Full-size frames (a camera's 640x480 and 1280x720) of the benchmark's scenes: the shipped
# worlds render smaller.
SCENES = SHAPES
SIZES = ((640, 480), (1280, 720))


@dataclass(frozen=True)
class Frame:
    """One colour + depth frame as a camera message carries it (uint8 RGB, float32 metres)."""

    name: str              # which world or scene it comes from
    sequence: str          # frames of one sequence share a colour reference, in order
    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: features.Intrinsics

    def digest(self) -> str:
        return hashlib.sha256(self.rgb.tobytes() + self.depth.tobytes()).hexdigest()


def frames() -> Iterator[Frame]:
    """Every frame of the record, in the record's order."""
    from tli_sim.scenario import available_scenarios, load_scenario
    from tli_sim.world import World

    for world_name in available_scenarios():
        scenario = load_scenario(world_name)
        with World(scenario, seed=SEED) as world:
            _, _, fx, fy, cx, cy = world.camera_intrinsics()
            intrinsics = features.Intrinsics(fx, fy, cx, cy)
            for spec in scenario.objects:
                for episode in range(EPISODES):
                    world.place_object(spec.name)
                    rgb, depth = world.render()
                    yield Frame(f'{world_name}/{spec.name}/{episode}', world_name,
                                np.ascontiguousarray(rgb[:, :, :3], dtype=np.uint8),
                                np.asarray(depth, dtype=np.float32), intrinsics)
    for width, height in SIZES:
        for name, shapes in SCENES.items():
            scene = render(shapes, width, height, tilt_deg=5.0, depth_noise=0.002,
                           colour_noise=3.0)
            yield Frame(f'{width}x{height}/{name}', f'{width}x{height}', scene.rgb,
                        np.asarray(scene.depth, dtype=np.float32), scene.intrinsics)


def read(frame: Frame, reference: features.ColourReference | None) -> dict:
    """What perception reads from a frame: its features, or the reason it refused it."""
    try:
        found = features.extract_features(frame.rgb, frame.depth, frame.intrinsics,
                                          reference=reference)
    except features.PerceptionError as error:
        return {'error': str(error)}
    return {name: feature.values.tolist() for name, feature in found.items()}


# A reading is compared to the record within this relative tolerance, not bit for bit: numpy's
# reductions take the SIMD path of the CPU they run on, and another CPU's sums can differ in the
# last bit (seen on the shape and size of 4 of the record's frames). Any real change of the
# features is many orders of magnitude larger.
RTOL = 1e-12


def same_reading(now: dict, then: dict, rtol: float = RTOL) -> bool:
    """True when two readings of a frame name the same features (or the same refusal) with
    values equal within `rtol` (NaN equal to NaN)."""
    if now.keys() != then.keys():
        return False
    if 'error' in now:
        return now['error'] == then['error']
    for name, values in now.items():
        a, b = np.asarray(values, dtype=float), np.asarray(then[name], dtype=float)
        if a.shape != b.shape or not np.allclose(a, b, rtol=rtol, atol=0.0, equal_nan=True):
            return False
    return True


def readings() -> Iterator[dict]:
    """Each frame's entry: its digest and what perception reads, with a colour reference kept
    per sequence (as the perception node keeps one per camera) and without."""
    references: dict[str, features.ColourReference] = {}
    for frame in frames():
        reference = references.setdefault(frame.sequence, features.ColourReference())
        yield {'frame': frame.name, 'sha256': frame.digest(),
               'with_reference': read(frame, reference), 'without_reference': read(frame, None)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--write', action='store_true', help=f'write {RECORD}')
    args = parser.parse_args()
    entries = list(readings())
    if args.write:
        RECORD.parent.mkdir(parents=True, exist_ok=True)
        RECORD.write_text(json.dumps(entries, indent=1) + '\n', encoding='utf-8')
        print(f'{len(entries)} frames -> {RECORD}')
    else:
        print(f'{len(entries)} frames (not written; --write writes {RECORD})')


if __name__ == '__main__':
    main()
