"""The footprint's length and width: the same at every yaw, also for a pointed outline; a standing
capsule's height."""

import dataclasses
import math

import numpy as np
import pytest

from tli_perception.features import (_min_width_rectangle, extract_features, Intrinsics)
from tli_sim.scenario import load_scenario, OrientationSpec
from tli_sim.world import World


def _rotated(vertices: np.ndarray, degrees: float) -> np.ndarray:
    t = math.radians(degrees)
    return vertices @ np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])


@pytest.mark.parametrize('degrees', range(0, 180, 5))
def test_a_pointed_hexagon_has_its_length_and_width_at_every_yaw(degrees):
    # a capsule's outline drawn with few facets: long sides and pointed ends
    hexagon = np.array([[0.0425, 0.0], [0.025, 0.023], [-0.025, 0.023], [-0.0425, 0.0],
                        [-0.025, -0.023], [0.025, -0.023]])
    np.testing.assert_allclose(_min_width_rectangle(_rotated(hexagon, degrees)),
                               (0.085, 0.046), atol=1e-9)


@pytest.mark.parametrize('degrees', [0.0, 20.0, 45.0])
def test_a_square_reads_as_its_sides(degrees):
    square = np.array([[0.03, 0.03], [-0.03, 0.03], [-0.03, -0.03], [0.03, -0.03]])
    np.testing.assert_allclose(_min_width_rectangle(_rotated(square, degrees)), (0.06, 0.06),
                               atol=1e-9)


def test_a_lying_capsule_reads_as_elongated_at_any_yaw():
    # The smallest-area rectangle read most of these (80-95 x 42-50 mm from above) as a disc
    # of about 63 x 63 mm: their pixelated outline's diagonal box was as small.
    scenario = load_scenario('output_adaptation_elongated')
    elongation = []
    with World(scenario, seed=1000) as world:
        _, _, fx, fy, cx, cy = world.camera_intrinsics()
        intrinsics = Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy)
        while len(elongation) < 12:
            truth = world.place_object('plum')
            if truth.anomaly or truth.instance.orientation != 'on_side':
                continue
            rgb, depth = world.render()
            length, width, _ = extract_features(rgb, depth, intrinsics,
                                                offered=['size'])['size'].values
            elongation.append(width / length)
    assert max(elongation) < 0.65, elongation


def test_a_standing_capsules_dome_is_not_taken_for_a_support():
    # Seen from above, most of the dome of a standing capsule of 24.5 mm radius lies in one
    # 10 mm layer, with a smaller part rising above the plane fitted to it: it read as a support
    # with an object on it, and its size as the tip of the dome (25 x 22 x 18 mm): 2 in 60 plums
    # of the elongated world, none of their standing views explained after the update. What
    # rests on a support meets it in a step; the dome rises smoothly.
    scenario = load_scenario('output_adaptation_elongated')
    plum = dataclasses.replace(
        scenario.object('plum'), dimensions={'radius': (0.0245, 0.025), 'length': (0.035, 0.045)},
        orientations=(OrientationSpec('upright', 1.0, (0.0, 0.0, 0.0)),))
    scenario = dataclasses.replace(scenario, objects=tuple(
        plum if o.name == 'plum' else o for o in scenario.objects))
    sizes, truths = [], []
    with World(scenario, seed=1000) as world:
        _, _, fx, fy, cx, cy = world.camera_intrinsics()
        intrinsics = Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy)
        while len(sizes) < 6:
            truth = world.place_object('plum')
            if truth.anomaly:
                continue
            rgb, depth = world.render()
            sizes.append(extract_features(rgb, depth, intrinsics, offered=['size'])['size'].values)
            dims = truth.instance.dimensions
            truths.append((2 * dims['radius'], 2 * dims['radius'],
                           dims['length'] + 2 * dims['radius']))
    sizes, truths = np.asarray(sizes), np.asarray(truths)
    np.testing.assert_allclose(sizes[:, 2], truths[:, 2], rtol=0.1)     # the height
    np.testing.assert_allclose(sizes[:, :2], truths[:, :2], rtol=0.2)   # a faceted footprint
