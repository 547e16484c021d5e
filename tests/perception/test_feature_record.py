"""Perception reads the record's frames exactly as it did when the record was written: the
faster feature path (regions of interest, sampled plane fit) gives the same features (bit for
bit on one CPU, within `feature_record.RTOL` across CPUs) on frames of every shipped world and
on 640x480 and 1280x720 scenes."""

import json
import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parent))

from feature_record import readings, RECORD, same_reading  # noqa: E402


@pytest.fixture(scope='module')
def now_and_then():
    return list(readings()), json.loads(RECORD.read_text(encoding='utf-8'))


def test_the_record_covers_every_shipped_world_and_full_size_frames(now_and_then):
    from tli_sim.scenario import available_scenarios
    _, recorded = now_and_then
    names = {entry['frame'].split('/')[0] for entry in recorded}
    assert set(available_scenarios()) <= names
    assert {'640x480', '1280x720'} <= names


def test_features_are_the_recorded_ones_on_every_frame(now_and_then):
    current, recorded = now_and_then
    assert [e['frame'] for e in current] == [e['frame'] for e in recorded]
    changed_frames = [e['frame'] for e, r in zip(current, recorded) if e['sha256'] != r['sha256']]
    assert not changed_frames, ('these frames are not the recorded ones (the renderer or a '
                                f'world changed; see feature_record.py): {changed_frames}')
    for mode in ('with_reference', 'without_reference'):
        differ = [e['frame'] for e, r in zip(current, recorded)
                  if not same_reading(e[mode], r[mode])]
        assert not differ, f'perception reads these frames differently ({mode}): {differ}'


def test_a_reading_differs_beyond_the_last_bits_or_in_what_it_names():
    then = {'shape': [0.8693042063380829, 0.25], 'size': [0.1]}
    last_bit = {'shape': [0.869304206338083, 0.25], 'size': [0.1]}
    assert same_reading(last_bit, then)
    assert not same_reading({'shape': [0.8693042063380829 * (1 + 1e-9), 0.25], 'size': [0.1]},
                            then)
    assert not same_reading({'shape': [0.8693042063380829], 'size': [0.1]}, then)
    assert not same_reading({'shape': then['shape']}, then)
    assert not same_reading({'error': 'no object'}, then)
    assert same_reading({'error': 'no object'}, {'error': 'no object'})
    assert same_reading({'c': [float('nan')]}, {'c': [float('nan')]})
