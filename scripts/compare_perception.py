"""Which rendered episodes a perception change reads differently (no ROS).

Loads `tli_perception/features.py` as it was at an earlier revision (`git show REV:...`) beside
the installed one, renders `--episodes` episodes of every object of every named world (seed
1000) and prints, per object, how many of them the two extract different features from: the
episodes, and so the experiments' rounds, a perception fix can change.

    python scripts/compare_perception.py REV [WORLD ...] [--episodes 40]
"""

from __future__ import annotations

import argparse
import importlib.util
import pathlib
import subprocess
import sys
import tempfile

import numpy as np
from tli_perception import features as current
from tli_sim.scenario import load_scenario
from tli_sim.world import World

FEATURES = 'src/tli_perception/tli_perception/features.py'
WORLDS = ('feature_adaptation', 'feature_adaptation_texture', 'drift', 'output_adaptation',
          'output_adaptation_anomalies', 'output_adaptation_shapes',
          'output_adaptation_elongated')


def load_old(revision: str):
    root = pathlib.Path(__file__).resolve().parent.parent
    source = subprocess.run(['git', 'show', f'{revision}:{FEATURES}'], cwd=root, check=True,
                            capture_output=True, text=True).stdout
    path = pathlib.Path(tempfile.mkdtemp()) / 'features_old.py'
    path.write_text(source)
    spec = importlib.util.spec_from_file_location('features_old', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules['features_old'] = module
    spec.loader.exec_module(module)
    return module


def reference(module):
    """A colour reference as the perception node keeps one, where the module has them."""
    kind = getattr(module, 'ColourReference', None)
    return kind() if kind is not None else None


def read(module, rgb, depth, k, colour_reference=None):
    try:
        if colour_reference is None:
            return module.extract_features(rgb, depth, module.Intrinsics(*k))
        return module.extract_features(rgb, depth, module.Intrinsics(*k),
                                       reference=colour_reference)
    except Exception as error:   # noqa: BLE001 - a frame one of them refuses differs too
        return f'{type(error).__name__}: {error}'


def differ(a, b) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a != b
    return any(not np.array_equal(a[name].values, b[name].values) for name in a)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('revision')
    parser.add_argument('worlds', nargs='*', default=list(WORLDS))
    parser.add_argument('--episodes', type=int, default=40)
    args = parser.parse_args()
    old = load_old(args.revision)
    for name in args.worlds:
        scenario = load_scenario(name)
        with World(scenario, seed=1000) as world:
            _, _, fx, fy, cx, cy = world.camera_intrinsics()
            references = reference(old), reference(current)
            for spec in scenario.objects:
                changed = 0
                for _ in range(args.episodes):
                    world.place_object(spec.name)
                    rgb, depth = world.render()
                    changed += differ(read(old, rgb, depth, (fx, fy, cx, cy), references[0]),
                                      read(current, rgb, depth, (fx, fy, cx, cy),
                                           references[1]))
                print(f'{name:28s} {spec.name:10s} {changed:3d} of {args.episodes} episodes '
                      f'read differently', flush=True)


if __name__ == '__main__':
    main()
