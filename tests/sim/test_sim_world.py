"""World core (no ROS): determinism, metric depth, visibility, scale force, coexisting worlds."""

import dataclasses
import math

import numpy as np
import pytest

from tli_sim.scenario import load_scenario, Scenario
from tli_sim.world import make_texture, metric_depth, optical_frame, sample_instance, World

G = 9.81


def _quiet(scenario: Scenario) -> Scenario:
    """The same world without sensor noise."""
    noise = dataclasses.replace(scenario.world.noise, depth_std=0.0, colour_std=0.0,
                                force_std=0.0)
    return dataclasses.replace(scenario, world=dataclasses.replace(scenario.world, noise=noise))


@pytest.fixture(scope='module')
def scenario() -> Scenario:
    return load_scenario('feature_adaptation')


@pytest.fixture(scope='module')
def quiet(scenario) -> Scenario:
    return _quiet(scenario)


def _episodes(world: World, count: int) -> list:
    out = []
    for _ in range(count):
        truth = world.place_object()
        rgb, depth = world.render()
        out.append((truth, rgb, depth, world.scale_force()))
    return out


def _same(a: list, b: list) -> bool:
    return all(ta == tb and np.array_equal(ra, rb) and np.array_equal(da, db) and fa == fb
               for (ta, ra, da, fa), (tb, rb, db, fb) in zip(a, b, strict=True))


def test_same_seed_gives_identical_episodes_images_and_forces(scenario):
    with World(scenario, 5) as one, World(scenario, 5) as two:
        assert _same(_episodes(one, 4), _episodes(two, 4))


def test_different_seed_gives_different_episodes(scenario):
    with World(scenario, 5) as one, World(scenario, 6) as two:
        a, b = _episodes(one, 3), _episodes(two, 3)
    assert [t.instance for t, *_ in a] != [t.instance for t, *_ in b]
    assert not np.array_equal(a[0][1], b[0][1])
    assert a[0][3] != b[0][3]


def test_reset_behaves_like_a_new_world(scenario):
    with World(scenario, 9) as used, World(scenario, 4) as fresh:
        _episodes(used, 2)
        used.reset(4)
        assert used.sim_time == 0.0 and used.episode_id == ''
        assert _same(_episodes(used, 3), _episodes(fresh, 3))


def test_worlds_in_one_process_do_not_disturb_each_other(scenario):
    with World(scenario, 1) as a, World(scenario, 2) as b:
        interleaved_a, interleaved_b = [], []
        for _ in range(3):
            interleaved_a += _episodes(a, 1)
            interleaved_b += _episodes(b, 1)
            b.step(7)  # extra physics in one world only
    with World(scenario, 1) as alone:
        assert _same(interleaved_a, _episodes(alone, 3))


def test_episode_ids_are_unique_and_carry_no_ground_truth(scenario):
    with World(scenario, 3) as world:
        truths = [world.place_object() for _ in range(8)]
    ids = [t.episode_id for t in truths]
    assert len(set(ids)) == len(ids)
    names = {o.name for o in scenario.objects} | {o.category for o in scenario.objects}
    assert not any(n in i for i in ids for n in names)
    assert {t.category for t in truths} <= set(scenario.categories)
    times = [t.sim_time for t in truths]
    assert times == sorted(times) and len(set(times)) == len(times)


def test_named_placement_and_unknown_name(scenario):
    with World(scenario, 3) as world:
        name = scenario.objects[-1].name
        assert world.place_object(name).object_name == name
        before = world.episode_id
        with pytest.raises(ValueError, match='no object'):
            world.place_object('unicorn')
        assert world.episode_id == before
        assert world.truth(before).object_name == name
        with pytest.raises(ValueError, match='unknown episode'):
            world.truth('nope')


def test_depth_is_metric_on_the_scale_top(quiet):
    """A camera looking straight down sees the scale top at eye height minus top height."""
    with World(quiet, 0) as world:
        _, depth = world.render()
        cam = quiet.world.camera
        expected = cam.eye[2] - world.scale_top
        width, height, fx, fy, cx, cy = world.camera_intrinsics()
        assert depth.shape == (height, width) and depth.dtype == np.float32
        centre = depth[int(cy) - 10:int(cy) + 10, int(cx) - 10:int(cx) + 10]
        assert np.all(np.abs(centre - expected) < 0.003), (centre.min(), centre.max(), expected)
        # The scale's edges land where the pinhole model (fx, cx) puts them.
        half = quiet.world.scale.half_extents[0]
        on_scale = np.nonzero(np.abs(depth[int(cy)] - expected) < 0.003)[0]
        assert abs(on_scale.min() - (cx - fx * half / expected)) <= 1.0
        assert abs(on_scale.max() - (cx + fx * half / expected)) <= 1.0
        rows = np.nonzero(np.abs(depth[:, int(cx)] - expected) < 0.003)[0]
        assert abs(rows.min() - (cy - fy * half / expected)) <= 1.0
        assert abs(rows.max() - (cy + fy * half / expected)) <= 1.0


def test_object_is_visible_above_the_scale(quiet):
    with World(quiet, 2) as world:
        empty_rgb, empty_depth = world.render()
        truth = world.place_object()
        rgb, depth = world.render()
    changed = np.any(rgb != empty_rgb, axis=2)
    assert changed.sum() > 100
    closer = empty_depth - depth > 0.01
    assert closer.sum() > 100
    assert np.logical_and(changed, closer).sum() > 0.8 * closer.sum()
    assert truth.rest_position[2] > 0.7


@pytest.mark.parametrize('noisy', [False, True])
def test_scale_force_is_the_weight(scenario, quiet, noisy):
    spec = scenario if noisy else quiet
    tolerance_n = 5 * spec.world.noise.force_std + 0.02
    with World(spec, 8) as world:
        assert abs(world.scale_force()) <= tolerance_n  # empty scale
        for _ in range(6):
            truth = world.place_object()
            force = world.scale_force()
            weight = truth.instance.mass * spec.world.physics.gravity
            assert abs(force - weight) <= tolerance_n + 0.02 * weight, (truth.object_name,
                                                                        force, weight)


def test_noise_changes_images_but_not_their_mean(scenario, quiet):
    with World(scenario, 4) as noisy, World(quiet, 4) as clean:
        rgb_n, depth_n = noisy.render()
        rgb_c, depth_c = clean.render()
    assert not np.array_equal(rgb_n, rgb_c)
    assert abs(float(rgb_n.mean()) - float(rgb_c.mean())) < 1.0
    std = scenario.world.noise.depth_std
    assert abs(float((depth_n - depth_c).std()) - std) < 0.2 * std


def test_observe_steps_keep_the_object_at_rest(scenario):
    with World(scenario, 6) as world:
        truth = world.place_object()
        before = world.sim_time
        world.step(scenario.world.physics.observe_steps)
        assert world.sim_time > before
        assert world.episode_id == truth.episode_id


def test_home_resets_the_arm(scenario):
    with World(scenario, 0) as world:
        home = world.arm_joint_positions()
        world.set_arm_joint_positions([0.3] * len(home))
        assert world.arm_joint_positions() != pytest.approx(home)
        world.home()
        assert world.arm_joint_positions() == pytest.approx(home)


def test_camera_frame_looks_down():
    frame = optical_frame((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    assert frame.orientation == pytest.approx((1.0, 0.0, 0.0, 0.0))  # 180 deg about x


def test_metric_depth_inverts_the_opengl_buffer():
    near, far = 0.1, 2.0
    z = np.array([0.1, 0.5, 1.9])
    buffer = (far / (far - near)) * (1.0 - near / z)
    assert metric_depth(buffer, near, far) == pytest.approx(z, rel=1e-5)


@pytest.mark.parametrize('pattern', ['none', 'stripes', 'checker', 'noise'])
def test_texture_levels(pattern):
    image = make_texture(pattern, 0.6, 3, 1, repeat=2, size=48)
    assert image.shape == (48, 48, 3) and image.dtype == np.uint8
    assert image.max() == 255 if pattern != 'noise' else image.max() > 200
    if pattern == 'none':
        assert image.min() == 255
    else:
        assert math.isclose(image.min(), 255 * 0.4, abs_tol=25)
    assert np.array_equal(image, make_texture(pattern, 0.6, 3, 1, repeat=2, size=48))


def test_sampled_instances_stay_in_their_ranges(scenario):
    rng = np.random.default_rng(0)
    for spec in scenario.objects:
        for _ in range(20):
            inst = sample_instance(spec, rng)
            for key, ranges in spec.dimensions.items():
                values = np.atleast_1d(inst.dimensions[key])
                bounds = np.array(ranges).reshape(-1, 2)
                assert np.all((bounds[:, 0] <= values) & (values <= bounds[:, 1]))
            assert spec.mass[0] <= inst.mass <= spec.mass[1]
            assert spec.placement.x[0] <= inst.x <= spec.placement.x[1]
            assert inst.orientation in {o.name for o in spec.orientations}
            assert all(0.0 <= c <= 1.0 for c in inst.rgb)


def test_texture_world_renders_every_pattern():
    with World(_quiet(load_scenario('feature_adaptation_texture')), 0) as world:
        spread = {}
        for spec in world.scenario.objects:
            world.place_object(spec.name)
            rgb, depth = world.render()
            top = depth < world.scenario.world.camera.eye[2] - world.scale_top - 0.004
            grey = rgb.mean(axis=2)[top]
            spread[spec.texture.pattern] = float(grey.std())
    assert spread['none'] < min(spread['checker'], spread['stripes'], spread['noise'])


def _arm_at(scenario: Scenario, base: tuple[float, float, float]) -> Scenario:
    arm = dataclasses.replace(scenario.world.arm, base_position=base)
    return dataclasses.replace(scenario, world=dataclasses.replace(scenario.world, arm=arm))


def test_an_arm_outside_the_image_is_skipped_by_the_renderer_and_every_image_is_unchanged(
        scenario):
    """The arm at home is nowhere in the image: drawn transparent, which the renderer skips;
    the same world with the arm drawn (it moved, so it is shown again) gives the very same
    images, depths and rest poses."""
    with World(scenario, 5) as skipped, World(scenario, 5) as drawn:
        assert skipped._arm_hidden
        drawn.set_arm_joint_positions(drawn.arm_joint_positions())
        assert not drawn._arm_hidden
        assert _same(_episodes(skipped, 4), _episodes(drawn, 4))


def test_an_arm_in_the_image_is_drawn(scenario, quiet):
    """An arm standing on the table under the camera is seen: it stays drawn, and the image
    shows it (it differs from the world without it in view)."""
    with World(_arm_at(quiet, (0.25, 0.0, 0.75)), 5) as near, World(quiet, 5) as far:
        assert not near._arm_hidden and far._arm_hidden
        assert not np.array_equal(near.render()[1], far.render()[1])
