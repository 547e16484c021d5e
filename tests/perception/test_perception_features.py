"""Feature extraction on synthetic RGB-D scenes of known geometry and colour."""

import math

import numpy as np
from perception_scenes import Box, Cylinder, render, Sphere
import pytest

from tli_perception.features import (
    ColourReference, COMPONENTS, extract_features, FEATURE_NAMES, Intrinsics, object_outline,
    PerceptionError, segment_object, STANDARD_GRAVITY, UNITS)

RED = (0.8, 0.1, 0.1)
YELLOW = (0.85, 0.8, 0.1)
GREEN = (0.1, 0.7, 0.2)
WHITE = (0.92, 0.92, 0.9)
BLUE = (0.15, 0.25, 0.8)

RESOLUTIONS = [(160, 120), (320, 240)]

# (shape, true [length, width, height] [m])
OBJECTS = [
    (Box(0.02, 0.01, 0.12, 0.05, 0.04, RED, yaw=0.5), (0.12, 0.05, 0.04)),
    (Cylinder(-0.03, 0.0, 0.04, 0.03, GREEN), (0.08, 0.08, 0.03)),
    (Sphere(0.03, -0.02, 0.035, YELLOW), (0.07, 0.07, 0.07)),
]


def features_of(shapes, width=160, height=120, **kwargs):
    scene = render(shapes, width, height, **{k: v for k, v in kwargs.items()
                                             if k in ('tilt_deg', 'brightness', 'distance')})
    extra = {k: v for k, v in kwargs.items() if k in ('force_n', 'offered')}
    return extract_features(scene.rgb, scene.depth, scene.intrinsics, **extra)


def hue_deg(colour_values):
    return math.degrees(math.atan2(colour_values[1], colour_values[0])) % 360.0


@pytest.mark.parametrize('resolution', RESOLUTIONS)
@pytest.mark.parametrize('tilt', [0.0, 8.0])
@pytest.mark.parametrize('shape, truth', OBJECTS)
def test_size_within_ten_percent(shape, truth, tilt, resolution):
    feats = features_of([shape], *resolution, tilt_deg=tilt)
    np.testing.assert_allclose(feats['size'].values, truth, rtol=0.10)


def test_position_is_the_footprint_centroid_on_the_plane():
    box = Box(0.05, -0.03, 0.10, 0.06, 0.04, BLUE)
    position = features_of([box], 320, 240)['position'].values
    # Plane at 0.6 m, no tilt: the footprint lies on the plane, whatever the object's height.
    np.testing.assert_allclose(position, [0.05, -0.03, 0.6], atol=0.005)
    tall = Box(0.05, -0.03, 0.10, 0.06, 0.09, BLUE)
    np.testing.assert_allclose(features_of([tall], 320, 240)['position'].values, position,
                               atol=0.005)


def test_all_features_have_labels_and_units():
    feats = features_of([OBJECTS[0][0]], force_n=1.0)
    assert list(feats) == list(FEATURE_NAMES)
    for name, feat in feats.items():
        assert feat.values.ndim == 1 and feat.values.dtype == float
        assert len(feat.values) == len(feat.components)
        assert feat.components == COMPONENTS[name] and feat.unit == UNITS[name]
        assert np.all(np.isfinite(feat.values))


def test_colour_separates_hues_and_white():
    colours = {name: features_of([Box(0.0, 0.0, 0.08, 0.06, 0.03, c)])['colour'].values
               for name, c in [('red', RED), ('yellow', YELLOW), ('green', GREEN),
                               ('white', WHITE)]}
    hues = {n: hue_deg(colours[n]) for n in ('red', 'yellow', 'green')}
    assert hues['red'] < 10.0 or hues['red'] > 350.0
    assert 40.0 < hues['yellow'] < 70.0
    assert 100.0 < hues['green'] < 160.0
    assert colours['white'][2] < 0.1 and colours['white'][3] > 0.85
    for name in ('red', 'yellow', 'green'):
        assert colours[name][2] > 0.7
        assert np.linalg.norm(colours[name] - colours['white']) > 0.5
    names = list(colours)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert np.linalg.norm(colours[a] - colours[b]) > 0.3, (a, b)


def test_colour_chromaticity_is_robust_to_lighting():
    box = Box(0.0, 0.0, 0.08, 0.06, 0.03, YELLOW)
    bright = features_of([box], brightness=1.0)['colour'].values
    dim = features_of([box], brightness=0.6)['colour'].values
    np.testing.assert_allclose(dim[:3], bright[:3], atol=0.02)  # hue and saturation
    assert dim[3] < bright[3]                                   # only the value follows the light


def _cast(scene, gains):
    rgb = np.clip(np.round(scene.rgb.astype(float) * np.asarray(gains)), 0, 255)
    return rgb.astype(np.uint8)


@pytest.mark.parametrize('gains', [(1.2, 0.8, 0.6), (0.6, 1.3, 1.4), (0.7, 0.7, 0.7)])
def test_a_colour_cast_of_the_whole_frame_is_corrected_against_the_support(gains):
    scene = render([Box(0.0, 0.0, 0.08, 0.06, 0.03, RED)], colour_noise=2.0)
    plain = extract_features(scene.rgb, scene.depth, scene.intrinsics)
    reference = ColourReference(window=5)
    for _ in range(3):   # the usual frames: left as they are
        usual = extract_features(scene.rgb, scene.depth, scene.intrinsics, reference=reference)
        for name in plain:
            np.testing.assert_array_equal(usual[name].values, plain[name].values)
    cast = _cast(scene, gains)
    raw = extract_features(cast, scene.depth, scene.intrinsics)['colour'].values
    corrected = extract_features(cast, scene.depth, scene.intrinsics,
                                 reference=reference)['colour'].values
    assert np.max(np.abs(raw - plain['colour'].values)) > 0.05          # the cast shows
    np.testing.assert_allclose(corrected, plain['colour'].values, atol=0.02)
    assert reference.corrected == 1


def test_a_channel_the_cast_saturated_gets_the_middle_of_its_range():
    """Red 0.8 x 1.4 is full scale: under the reference light it held 0.71 to 1."""
    scene = render([Box(0.0, 0.0, 0.08, 0.06, 0.03, RED)])
    plain = extract_features(scene.rgb, scene.depth, scene.intrinsics)['colour'].values
    reference = ColourReference(window=5)
    for _ in range(3):
        extract_features(scene.rgb, scene.depth, scene.intrinsics, reference=reference)
    cast = _cast(scene, (1.4, 0.9, 0.9))
    corrected = extract_features(cast, scene.depth, scene.intrinsics,
                                 reference=reference)['colour'].values
    assert corrected[3] == pytest.approx((1.0 + 1.0 / 1.4) / 2.0, abs=0.01)   # value: red
    assert abs(corrected[3] - plain[3]) < 0.06 and hue_deg(corrected) == pytest.approx(
        hue_deg(plain), abs=3.0)


def test_a_lasting_change_of_light_becomes_the_reference():
    scene = render([Box(0.0, 0.0, 0.08, 0.06, 0.03, BLUE)])
    dim = _cast(scene, (0.6, 0.6, 0.6))
    reference = ColourReference(window=5)
    for _ in range(5):
        extract_features(scene.rgb, scene.depth, scene.intrinsics, reference=reference)
    read = [extract_features(dim, scene.depth, scene.intrinsics, reference=reference)
            for _ in range(6)]
    as_is = extract_features(dim, scene.depth, scene.intrinsics)['colour'].values
    assert reference.corrected == 3           # until the dim frames are most of the window
    np.testing.assert_array_equal(read[-1]['colour'].values, as_is)
    assert read[0]['colour'].values[3] > as_is[3] + 0.2   # the first dim frame corrected


def test_a_frame_with_too_little_support_is_left_as_it_is():
    scene = render([Box(0.0, 0.0, 0.08, 0.06, 0.03, RED)])
    reference = ColourReference(window=5, min_pixels=scene.rgb.shape[0] * scene.rgb.shape[1])
    for _ in range(3):
        extract_features(scene.rgb, scene.depth, scene.intrinsics, reference=reference)
    cast = _cast(scene, (1.4, 0.8, 0.6))
    np.testing.assert_array_equal(
        extract_features(cast, scene.depth, scene.intrinsics, reference=reference)[
            'colour'].values,
        extract_features(cast, scene.depth, scene.intrinsics)['colour'].values)
    assert reference.unmeasured == 4 and reference.corrected == 0
    with pytest.raises(ValueError, match='window'):
        ColourReference(window=0)


def test_texture_higher_for_striped_than_plain():
    plain = features_of([Box(0.0, 0.0, 0.12, 0.06, 0.03, WHITE)], 320, 240)['texture'].values
    striped = features_of([Box(0.0, 0.0, 0.12, 0.06, 0.03, WHITE, stripe_period=0.02)],
                          320, 240)['texture'].values
    assert striped[0] > plain[0] + 0.2   # grey coefficient of variation
    assert striped[1] > plain[1] + 0.05  # relative gradient
    np.testing.assert_allclose(plain, 0.0, atol=1e-6)


def test_texture_does_not_scale_with_brightness():
    box = Box(0.0, 0.0, 0.12, 0.06, 0.03, WHITE, stripe_period=0.02)
    bright = features_of([box], 320, 240, brightness=1.0)['texture'].values
    dim = features_of([box], 320, 240, brightness=0.5)['texture'].values
    np.testing.assert_allclose(dim, bright, rtol=0.1)


def test_weight_is_force_over_g():
    feats = features_of([OBJECTS[0][0]], force_n=4.903325)
    assert feats['weight'].values.tolist() == pytest.approx([4.903325 / STANDARD_GRAVITY])
    assert feats['weight'].values[0] == pytest.approx(0.5)
    assert 'weight' not in features_of([OBJECTS[0][0]])


def test_elongation_separates_long_box_from_disc():
    long_box = features_of([Box(0.0, 0.0, 0.16, 0.04, 0.03, RED, yaw=0.3)], 320, 240)
    disc = features_of([Cylinder(0.0, 0.0, 0.05, 0.02, RED)], 320, 240)
    assert long_box['shape'].values[0] < 0.4
    assert disc['shape'].values[0] > 0.9
    # Rectangularity: a box fills its bounding rectangle, a disc pi/4 of it.
    assert long_box['shape'].values[2] > 0.9
    assert disc['shape'].values[2] == pytest.approx(math.pi / 4.0, abs=0.05)
    assert long_box['shape'].values[1] > 0.9 and disc['shape'].values[1] > 0.9  # both convex


def test_shape_height_ratio_separates_ball_from_flat_box():
    ball = features_of([Sphere(0.0, 0.0, 0.04, RED)], 320, 240)['shape'].values
    flat = features_of([Box(0.0, 0.0, 0.08, 0.08, 0.015, RED)], 320, 240)['shape'].values
    assert ball[3] > 0.8 and flat[3] < 0.3


def test_offered_restricts_the_features():
    assert list(features_of([OBJECTS[0][0]], offered=['colour', 'size'])) == ['size', 'colour']


def test_weight_alone_needs_no_object():
    flat = render([], 160, 120)
    feats = extract_features(flat.rgb, flat.depth, flat.intrinsics, force_n=9.80665,
                             offered=['weight'])
    assert list(feats) == ['weight'] and feats['weight'].values[0] == pytest.approx(1.0)


def test_unknown_feature_name_lists_the_known_ones():
    scene = render([OBJECTS[0][0]])
    with pytest.raises(ValueError, match='known features are') as info:
        extract_features(scene.rgb, scene.depth, scene.intrinsics, offered=['size', 'smell'])
    assert 'smell' in str(info.value) and 'colour' in str(info.value)


def test_object_on_a_scale_smaller_than_the_visible_table():
    scale = Box(0.0, 0.0, 0.22, 0.18, 0.03, (0.3, 0.3, 0.3))
    box = Box(0.01, 0.0, 0.10, 0.05, 0.04, GREEN, base=0.03)
    feats = features_of([scale, box], 320, 240)
    np.testing.assert_allclose(feats['size'].values, [0.10, 0.05, 0.04], rtol=0.10)
    assert 100.0 < hue_deg(feats['colour'].values) < 160.0


@pytest.mark.parametrize('seed', range(4))
@pytest.mark.parametrize('obj, truth', [
    (Box(0.03, -0.02, 0.045, 0.045, 0.045, BLUE, yaw=0.4, base=0.03), (0.045, 0.045, 0.045)),
    (Box(-0.05, 0.04, 0.14, 0.06, 0.06, GREEN, yaw=2.0, base=0.03), (0.14, 0.06, 0.06)),
])
def test_noisy_scene_with_scale_and_table(obj, truth, seed):
    # Narrower view from 0.5 m above the scale; 2 mm depth noise, 4 levels of colour noise.
    scene = render([Box(0.0, 0.0, 0.30, 0.30, 0.03, (0.35, 0.35, 0.38)), obj], 160, 120,
                   distance=0.53, focal=174.0, plane_colour=(0.55, 0.42, 0.30),
                   depth_noise=0.002, colour_noise=4.0, seed=seed)
    feats = extract_features(scene.rgb, scene.depth, scene.intrinsics)
    np.testing.assert_allclose(feats['size'].values, truth, rtol=0.10)


def test_square_footprint_is_measured_along_its_sides():
    cube = features_of([Box(0.0, 0.0, 0.06, 0.06, 0.06, RED, yaw=0.3)], 320, 240)
    np.testing.assert_allclose(cube['size'].values, [0.06, 0.06, 0.06], rtol=0.06)


@pytest.mark.parametrize('shift', [0.03, 0.045])
def test_a_plate_between_camera_and_object_is_not_part_of_it(shift):
    # The plate floats 15 cm above a box and covers part of it in the image: region growing
    # above the support joined the two (height 0.2 m, the plate's grey in the colour); across
    # the depth step they are two surfaces, and the object is the one resting on the support.
    box = Box(0.0, 0.0, 0.08, 0.05, 0.04, RED)
    plate = Box(shift, 0.0, 0.06, 0.06, 0.004, (0.32, 0.32, 0.34), base=0.19)
    alone = features_of([box], 320, 240)
    feats = features_of([box, plate], 320, 240)
    length, width, height = feats['size'].values
    assert height == pytest.approx(0.04, rel=0.1)
    assert 0.02 < width <= length <= 0.085     # the part of the box the plate leaves visible
    np.testing.assert_allclose(feats['colour'].values, alone['colour'].values, atol=0.05)


def test_flat_topped_object_is_not_taken_for_a_support():
    book = Box(0.0, 0.0, 0.20, 0.15, 0.03, BLUE)
    feats = features_of([book], 320, 240)
    np.testing.assert_allclose(feats['size'].values, [0.20, 0.15, 0.03], rtol=0.10)


def test_same_input_same_result_and_inputs_untouched():
    scene = render([OBJECTS[2][0]], 160, 120, tilt_deg=5.0)
    rgb, depth = scene.rgb.copy(), scene.depth.copy()
    first = extract_features(scene.rgb, scene.depth, scene.intrinsics, force_n=2.0)
    second = extract_features(scene.rgb, scene.depth, scene.intrinsics, force_n=2.0)
    for name in first:
        np.testing.assert_array_equal(first[name].values, second[name].values)
    np.testing.assert_array_equal(scene.rgb, rgb)
    np.testing.assert_array_equal(scene.depth, depth)


def test_missing_depth_pixels_are_tolerated():
    scene = render([OBJECTS[0][0]], 320, 240)
    depth = scene.depth.copy()
    rng = np.random.default_rng(0)
    depth[rng.random(depth.shape) < 0.05] = np.nan
    depth[:5, :] = 0.0
    feats = extract_features(scene.rgb, depth, scene.intrinsics)
    np.testing.assert_allclose(feats['size'].values, OBJECTS[0][1], rtol=0.10)


def test_float_colour_image_is_accepted():
    scene = render([OBJECTS[0][0]])
    as_uint8 = extract_features(scene.rgb, scene.depth, scene.intrinsics, offered=['colour'])
    as_float = extract_features(scene.rgb / 255.0, scene.depth, scene.intrinsics,
                                offered=['colour'])
    np.testing.assert_allclose(as_float['colour'].values, as_uint8['colour'].values)


def test_min_object_pixels_rejects_a_small_object():
    scene = render([Box(0.0, 0.0, 0.02, 0.02, 0.02, RED)], 160, 120)
    found = segment_object(scene.rgb, scene.depth, scene.intrinsics, min_object_pixels=10)
    assert 10 <= found.mask.sum() < 50
    with pytest.raises(PerceptionError, match='no object found'):
        segment_object(scene.rgb, scene.depth, scene.intrinsics)


def _bad(case):
    scene = render([OBJECTS[0][0]])
    rgb, depth, intr = scene.rgb, scene.depth, scene.intrinsics
    if case == 'mismatched':
        return rgb, depth[:, :-10], intr
    if case == 'nan_depth':
        return rgb, np.full_like(depth, np.nan), intr
    if case == 'zero_depth':
        return rgb, np.zeros_like(depth), intr
    if case == 'few_valid':
        sparse = np.full_like(depth, np.nan)
        sparse[0, :10] = 0.6
        return rgb, sparse, intr
    if case == 'no_object':
        flat = render([])
        return flat.rgb, flat.depth, flat.intrinsics
    if case == 'grey_image':
        return rgb[:, :, 0], depth, intr
    if case == 'int_image':
        return rgb.astype(np.int64), depth, intr
    if case == 'depth_3d':
        return rgb, depth[:, :, None], intr
    raise AssertionError(case)


@pytest.mark.parametrize('case, message', [
    ('mismatched', 'registered'),
    ('nan_depth', 'no valid pixels'),
    ('zero_depth', 'no valid pixels'),
    ('few_valid', 'only 10 valid pixels'),
    ('no_object', 'no object found'),
    ('grey_image', r'shape \(H, W, 3\)'),
    ('int_image', 'uint8 or float'),
    ('depth_3d', r'shape \(H, W\)'),
])
def test_bad_input_raises_perception_error(case, message):
    rgb, depth, intr = _bad(case)
    with pytest.raises(PerceptionError, match=message):
        extract_features(rgb, depth, intr)


@pytest.mark.parametrize('k', [
    [0.0, 0, 80, 0, 0.0, 60, 0, 0, 1],
    [150.0, 0, 80, 0, -150.0, 60, 0, 0, 1],
    [float('nan'), 0, 80, 0, 150.0, 60, 0, 0, 1],
    [150.0, 0, 80],
])
def test_bad_intrinsics_raise(k):
    with pytest.raises(PerceptionError):
        Intrinsics.from_k(k)


def test_non_finite_force_raises():
    scene = render([OBJECTS[0][0]])
    with pytest.raises(PerceptionError, match='finite'):
        extract_features(scene.rgb, scene.depth, scene.intrinsics, force_n=float('nan'))


def test_the_outline_of_a_rectangle_is_its_four_pixel_corners():
    mask = np.zeros((10, 12), dtype=bool)
    mask[2:5, 3:9] = True      # rows 2..4, columns 3..8
    hull = object_outline(mask)
    assert sorted(map(tuple, hull)) == [(3.0, 2.0), (3.0, 5.0), (9.0, 2.0), (9.0, 5.0)]
    assert object_outline(np.zeros((4, 4), dtype=bool)).shape == (0, 2)
    with pytest.raises(ValueError, match='mask'):
        object_outline(np.zeros(5, dtype=bool))
