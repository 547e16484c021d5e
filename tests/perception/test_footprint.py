"""The footprint's length and width: the same at every yaw, also for a pointed outline."""

import math

import numpy as np
import pytest

from tli_perception.features import (_min_width_rectangle, extract_features, Intrinsics)
from tli_sim.scenario import load_scenario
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
