"""Open world (experiment 2): late and weighted objects, unlabelled ones, revisits, anomalies."""

import collections
import dataclasses

import numpy as np
import pytest

from tli_common.conversions import stamp_to_ns
from tli_msgs.msg import LabelFeedback
from tli_msgs.srv import EpisodeTruth, PlaceObject
from tli_sim.scenario import load_scenario, Scenario, ScenarioError
from tli_perception.features import Intrinsics, segment_object
from tli_sim.world import (COLOUR_CAST, draw_object, MOTION_BLUR, NO_ANOMALY, OCCLUSION,
                           PARTIAL_VIEW, World)

from sim_helpers import Probe, SENSORS, start_sim
from scenario_helpers import (assert_refused, base_scenario as scenario_data, set_field,
                              write_scenario)

LATE = ('orange', 'clutter')


def base_scenario() -> dict:
    return scenario_data('output_adaptation')


def _quiet(scenario: Scenario, **anomalies) -> Scenario:
    """The same world without sensor noise (and with other anomaly settings, if given)."""
    world = scenario.world
    noise = dataclasses.replace(world.noise, depth_std=0.0, colour_std=0.0, force_std=0.0)
    world = dataclasses.replace(
        world, noise=noise, anomalies=dataclasses.replace(world.anomalies, **anomalies))
    return dataclasses.replace(scenario, world=world)


def _late_after(scenario: Scenario, episodes: int) -> Scenario:
    """The scenario with the late objects appearing after episodes instead."""
    objects = tuple(dataclasses.replace(o, appears_after=episodes) if o.appears_after else o
                    for o in scenario.objects)
    return dataclasses.replace(scenario, objects=objects)


@pytest.fixture(scope='module')
def scenario() -> Scenario:
    return load_scenario('output_adaptation')


# -- scenario format -----------------------------------------------------------------------------


def test_output_adaptation_is_the_open_world(scenario):
    known = [o for o in scenario.objects if o.labelled]
    assert [o.name for o in known] == ['apple', 'banana', 'cup']
    assert all(o.appears_after == 0 and o.weight == 1.0 for o in known)
    late = {o.name: o for o in scenario.objects if not o.labelled}
    assert sorted(late) == sorted(LATE)
    assert {o.appears_after for o in late.values()} == {scenario.protocol.train_per_round} == {45}
    assert late['clutter'].weight == 0.35 and late['orange'].weight == 1.0
    assert scenario.evaluation.new_categories == ('orange',)
    assert scenario.evaluation.distractors == ('clutter',)
    assert scenario.evaluation.useful_features == ()
    assert scenario.perception.initial_features == ('shape', 'size', 'colour')
    assert scenario.world.anomalies.probability == 0.08
    assert scenario.world.anomalies.colour_gain == (0.55, 1.45)
    protocol = scenario.protocol
    assert (protocol.train_per_round, protocol.test_per_round, protocol.evidence_batch,
            protocol.rounds) == (45, 60, 40, 30)
    # The static scene is experiment 1's.
    assert dataclasses.replace(scenario.world, anomalies=None) == dataclasses.replace(
        load_scenario('feature_adaptation').world, anomalies=None)


@pytest.mark.parametrize('name', ['feature_adaptation', 'feature_adaptation_texture'])
def test_new_keys_default_to_the_closed_world(name):
    loaded = load_scenario(name)
    assert all(o.appears_after == 0 and o.weight == 1.0 and o.labelled for o in loaded.objects)
    assert loaded.world.anomalies.probability == 0.0
    assert loaded.evaluation.new_categories == () and loaded.evaluation.distractors == ()


BAD = [
    # (what is wrong, key path to change, new value, expected text in the message)
    ('negative appears_after', ('objects', 3, 'appears_after'), -1,
     'objects[3].appears_after: must be >= 0'),
    ('fractional appears_after', ('objects', 3, 'appears_after'), 4.5,
     'objects[3].appears_after: expected an integer'),
    ('disappears before it appears', ('objects', 3, 'disappears_after'), 0,
     'objects[3].disappears_after: must be >= 1'),
    ('disappears when it appears', ('objects', 3, 'disappears_after'), 45,
     'objects[3].disappears_after: must be greater than appears_after (45)'),
    ('fractional disappears_after', ('objects', 3, 'disappears_after'), 50.5,
     'objects[3].disappears_after: expected an integer'),
    ('drift without a start', ('objects', 0, 'drift'), {'colour': [0.01, 0.0, 0.0]},
     'objects[0].drift.after: missing required key'),
    ('drift that changes nothing', ('objects', 0, 'drift'), {'after': 5, 'size': 0},
     'objects[0].drift: names no change'),
    ('drift that ends before it starts', ('objects', 0, 'drift'),
     {'after': 5, 'until': 5, 'size': 0.01}, 'objects[0].drift.until: must be greater than'),
    ('drift too fast', ('objects', 0, 'drift'), {'after': 0, 'colour': [0.2, 0.0, 0.0]},
     'objects[0].drift.colour[0]: must be <= 0.1'),
    ('drift colour of two channels', ('objects', 0, 'drift'), {'after': 0, 'colour': [0.1, 0]},
     'objects[0].drift.colour: expected a list of 3 numbers'),
    ('unknown drift key', ('objects', 0, 'drift'), {'after': 0, 'size': 0.01, 'hue': 1},
     'objects[0].drift.hue: unknown key'),
    ('zero weight', ('objects', 4, 'weight'), 0, 'objects[4].weight: must be > 0'),
    ('weight not a number', ('objects', 4, 'weight'), 'rare',
     'objects[4].weight: expected a number'),
    ('labelled not a bool', ('objects', 3, 'labelled'), 'no',
     'objects[3].labelled: expected true or false'),
    ('probability above 1', ('world', 'anomalies', 'probability'), 1.5,
     'world.anomalies.probability: must be <= 1.0'),
    ('gain min > max', ('world', 'anomalies', 'colour_gain'), [1.4, 0.6],
     'world.anomalies.colour_gain: min 1.4 > max 0.6'),
    ('negative gain', ('world', 'anomalies', 'colour_gain'), [-0.1, 1.0],
     'world.anomalies.colour_gain[0]: must be >= 0'),
    ('anomaly without a kind', ('world', 'anomalies'), {'probability': 0.1},
     'world.anomalies: names no anomaly kind'),
    ('unknown anomaly key', ('world', 'anomalies', 'blur'), 2,
     'world.anomalies.blur: unknown key'),
    ('unknown new category', ('evaluation', 'new_categories'), ['pear'],
     "evaluation.new_categories[0]: unknown category 'pear'"),
    ('new category the teacher names', ('evaluation', 'new_categories'), ['orange', 'apple'],
     "evaluation.new_categories[1]: category 'apple' is never named by the teacher"),
    ('unknown distractor', ('evaluation', 'distractors'), ['rock'],
     "evaluation.distractors[0]: unknown object 'rock'"),
    ('distractor of a new category', ('evaluation', 'distractors'), ['orange'],
     "evaluation.distractors[0]: object 'orange' is noise"),
    ('duplicate distractors', ('evaluation', 'distractors'), ['clutter', 'clutter'],
     "evaluation.distractors: duplicate names ['clutter']"),
    ('unknown evaluation key', ('evaluation', 'novel'), [], 'evaluation.novel: unknown key'),
]


@pytest.mark.parametrize('problem, path, value, expected', BAD, ids=[b[0] for b in BAD])
def test_bad_open_world_keys_name_file_and_key(tmp_path, problem, path, value, expected):
    assert_refused(tmp_path, set_field(base_scenario(), path, value), expected)


def test_a_world_with_nothing_to_draw_at_the_start_is_refused(tmp_path):
    data = base_scenario()
    for item in data['objects']:
        item['appears_after'] = 3
    with pytest.raises(ScenarioError, match='objects: no object has appears_after 0'):
        load_scenario(write_scenario(tmp_path, data))


def test_a_world_where_everything_has_disappeared_is_refused(tmp_path):
    data = base_scenario()
    for item in data['objects']:
        if not item.get('appears_after'):
            item['disappears_after'] = 10
    with pytest.raises(ScenarioError, match='no object is offered once 10 episodes'):
        load_scenario(write_scenario(tmp_path, data))


def test_an_object_that_stops_appearing_is_no_longer_drawn(scenario):
    """disappears_after: random draws offer the object from appears_after up to (not
    including) disappears_after presented episodes; a named placement still presents it."""
    late = _late_after(scenario, 100)     # only the known objects within these 41 episodes
    spec = dataclasses.replace(late, objects=tuple(
        dataclasses.replace(o, disappears_after=8) if o.name == 'apple' else o
        for o in late.objects))
    rng = np.random.default_rng(0)
    assert 'apple' in {draw_object(spec.objects, 7, rng).name for _ in range(200)}
    assert 'apple' not in {draw_object(spec.objects, 8, rng).name for _ in range(200)}
    with World(spec, 4) as world:
        names = [world.place_object().object_name for _ in range(40)]
        assert 'apple' in names[:8] and 'apple' not in names[8:]
        assert world.place_object('apple').object_name == 'apple'


def test_anomalies_and_evaluation_lists_are_optional(tmp_path):
    data = base_scenario()
    del data['world']['anomalies'], data['evaluation']['new_categories']
    del data['evaluation']['distractors']
    loaded = load_scenario(write_scenario(tmp_path, data))
    assert loaded.world.anomalies.probability == 0.0
    assert loaded.evaluation.new_categories == loaded.evaluation.distractors == ()


# -- random draws --------------------------------------------------------------------------------


def test_existing_scenarios_draw_the_same_objects_as_before():
    """Recorded with the world before the open-world keys existed: results must not change."""
    expected = {
        ('feature_adaptation', 1): (
            ['cup', 'cup', 'apple', 'cup', 'bottle', 'cup', 'bottle', 'banana', 'apple',
             'banana', 'bottle', 'bottle'],
            0.1090538351286058, (0.20109806620321374, 0.7398857386436474, 0.48949897792284924)),
        ('feature_adaptation', 7): (
            ['bottle', 'apple', 'cup', 'cup', 'cup', 'bottle', 'banana', 'bottle', 'bottle',
             'bottle', 'bottle', 'bottle'],
            0.3763429306736892, (0.3224150911799242, 0.6967981014591316, 0.34748949538957014)),
        ('feature_adaptation_texture', 3): (
            ['soap', 'soap', 'placemat', 'tile', 'tile', 'placemat', 'sponge', 'tile',
             'placemat', 'tile', 'placemat', 'placemat'],
            0.13538346746360808, (0.47268824830647543, 0.5402265148931064, 0.3951887842523689)),
    }
    for (name, seed), (names, mass, rgb) in expected.items():
        with World(load_scenario(name), seed) as world:
            truths = [world.place_object() for _ in range(len(names))]
        assert [t.object_name for t in truths] == names, (name, seed)
        assert truths[-1].instance.mass == mass and truths[-1].instance.rgb == rgb
        assert all(t.anomaly == '' and t.revisit_of == '' for t in truths)


def test_equal_weights_draw_like_the_uniform_draw(scenario):
    known = tuple(o for o in scenario.objects if not o.appears_after)
    for seed in range(20):
        drawn = draw_object(known, 0, np.random.default_rng([seed, 1, 0]))
        index = int(np.random.default_rng([seed, 1, 0]).integers(len(known)))
        assert drawn is known[index]


def test_weights_set_the_draw_frequencies(scenario):
    rng = np.random.default_rng(0)
    counts = collections.Counter(draw_object(scenario.objects, 45, rng).name
                                 for _ in range(8000))
    total = sum(o.weight for o in scenario.objects)
    for spec in scenario.objects:
        assert counts[spec.name] / 8000 == pytest.approx(spec.weight / total, abs=0.02)
    assert counts['clutter'] < 0.5 * counts['orange']
    early = collections.Counter(draw_object(scenario.objects, 44, rng).name
                                for _ in range(3000))
    assert set(early) == {'apple', 'banana', 'cup'}
    with pytest.raises(ValueError, match='no object'):
        draw_object(tuple(o for o in scenario.objects if o.appears_after), 0, rng)


def test_late_objects_appear_only_after_their_episode_count(scenario):
    spec = _late_after(scenario, 6)
    with World(spec, 11) as world:
        early = [world.place_object().object_name for _ in range(6)]
        assert not set(early) & set(LATE)
        late = [world.place_object().object_name for _ in range(40)]
        assert {'orange', 'clutter'} <= set(late)
        # A reset starts a new session: the count starts again.
        world.reset(12)
        assert not {world.place_object().object_name for _ in range(6)} & set(LATE)
        world.reset(13)
        # Named placements ignore appears_after, but count as presented episodes.
        assert world.place_object('orange').object_name == 'orange'
        for _ in range(5):
            world.place_object('apple')
        assert {'orange', 'clutter'} & {world.place_object().object_name for _ in range(30)}


# -- labels, revisits, anomalies ---------------------------------------------------------------


def test_the_teacher_does_not_label_unlabelled_objects(scenario):
    with World(scenario, 2) as world:
        for name in scenario.object_names:
            truth = world.place_object(name)
            assert truth.category == name
            assert world.label(truth.episode_id) == ('' if name in LATE else name)
        with pytest.raises(ValueError, match='unknown episode'):
            world.label('nope')


def test_a_revisit_presents_the_same_instance_in_a_new_pose(scenario):
    with World(_quiet(scenario, probability=0.0), 4) as world:
        first = world.place_object('clutter')
        first_rgb, _ = world.render()
        world.place_object('banana')
        again = world.place_object(revisit=first.episode_id)
        rgb, _ = world.render()
        twice = world.place_object('clutter', revisit=again.episode_id)
        with pytest.raises(ValueError, match='unknown episode'):
            world.place_object(revisit='nope')
        with pytest.raises(ValueError, match="not 'apple'"):
            world.place_object('apple', revisit=first.episode_id)
        assert world.episode_id == twice.episode_id
        after = world.place_object()
    assert again.object_name == first.object_name and again.category == first.category
    assert again.revisit_of == first.episode_id and first.revisit_of == ''
    assert twice.revisit_of == again.episode_id
    assert len({first.episode_id, again.episode_id, twice.episode_id}) == 3
    for field in ('shape', 'dimensions', 'mass', 'rgb', 'texture_pattern', 'texture_contrast',
                  'texture_frequency', 'texture_variant'):
        assert getattr(again.instance, field) == getattr(first.instance, field), field
        assert getattr(twice.instance, field) == getattr(first.instance, field), field
    for field in ('x', 'y', 'yaw'):
        assert getattr(again.instance, field) != getattr(first.instance, field), field
    assert again.rest_position != first.rest_position
    assert not np.array_equal(rgb, first_rgb)
    # Refused revisits do not use up an episode.
    assert int(after.episode_id[-5:]) == int(twice.episode_id[-5:]) + 1


def test_a_revisit_redraws_the_orientation(scenario):
    spec = scenario.object('cup')
    tipped = dataclasses.replace(spec, orientations=(
        dataclasses.replace(spec.orientations[0], probability=0.5),
        dataclasses.replace(spec.orientations[0], name='on_side', probability=0.5,
                            rpy=(90.0, 0.0, 0.0))))
    objects = tuple(tipped if o.name == 'cup' else o for o in scenario.objects)
    with World(dataclasses.replace(scenario, objects=objects), 5) as world:
        first = world.place_object('cup')
        seen = {world.place_object(revisit=first.episode_id).instance.orientation
                for _ in range(12)}
    assert seen == {'upright', 'on_side'}


def test_colour_cast_on_the_first_render_only(scenario):
    cast = _quiet(scenario, probability=1.0)
    clean = _quiet(scenario, probability=0.0)
    with World(cast, 6) as world, World(clean, 6) as reference, World(cast, 6) as twin:
        for _ in range(3):
            truth = world.place_object()
            other = reference.place_object()
            assert twin.place_object() == truth  # deterministic per seed
            # The anomaly has its own random stream: the episodes are the same as without.
            assert truth.instance == other.instance and other.anomaly == ''
            assert truth.anomaly == COLOUR_CAST
            low, high = cast.world.anomalies.colour_gain
            assert all(low <= g <= high for g in truth.colour_gain)
            assert truth.colour_gain != (1.0, 1.0, 1.0)
            first, second = world.render()[0], world.render()[0]
            normal = reference.render()[0]
            expected = np.clip(np.rint(normal * np.asarray(truth.colour_gain)), 0, 255)
            assert np.array_equal(first, expected.astype(np.uint8))
            assert not np.array_equal(first, normal)
            assert np.array_equal(second, normal)
            for each in (world, reference, twin):  # a re-observation is normal too
                each.step(cast.world.physics.observe_steps)
            assert np.array_equal(world.render()[0], reference.render()[0])
            assert world.truth(truth.episode_id).anomaly == COLOUR_CAST


def _at_border(mask) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def _mask(world: World, rgb, depth):
    _, _, fx, fy, cx, cy = world.camera_intrinsics()
    return segment_object(rgb, depth, Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy)).mask


@pytest.mark.parametrize('kind, amount', [(OCCLUSION, (0.4, 0.5)), (PARTIAL_VIEW, (0.4, 0.5)),
                                          (MOTION_BLUR, (0.04, 0.05))])
def test_every_anomaly_kind_on_the_first_render_only(scenario, kind, amount):
    """An occlusion puts a plate nearer than the object over part of it, a partial view cuts
    the object at an image border, motion blur smears it; the next render is normal, and the
    episodes are the ones the world gives without anomalies."""
    odd = _quiet(scenario, probability=1.0, colour_gain=None, **{kind: amount})
    clean = _quiet(scenario, probability=0.0)
    assert odd.world.anomalies.kinds == (kind,)
    with World(odd, 6) as world, World(clean, 6) as reference, World(odd, 6) as twin:
        for _ in range(3):
            truth = world.place_object()
            other = reference.place_object()
            assert twin.place_object() == truth
            assert truth.instance == other.instance and truth.anomaly == kind
            assert amount[0] <= truth.anomaly_amount <= amount[1]
            first, first_depth = world.render()
            again = world.render()
            normal, normal_depth = reference.render()
            assert np.array_equal(twin.render()[0], first)           # reproducible
            assert np.array_equal(again[0], normal) and np.array_equal(again[1], normal_depth)
            mask, seen = _mask(world, first, first_depth), _mask(reference, normal, normal_depth)
            if kind == OCCLUSION:   # something much nearer than the object's top
                assert first_depth.min() < normal_depth.min() - 0.05
            elif kind == PARTIAL_VIEW:   # the object reaches a border it did not reach
                assert _at_border(mask) and not _at_border(seen)
                assert mask.sum() < seen.sum()
            else:     # smeared over a larger area, and no longer the same colours
                assert not np.array_equal(first, normal)
                assert (first != normal).any(axis=2).sum() > 0.5 * seen.sum()


def test_an_evaluator_can_ask_for_an_anomaly_or_for_none(scenario):
    """place_object(anomaly=kind) gives that anomaly (amount in the world's range), 'none' a
    normal first frame set; the objects and poses are the ones drawn without the request, so
    the draws after it are too; a kind the world does not draw is refused before anything
    changes."""
    every = _quiet(scenario, probability=0.5, occlusion=(0.3, 0.4), partial_view=(0.3, 0.4))
    with World(every, 3) as world, World(every, 3) as reference:
        for kind in (OCCLUSION, PARTIAL_VIEW, COLOUR_CAST, NO_ANOMALY, OCCLUSION):
            forced = world.place_object('apple', anomaly=kind)
            drawn = reference.place_object('apple')
            assert forced.instance == drawn.instance and forced.episode_id == drawn.episode_id
            assert forced.anomaly == ('' if kind == NO_ANOMALY else kind)
            if kind in (OCCLUSION, PARTIAL_VIEW):
                assert 0.3 <= forced.anomaly_amount <= 0.4
        seq = world.episode_id
        with pytest.raises(ValueError, match='motion_blur'):
            world.place_object('apple', anomaly=MOTION_BLUR)
        with pytest.raises(ValueError, match='smudge'):
            world.place_object(anomaly='smudge')
        assert world.episode_id == seq
        assert world.place_object() == reference.place_object()
    with World(_quiet(scenario, probability=0.0), 3) as calm:
        assert calm.anomaly_kinds == ()
        with pytest.raises(ValueError, match='colour_cast'):
            calm.place_object(anomaly=COLOUR_CAST)
        assert calm.place_object(anomaly=NO_ANOMALY).anomaly == ''


def test_bad_anomaly_keys_are_refused(tmp_path):
    for value, expected in (
            ({'probability': 0.1, 'occlusion': [0.0, 0.5]}, 'world.anomalies.occlusion[0]'),
            ({'probability': 0.1, 'partial_view': [0.5, 1.0]},
             'world.anomalies.partial_view[1]'),
            ({'probability': 0.1, 'motion_blur': [-0.01, 0.02]},
             'world.anomalies.motion_blur[0]'),
            ({'probability': 0.1, 'motion_blur': [0.05, 0.02]}, 'min 0.05 > max 0.02'),
            ({'probability': 0.1, 'smudge': [0.1, 0.2]}, 'world.anomalies.smudge: unknown key')):
        data = base_scenario()
        data['world']['anomalies'] = value
        assert_refused(tmp_path, data, expected)


def test_anomalies_are_rare_and_reproducible(scenario):
    with World(scenario, 8) as one, World(scenario, 8) as two:
        a = [one.place_object('apple').anomaly for _ in range(40)]
        b = [two.place_object('apple').anomaly for _ in range(40)]
    assert a == b and set(a) <= {'', COLOUR_CAST}
    assert a.count(COLOUR_CAST) <= 10


# -- sim_node ------------------------------------------------------------------------------------


@pytest.fixture
def open_sim(ros_graph):
    return start_sim(ros_graph, 'output_adaptation')


def _place(probe: Probe, ros_graph, **request) -> PlaceObject.Response:
    """Call PlaceObject and wait for the frame set (and the label, if the response says so)."""
    counts = {k: len(v) for k, v in probe.got.items()}
    response = ros_graph.call(probe.place, PlaceObject.Request(**request))
    assert response.success, response.message
    keys = [*SENSORS, 'episode'] + (['label'] if response.labelled else [])
    assert ros_graph.spin_until(lambda: all(len(probe.got[k]) > counts[k] for k in keys),
                                10.0), 'frame missing'
    return response


def test_node_labels_known_objects_only_and_answers_revisits(open_sim, ros_graph):
    node, probe = open_sim
    apple = _place(probe, ros_graph, object_name='apple', provide_label=True)
    assert apple.labelled and probe.got['episode'][-1].labelled
    label = probe.got['label'][-1]
    assert (label.episode_id, label.label) == (apple.episode_id, 'apple')
    assert label.source == LabelFeedback.SOURCE_TEACHER
    assert stamp_to_ns(label.header.stamp) == stamp_to_ns(apple.stamp)

    labels = len(probe.got['label'])
    orange = _place(probe, ros_graph, object_name='orange', provide_label=True)
    unasked = _place(probe, ros_graph, object_name='apple', provide_label=False)
    assert not orange.labelled and not unasked.labelled
    assert probe.got['episode'][-1].episode_id == unasked.episode_id
    assert not probe.got['episode'][-1].labelled
    ros_graph.spin_for(0.3)
    assert len(probe.got['label']) == labels

    again = _place(probe, ros_graph, revisit_episode_id=orange.episode_id, provide_label=True)
    assert not again.labelled and again.episode_id not in (orange.episode_id, '')
    assert orange.episode_id in again.message
    truth = ros_graph.call(probe.truth, EpisodeTruth.Request(episode_id=again.episode_id))
    assert truth.success and truth.object_name == 'orange' and truth.category == 'orange'
    assert truth.revisit_of == orange.episode_id
    assert truth.anomaly == node.world.truth(again.episode_id).anomaly
    first = ros_graph.call(probe.truth, EpisodeTruth.Request(episode_id=apple.episode_id))
    assert first.revisit_of == ''

    bad = ros_graph.call(probe.place, PlaceObject.Request(revisit_episode_id='nope'))
    assert not bad.success and 'nope' in bad.message and not bad.labelled
    assert node.world.episode_id == again.episode_id


def test_node_reports_the_anomaly_of_an_episode(ros_graph):
    node, probe = start_sim(ros_graph, 'output_adaptation')
    world = node.world
    # Force an anomaly on every episode of this node's world (a test-only shortcut).
    world.scenario = _quiet(world.scenario, probability=1.0)
    placed = _place(probe, ros_graph, object_name='cup')
    truth = ros_graph.call(probe.truth, EpisodeTruth.Request(episode_id=placed.episode_id))
    assert truth.success and truth.anomaly == COLOUR_CAST and truth.revisit_of == ''


def test_node_forces_an_anomaly_when_asked_and_refuses_a_kind_it_does_not_draw(open_sim,
                                                                              ros_graph):
    node, probe = open_sim
    placed = _place(probe, ros_graph, object_name='cup', anomaly=COLOUR_CAST)
    truth = ros_graph.call(probe.truth, EpisodeTruth.Request(episode_id=placed.episode_id))
    assert truth.success and truth.anomaly == COLOUR_CAST
    bad = ros_graph.call(probe.place, PlaceObject.Request(object_name='cup',
                                                          anomaly='occlusion'))
    assert not bad.success and 'occlusion' in bad.message
    assert node.world.episode_id == placed.episode_id


def test_a_drifting_object_changes_from_after_to_until_and_nothing_else_does():
    """drift: the apples' mean colour moves by drift.colour per presented episode from the
    60th to the 100th, then stays; the draws are the same as without the drift (the other
    objects, poses and sizes do not move), and a revisit shows the instance as it was."""
    drifting = load_scenario('drift')
    apple = drifting.object('apple')
    assert (apple.drift.after, apple.drift.until) == (60, 100)
    still = dataclasses.replace(drifting, objects=tuple(
        dataclasses.replace(o, drift=type(o.drift)()) for o in drifting.objects))
    with World(drifting, seed=4) as world, World(still, seed=4) as control:
        shift = np.asarray(apple.drift.colour)
        for presented in range(120):
            moved, kept = world.place_object(), control.place_object()
            assert moved.object_name == kept.object_name
            assert moved.instance.dimensions == kept.instance.dimensions
            steps = min(max(presented - 60, 0), 40)
            if moved.object_name != 'apple' or steps == 0:
                assert moved.instance == kept.instance
                continue
            expected = np.clip(np.clip(np.asarray(apple.colour.rgb) + steps * shift, 0, 1)
                               + np.asarray(kept.instance.rgb) - np.asarray(apple.colour.rgb),
                               0, 1)
            assert np.allclose(moved.instance.rgb, expected, atol=1e-9)
            if presented >= 105:   # long after the drift stopped: the instance as it was
                again = world.place_object(revisit=moved.episode_id)
                assert again.instance.rgb == moved.instance.rgb and steps == 40
                break
        else:
            pytest.fail('no apple after the drift')


# -- the worlds of a world that stays open --------------------------------------------------------


def _look(obj) -> tuple:
    """What tells a kind apart: shape, the orientations it lies in, its size range, its colour."""
    return obj.shape, tuple(o.name for o in obj.orientations), obj.dimensions, obj.colour.rgb


def test_the_two_kinds_world_brings_a_second_kind_unlike_the_rest_after_the_first():
    world = load_scenario('output_adaptation_two_kinds')
    objects = {o.name: o for o in world.objects}
    assert world.evaluation.new_categories == ('orange', 'bottle')
    assert (objects['orange'].appears_after, objects['bottle'].appears_after) == (45, 65)
    assert not objects['orange'].labelled and not objects['bottle'].labelled
    bottle = objects['bottle']
    for name in ('apple', 'banana', 'cup', 'orange'):
        other = objects[name]
        assert bottle.shape != other.shape or _look(bottle)[1] != _look(other)[1], name
        assert bottle.colour.rgb != other.colour.rgb and bottle.dimensions != other.dimensions
    with World(world, 5) as sim:
        drawn = [sim.place_object().object_name for _ in range(110)]
    assert 'bottle' not in drawn[:65] and 'orange' not in drawn[:45]
    assert drawn[65:].count('bottle') >= 5 and 'orange' in drawn[45:65]


def test_the_look_alike_world_has_every_anomaly_and_a_new_kind_in_a_known_colour():
    world = load_scenario('output_adaptation_lookalike')
    objects = {o.name: o for o in world.objects}
    anomalies = world.world.anomalies
    assert anomalies.probability == pytest.approx(0.18)
    assert None not in (anomalies.colour_gain, anomalies.occlusion, anomalies.partial_view,
                        anomalies.motion_blur)
    assert world.evaluation.new_categories == ('domino',)
    domino = objects['domino']
    assert domino.colour.rgb == objects['apple'].colour.rgb and not domino.labelled
    assert all(domino.shape != objects[n].shape for n in ('apple', 'banana', 'cup'))
