"""Reading the lamp display from DeviceWorld renders (the reader itself knows no simulator)."""

import dataclasses

import numpy as np
import pytest

from tli_perception.display import read_display
from tli_sim.device import load_device_scenario
from tli_sim.device_world import DeviceWorld

DEVICES = ('washing_machine', 'washing_machine_reordered')


def _renders(name: str) -> dict:
    """Renders of one device: with the arm clear in each state, and with the arm in front."""
    scenario = load_device_scenario(name)
    misses = dataclasses.replace(scenario.world.misses, probability=0.0)
    scenario = dataclasses.replace(scenario, world=dataclasses.replace(scenario.world,
                                                                       misses=misses))
    out = {}
    with DeviceWorld(scenario) as world:
        out['description'] = world.description()
        out['modes'] = scenario.device.behaviour.modes
        out['home'] = world.render()[0]

        def look(key: str) -> None:
            world.run('observe')
            world.run('wait')
            out[key] = world.render()[0]

        look('off')
        world.run('press:power')
        look('default')
        world.run('press:program')
        out['pressing'] = world.render()[0]       # the arm is still in front of the display
        look('one_select')
        world.run('press:start')
        look('running')
        world.run('press:power')
        look('off_again')
    return out


@pytest.fixture(scope='module', params=DEVICES)
def renders(request) -> dict:
    return _renders(request.param)


def _read(renders: dict, image: np.ndarray):
    d = renders['description']
    return read_display(image, d.indicator_labels, d.indicator_rows)


def test_every_state_reads_right(renders):
    modes = renders['modes']
    expected = {'off': (), 'default': (modes[0],), 'one_select': (modes[1],),
                'running': (modes[1], 'running'), 'off_again': ()}
    labels = renders['description'].indicator_labels
    for key, lit in expected.items():
        reading = _read(renders, renders[key])
        assert reading.valid, (key, reading.message)
        assert set(reading.lit_labels) == set(lit), (key, reading.message)
        assert reading.lit_labels == tuple(x for x in labels if x in lit)
        assert len(reading.lit) == len(reading.brightness) == len(labels)
        for on, brightness in zip(reading.lit, reading.brightness):
            assert (brightness > 0.5) if on else (brightness < 0.35)


def test_the_arm_in_front_of_the_display_makes_the_reading_invalid(renders):
    for key in ('pressing', 'home'):
        reading = _read(renders, renders[key])
        assert not reading.valid, key
        assert reading.lit == () and reading.lit_labels == ()
        assert 'the legend has 6 in rows' in reading.message or 'cut or merged' in \
            reading.message


def test_a_painted_over_lamp_makes_the_reading_invalid(renders):
    image = renders['default'].copy()
    reading = _read(renders, image)
    assert reading.valid
    # paint the panel's colour over the left half of the display: lamps vanish
    height, width, _ = image.shape
    panel = image[2, width // 2].copy()
    image[:, : width // 2] = panel
    reading = _read(renders, image)
    assert not reading.valid and 'found' in reading.message
    # a dark smear across one lamp row merges its lamps into one ragged blob
    image = renders['default'].copy()
    rows = np.nonzero((image.max(axis=2) < 60).any(axis=1))[0]
    image[rows[0]:rows[0] + 2, :] = 30
    assert not _read(renders, image).valid


def test_a_legend_that_does_not_fit_is_invalid(renders):
    d = renders['description']
    image = renders['running']
    labels = (*d.indicator_labels, 'eco')
    reading = read_display(image, labels, (*d.indicator_rows[:-1], d.indicator_rows[-1] + 1))
    assert not reading.valid
    assert reading.message.startswith('found 6 lamps in 2 rows')
    reading = read_display(image, d.indicator_labels, (sum(d.indicator_rows),))
    assert not reading.valid
    with pytest.raises(ValueError, match='do not fill rows'):
        read_display(image, d.indicator_labels[:-1], d.indicator_rows)


def test_an_empty_panel_has_no_lamps():
    image = np.full((120, 160, 3), 190, dtype=np.uint8)
    reading = read_display(image, ('a', 'b'), (2,))
    assert not reading.valid and reading.message.startswith('found no lamps')
    image[50:56, 40:50] = (20, 240, 40)
    image[50:56, 70:80] = (40, 40, 40)
    reading = read_display(image, ('a', 'b'), (2,))
    assert reading.valid and reading.lit == (True, False) and reading.lit_labels == ('a',)
