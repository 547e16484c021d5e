"""The outputs branch's consolidation of a group (no ROS): strays leave, poses stay."""

import dataclasses

import numpy as np

from tli_common.features import FeatureSet
from tli_thinking import loop
from tli_thinking.categories import find_groups, Group
from tli_thinking.evidence_preferences import ThinkingMemory
from tli_thinking.objects import LearningObjectSet, ModelRecord
from tli_thinking.outputs import OutputsEvaluation


class QuietPort:
    def publish(self, record):
        pass

    def log(self, level, text):
        pass


def _fs(name, f, g, label=''):
    return FeatureSet(name, 0, {'f': np.array([f]), 'g': np.array([g])}, label)


def _setup():
    """A kind seen in two poses (8 instances lying at g = +20, 4 of them also standing at
    g = -20: their other views), one stray beside the first pose, known categories near 0."""
    rng = np.random.default_rng(3)
    known = [_fs(f'k{i}', rng.normal(0.0, 1.0), rng.normal(0.0, 1.0) + 3.0 * (i % 2),
                 'ab'[i % 2]) for i in range(30)]
    lying = [_fs(f'l{i}', 20.0 + rng.normal(0.0, 0.3), 20.0 + rng.normal(0.0, 0.3))
             for i in range(8)]
    standing = [_fs(f's{i}', 20.0 + rng.normal(0.0, 0.3), -20.0 + rng.normal(0.0, 0.3))
                for i in range(4)]
    stray = _fs('x-stray', 20.0, 28.0)
    kept = {s.episode_id: s for s in lying + standing + [stray]}
    objects = LearningObjectSet(revision=1, input_features=('f', 'g'), outputs=('a', 'b'),
                                model=ModelRecord('m1', 'random_forest', ('f', 'g'),
                                                  ('a', 'b')))
    core = loop.ThinkingCore(loop.Config(initial_features=('f', 'g'), seed=1), QuietPort(),
                             ThinkingMemory(), objects)
    core.views = {f's{i}': f'l{i}' for i in range(4)}
    ev = OutputsEvaluation(known, dict(kept), set(kept), set(kept))
    return core, kept, ev


def test_a_group_of_two_poses_keeps_both_and_loses_its_stray():
    core, kept, ev = _setup()
    outputs = core.outputs
    model = outputs._model_space(kept, ev)
    lying = tuple(sorted(e for e in kept if e.startswith('l')) + ['x-stray'])
    standing = tuple(sorted(e for e in kept if e.startswith('s')))
    group = Group('g', tuple(sorted(kept)), tuple(sorted(set(kept) - set(standing))), 1.0, 2,
                  1.0, 1.0, poses=(lying, standing))
    consolidated = outputs._consolidate(group, kept, ev, ('f',), model, seed=0)
    assert set(consolidated.members) == set(kept) - {'x-stray'}
    assert {frozenset(p) for p in consolidated.poses} == {frozenset(lying) - {'x-stray'},
                                                          frozenset(standing)}
    # judged as one pose, the standing views would be strays of the lying ones' median
    whole = outputs._consolidate(dataclasses.replace(group, poses=()), kept, ev, ('f',),
                                 model, seed=0)
    assert set(whole.members) == set(lying) - {'x-stray'}


def test_find_groups_gives_the_poses_it_linked():
    core, kept, ev = _setup()
    names = ['f', 'g']
    pool = {e: s.vector(names) for e, s in kept.items() if e != 'x-stray'}
    criteria = dataclasses.replace(core.config.category, link_share=0.25)
    groups = find_groups(pool, np.vstack([s.vector(names) for s in ev.known]),
                         [s.label for s in ev.known], core.outputs.views, {}, criteria, seed=0)
    assert len(groups) == 1
    assert sorted(map(len, groups[0].poses)) == [4, 8]
    assert sorted(e for p in groups[0].poses for e in p) == sorted(groups[0].members)
    unlinked = find_groups(pool, np.vstack([s.vector(names) for s in ev.known]),
                           [s.label for s in ev.known], core.outputs.views, {},
                           dataclasses.replace(criteria, link_share=0.0), seed=0)
    assert all(g.poses == () for g in unlinked)
