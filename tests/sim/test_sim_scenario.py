"""Scenario loader: the shipped files load; every kind of bad file names the file and the key."""


import pytest

from tli_sim.scenario import (available_scenarios, load_scenario, parse_scenario, Scenario,
                              ScenarioError)
from scenario_helpers import (assert_refused, base_scenario, DELETE, SCENARIO_DIR,  # noqa: E402
                              set_field, write_scenario)

SHIPPED = sorted(p.stem for p in SCENARIO_DIR.glob('*.yaml'))






def test_the_experiment_scenarios_are_shipped():
    assert {'feature_adaptation', 'feature_adaptation_texture', 'output_adaptation'} <= \
        set(SHIPPED)
    assert set(SHIPPED) <= set(available_scenarios())


@pytest.mark.parametrize('name', SHIPPED)
def test_shipped_scenario_loads_by_name_and_by_path(name):
    by_name = load_scenario(name)
    by_path = load_scenario(SCENARIO_DIR / f'{name}.yaml')
    assert isinstance(by_name, Scenario) and by_name == by_path
    assert by_name.name == name
    assert set(by_name.perception.initial_features) <= set(by_name.perception.offered_features)
    assert set(by_name.evaluation.useful_features) <= set(by_name.perception.offered_features)
    assert not set(by_name.evaluation.useful_features) & set(by_name.perception.initial_features)
    assert by_name.protocol.rounds == 30
    if name.startswith('feature_adaptation'):  # experiment 1; experiment 2: test_open_world.py
        assert len(by_name.categories) == 4
        protocol = by_name.protocol
        assert (protocol.train_per_round, protocol.test_per_round, protocol.evidence_batch) == \
            (40, 60, 40)


def test_experiment_one_is_the_colour_world_and_the_variant_the_texture_world():
    colour = load_scenario('feature_adaptation')
    texture = load_scenario('feature_adaptation_texture')
    assert sorted(colour.categories) == ['apple', 'banana', 'bottle', 'cup']
    assert colour.perception.initial_features == ('shape', 'size')
    assert set(colour.perception.offered_features) == {'shape', 'size', 'colour', 'texture',
                                                       'position', 'weight'}
    assert colour.evaluation.useful_features == ('colour',)
    assert texture.evaluation.useful_features == ('texture',)
    assert not set(colour.categories) & set(texture.categories)
    # Uninformative features have one distribution for every object.
    for scenario, same in ((colour, ('texture', 'mass', 'placement')),
                           (texture, ('colour', 'mass', 'placement'))):
        for attribute in same:
            assert len({getattr(o, attribute) for o in scenario.objects}) == 1, attribute
    assert len({o.colour for o in colour.objects}) == 4
    assert len({o.texture for o in texture.objects}) == 4


def test_scenario_is_frozen():
    scenario = load_scenario('feature_adaptation')
    with pytest.raises(AttributeError):
        scenario.seed = 3





BAD = [
    # (what is wrong, key path to change, new value, expected text in the message)
    ('missing key', ('world', 'camera', 'fov'), DELETE, 'world.camera.fov: missing'),
    ('missing section', ('protocol',), DELETE, 'protocol: missing'),
    ('wrong type', ('world', 'camera', 'width'), 'wide', 'world.camera.width: expected an int'),
    ('bool as number', ('world', 'physics', 'time_step'), True, 'world.physics.time_step'),
    ('negative size', ('world', 'scale', 'half_extents'), [0.1, -0.1, 0.01],
     'world.scale.half_extents[1]: must be > 0'),
    ('negative radius', ('objects', 1, 'dimensions', 'radius'), [-0.01, 0.02],
     'objects[1].dimensions.radius[0]: must be > 0'),
    ('unknown shape', ('objects', 2, 'shape'), 'torus', "objects[2].shape: unknown value 'torus'"),
    ('empty object list', ('objects',), [], 'objects: must list at least one object'),
    ('min > max', ('objects', 2, 'mass'), [0.5, 0.3], 'objects[2].mass: min 0.5 > max 0.3'),
    ('unknown key', ('world', 'camera', 'zoom'), 2, 'world.camera.zoom: unknown key'),
    ('shape without its dimension', ('objects', 0, 'dimensions'), {'radius': [0.02, 0.03]},
     'objects[0].dimensions.length: missing'),
    ('initial not offered', ('perception', 'initial_features'), ['shape', 'smell'],
     "perception.initial_features: ['smell'] not in offered_features"),
    ('probabilities', ('objects', 0, 'orientations'),
     [{'name': 'a', 'probability': 0.5}, {'name': 'b', 'probability': 0.3}],
     'objects[0].orientations: probabilities sum to 0.8'),
    ('placement off the scale', ('objects', 3, 'placement', 'x'), [-0.5, 0.0],
     'objects[3].placement.x: [-0.5, 0.0] leaves the scale'),
    ('near beyond far', ('world', 'camera', 'near'), 5.0, 'world.camera.near: near 5.0'),
    ('useful not offered', ('evaluation', 'useful_features'), ['smell'],
     'evaluation.useful_features'),
    ('zero rounds', ('protocol', 'rounds'), 0, 'protocol.rounds: must be >= 1'),
    ('duplicate names', ('objects', 1, 'name'), 'banana', "duplicate object names ['banana']"),
    ('unknown pattern', ('objects', 0, 'texture', 'pattern'), 'dots',
     "objects[0].texture.pattern: unknown value 'dots'"),
]


@pytest.mark.parametrize('problem, path, value, expected', BAD, ids=[b[0] for b in BAD])
def test_bad_file_names_file_and_key(tmp_path, problem, path, value, expected):
    assert_refused(tmp_path, set_field(base_scenario(), path, value), expected)




@pytest.mark.parametrize('text, expected', [
    ('name: [unclosed\n', 'malformed YAML'),
    ('', 'the file is empty'),
    ('- just\n- a list\n', 'expected a mapping'),
])
def test_malformed_yaml_is_a_scenario_error(tmp_path, text, expected):
    broken = write_scenario(tmp_path, text)
    with pytest.raises(ScenarioError, match=expected) as error:
        load_scenario(broken)
    assert str(broken) in str(error.value)


def test_unknown_name_and_missing_file_are_scenario_errors(tmp_path):
    with pytest.raises(ScenarioError, match='no scenario of that name') as error:
        load_scenario('no_such_world')
    assert 'feature_adaptation' in str(error.value)  # the available ones are listed
    with pytest.raises(ScenarioError, match='does not exist'):
        load_scenario(tmp_path / 'absent.yaml')


def test_scenario_error_is_a_value_error():
    with pytest.raises(ValueError):
        parse_scenario('objects: []\n', 'inline')


def test_a_name_the_file_system_refuses_is_a_scenario_error():
    """A 100,000-character name, a NUL byte (what the fuzzer sent SelectWorld): a clear error
    with the name cut short, never an OSError that would end the node's service."""
    from tli_sim.scenario import resolve_scenario

    for bad in ('x' * 100_000, 'x' * 100_000 + '.yaml', 'a\x00b', '/tmp/' + 'y' * 5000):
        with pytest.raises(ScenarioError) as err:
            resolve_scenario(bad)
        assert len(str(err.value)) < 2000
