"""The thinking core's loop (no ROS) behind a fake port: an in-process world, memory and the
learning core. The ten steps of Algorithm 1 run for the inputs need exactly as in the node."""

import ast
import asyncio
import dataclasses
import inspect

import pytest

from tli_thinking import loop, vocabulary
from tli_thinking.evidence_preferences import ThinkingMemory
from tli_thinking.port import (EvidenceRecord, HOLDOUT, PlanRecord, VerdictRecord)
from tli_thinking.reasoning import VerificationProtocol
from fake_port import FakePort





def _core(port, **config):
    settings = dict(initial_features=('weak',), min_samples=12, evidence_batch=30,
                    holdout_batch=20, verify=VerificationProtocol(repeats=4), open_set=False)
    settings.update(config)
    return loop.ThinkingCore(loop.Config(**settings), port, ThinkingMemory())


def _run(core, situation, cycles=6):
    outcomes = []

    async def go():
        for _ in range(cycles):
            outcome = await core.cycle(situation)
            outcomes.append(outcome)
            if outcome not in (vocabulary.ACCEPTED, vocabulary.REJECTED, vocabulary.COLLECTED):
                break
    asyncio.run(go())
    return outcomes


def test_the_ten_steps_are_named_functions_of_the_core():
    steps = ['evaluate', 'identify_need', 'plan_evidence', 'collect', 'construct_data', 'learn',
             'verify', 'update_object', 'update_knowledge', 'improve_thinking']
    for name in steps:
        assert inspect.isfunction(getattr(loop, name)), name
    imported = {n.module or '' for n in ast.walk(ast.parse(inspect.getsource(loop)))
                if isinstance(n, ast.ImportFrom)}
    assert not any(m.startswith(('rclpy', 'tli_msgs')) for m in imported), imported


def test_no_evidence_is_a_need_the_plan_collects_then_the_useful_input_is_adopted():
    port = FakePort(seed=1)
    core = _core(port)
    outcomes = _run(core, vocabulary.Situation())
    assert outcomes[:3] == [vocabulary.COLLECTED, vocabulary.ACCEPTED, vocabulary.SUFFICIENT]
    plans = [r for r in port.published if isinstance(r, PlanRecord)]
    assert plans[0].need.kind == 'no_evidence' and plans[1].evidence_source == 'tell'
    assert core.objects.input_features == ('weak', 'tell') and core.objects.revision >= 2
    verdicts = [r for r in port.published if isinstance(r, VerdictRecord)]
    assert [v.verdict.accepted for v in verdicts] == [True]
    # the verdict went to memory before O_t changed; Phi_t learned the source
    assert core.memory.sources.outcomes('inputs/insufficient_accuracy', 'tell') == (1.0, 0.0)


def test_a_configuration_set_while_running_is_used_from_the_next_cycle():
    port = FakePort(seed=1)
    core = _core(port)
    assert _run(core, vocabulary.Situation(), cycles=1) == [vocabulary.COLLECTED]
    # the weak input alone is far from 0.9: with the threshold lowered, nothing is to learn
    assert core.phase != vocabulary.IDLE                  # the cycle's last step
    core.reconfigure(dataclasses.replace(core.config, sufficient_accuracy=0.0))
    assert core.config.sufficient_accuracy == 0.9         # not before the next cycle
    assert _run(core, vocabulary.Situation(), cycles=1) == [vocabulary.SUFFICIENT]
    assert core.config.sufficient_accuracy == 0.0 and core.objects.input_features == ('weak',)


@pytest.mark.parametrize('budget', [1, 3])
def test_a_problem_ends_when_its_budget_is_spent(budget):
    port = FakePort(seed=2, useful=False)         # no feature separates the classes
    core = _core(port, evidence_budget=budget, screening=False)
    outcomes = _run(core, vocabulary.Situation(), cycles=10)
    selections = [r for r in port.published if isinstance(r, PlanRecord) and r.evidence_source]
    assert len(selections) == budget and outcomes[-1] == vocabulary.OPEN
    assert core.need is not None and core.closed_problems
    cost = sum(r.cost for r in port.published if isinstance(r, EvidenceRecord))
    assert cost == core.cost


def test_a_rejected_feature_is_no_source_until_the_evidence_grew():
    port = FakePort(seed=3)
    core = _core(port)
    core.book.reject('tell', 10_000)
    asyncio.run(core.cycle(vocabulary.Situation()))           # collects (no evidence yet)
    quality = asyncio.run(loop.evaluate(core, vocabulary.Situation()))
    branch, need, evaluation = loop.identify_need(core, quality)
    assert 'tell' not in branch.sources(need, evaluation)


class ScriptedHoldout(FakePort):
    """Learning's answers scripted per episode: X_t alone errs on every fourth episode, X_t +
    `tell` on none, or, with `weak`, also on every eighth fresh held-out episode (a gain on them
    that stays chance however many are collected)."""

    def __init__(self, weak: bool) -> None:
        super().__init__(seed=4)
        self.weak = weak
        self.fresh: set[str] = set()

    async def collect_episodes(self, count, labelled, revisit_ids=()):
        got = await super().collect_episodes(count, labelled, revisit_ids)
        if count == HOLDOUT_BATCH:
            self.fresh.update(got.episode_ids)
        return got

    async def learn(self, spec):
        answer = await super().learn(spec)

        def wrong(episode: str) -> bool:
            n = int(episode[1:])
            if 'tell' in spec.features:
                return self.weak and episode in self.fresh and n % 8 == 1
            return n % 4 == 0
        predictions = tuple('?' if wrong(e) else self.memory[e].label for e in answer.check_ids)
        return dataclasses.replace(answer, predictions=predictions)


HOLDOUT_BATCH = 8


def _first_verdict(port, extensions):
    core = _core(port, holdout_batch=HOLDOUT_BATCH, verify=VerificationProtocol(
        repeats=4, holdout_confidence=1.0 - 0.0667 * (1 + extensions),
        holdout_extensions=extensions))
    _run(core, vocabulary.Situation(), cycles=2)
    verdict = next(r for r in port.published if isinstance(r, VerdictRecord))
    fresh = [r for r in port.published if isinstance(r, EvidenceRecord)
             and r.purpose == HOLDOUT and r.plan_id == verdict.plan_id]
    return verdict.verdict, fresh


def test_a_held_out_gain_that_may_be_chance_is_decided_on_more_fresh_episodes():
    """At a level of 0.0667 a look: 2 of 8 fresh episodes won, none lost (sign test p 0.25) is
    undecided: another batch is collected and 4 of 16 won (p 0.06) accepts; a gain that stays
    2:1 is rejected once the extensions are spent, on all 24 fresh episodes; without extensions
    2:0 is a rejection."""
    clear, batches = _first_verdict(ScriptedHoldout(weak=False), extensions=2)
    assert clear.accepted, clear.reason
    assert len(batches) == 2 and (clear.holdout_baseline, clear.holdout_candidate) == (0.75, 1.0)
    chance, batches = _first_verdict(ScriptedHoldout(weak=False), extensions=0)
    assert not chance.accepted and 'may be chance' in chance.reason and len(batches) == 1
    weak, batches = _first_verdict(ScriptedHoldout(weak=True), extensions=2)
    assert not weak.accepted and 'may be chance' in weak.reason and '6 episodes won' in weak.reason
    assert len(batches) == 3 and sum(len(b.episode_ids) for b in batches) == 24


class RecordingPort(FakePort):
    """FakePort that keeps every Learn request."""

    def __init__(self, seed):
        super().__init__(seed)
        self.specs = []

    async def learn(self, spec):
        self.specs.append(spec)
        return await super().learn(spec)


@pytest.mark.parametrize('on', [False, True])
def test_with_view_variations_m_t_and_the_input_problem_learn_the_view_pairs(on):
    """M_t in Evaluate, the input candidate and every split of its Verify name the view pairs
    thinking has seen (none a model is checked on) when `view_variations` is on; else none."""
    port = RecordingPort(seed=1)
    core = _core(port, view_variations=on)
    episodes = [port._episode(labelled=True) for _ in range(8)]
    port.memory.update({s.episode_id: s for s in episodes})
    core.views = {episodes[i + 4].episode_id: episodes[i].episode_id for i in range(4)}
    seen = {(b, a) for a, b in core.views.items()}
    _run(core, vocabulary.Situation())
    assert len(port.specs) > 5
    for spec in port.specs:
        if not on:
            assert spec.view_pairs == ()
            continue
        checked = set(spec.check_ids)
        assert set(spec.view_pairs) == {p for p in seen if not checked & set(p)}, spec
    if on:
        evaluations = [s for s in port.specs if s.candidate_id.startswith('eval-')]
        assert evaluations and all(set(s.view_pairs) == seen for s in evaluations)


def test_the_view_pairs_survive_a_restart_through_the_state_file(tmp_path):
    """The view pairs are kept in the state file with the rejections (as the node saves it) and
    come back with it; a file written before they were kept restores none."""
    port = FakePort(seed=1)
    core = _core(port)
    core.views = {'e-view': 'e', 'f-view': 'f'}
    core.memory.extra.update(core.kept())
    core.memory.save(tmp_path / 'state.json')
    again = _core(FakePort(seed=1))
    again.restore(core.objects, ThinkingMemory.load(tmp_path / 'state.json').extra)
    assert again.views == {'e-view': 'e', 'f-view': 'f'}
    assert again.outputs.views is again.views
    older = {k: v for k, v in core.kept().items() if k != 'views'}
    again.restore(core.objects, older)
    assert again.views == {}


def test_beyond_views_kept_the_oldest_view_pairs_are_forgotten_and_logged():
    port = FakePort(seed=1)
    lines = []
    port.log = lambda level, text: lines.append(text)
    core = _core(port, views_kept=3)
    core.note_views({'a-view': 'a', 'b-view': 'b'})
    assert not lines
    core.note_views({'c-view': 'c', 'd-view': 'd', 'e-view': 'e'})
    assert list(core.views) == ['c-view', 'd-view', 'e-view']
    assert lines == ['forgot the 2 oldest view pair(s): 3 kept (views_kept)']
    again = _core(port, views_kept=2)
    again.restore(core.objects, core.kept())
    assert list(again.views) == ['d-view', 'e-view']
