"""The learning problems of experiments 1-3 as evidence-selection problems for experiment 4.

Each problem is one fresh instance of an earlier experiment's learning need, on that
experiment's simulated world, with the round's knowledge K_t behind it (the memory node's core,
`KnowledgeStore`, in process): every observation, label, routine execution, candidate update and
verification of the round goes there, and history sources and scope expansions are recalls
from it. What a source gives is real evidence and learning really uses it:

* feature sources (the names perception offers): the values of that feature for the problem's
  observations (a candidate input; for unexplained observations, a grouping on that feature);
* `unknown_clusters`: clusters of the observations the current model does not explain (for a
  recognition need: cluster membership of the hard samples as a candidate input);
* `partial_input_matches`: observations in K_t whose current inputs lie nearest the problem's
  (more training material; for unexplained ones, more members for the grouping);
* `past_similar_tasks`: the verified updates of earlier problems of the same kind (the inputs
  added, the category's members, the routine adopted) from K_t;
* `successful_executions` / `failed_executions`: routine executions in K_t that did / did not
  reach the goal (learning reconstructs a routine from them);
* `random_noise`: a control: random values as a feature, random groups, a random sequence.

Scope expansion widens a source's evidence with related history from K_t by one relation:
shared inputs, shared outputs, shared goal or shared action pattern. A retrieval costs one
evidence batch. Learning and verification are the earlier experiments' own: repeated-split
accuracy gain plus a fresh held-out set for inputs; the category criteria and held-out recall
without forgetting for outputs; reconstruction from executions and repeated execution on the
device for routines. Only this world side knows the scenario; thinking sees source names.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from sklearn.cluster import KMeans
from sklearn.preprocessing import StandardScaler

from tli_common.features import FeatureSet
from tli_common.routines import (ACT, DECIDE, Execution, goal_key, kind_of, open_loop,
                                 ORIGIN_SEARCHED, Routine)
from tli_learning.learner import construct_data, DEFAULT_MODEL_TYPE, make_estimator
from tli_learning.novelty import ClassNovelty
from tli_learning.routines import reconstruct
from tli_memory.store import EventKind, KnowledgeStore
from tli_perception.display import read_display
from tli_perception.features import extract_features, Intrinsics
from tli_thinking.categories import (category_verdict, CategoryCriteria, find_groups, Group,
                                     instance_splits, known_spread, screen_group, spread)
from tli_thinking.evidence_loop import DIRECT, Outcome, Retrieval
from tli_thinking.evidence_policy import context_key
from tli_thinking.reasoning import accuracy, make_splits, Protocol, verify
from tli_thinking.routine_reasoning import routine_verdict
from tli_thinking.routine_run import RoutineRun

UNKNOWN_CLUSTERS = 'unknown_clusters'
PARTIAL_MATCHES = 'partial_input_matches'
PAST_TASKS = 'past_similar_tasks'
SUCCESSFUL = 'successful_executions'
FAILED = 'failed_executions'
NOISE = 'random_noise'
HISTORY_SOURCES = (UNKNOWN_CLUSTERS, PARTIAL_MATCHES, PAST_TASKS, SUCCESSFUL, FAILED, NOISE)
RELATIONS = ('shared_inputs', 'shared_outputs', 'shared_goal', 'shared_actions')
SHARED_INPUTS, SHARED_OUTPUTS, SHARED_GOAL, SHARED_ACTIONS = RELATIONS
NEIGHBOURS = 4            # related observations per query sample
MIN_SUPPORT = 2           # goal-reaching executions a routine is reconstructed from
MODEL_TYPE = 'logistic'   # recognition needs: one fixed, fast learner (M_t's type)
# category needs: the learner's default type, as experiment 2 (its forgetting check needs it)


def _goal_of(execution: Execution) -> str:
    return execution.goal


def _actions_of(execution: Execution) -> tuple[str, ...]:
    return execution.acting_actions


def _estimator(seed: int, model_type: str = MODEL_TYPE):
    return make_estimator(model_type, seed)


@dataclass
class Round:
    """What the problems of one round share: K_t, the seed, counters.

    Random draws are keyed by the problem number (and a purpose), never by what a method did
    before, so every method of a round meets the same problems.
    """

    store: KnowledgeStore
    seed: int
    problem: int = 0
    count: int = 0

    def rng(self, *key: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, self.problem, *key])

    def next_id(self, prefix: str) -> str:
        self.count += 1
        return f'{prefix}-{self.count:05d}'

    def remember_update(self, context: str, record_id: str, payload: dict[str, Any]) -> None:
        self.store.add_event(EventKind.CANDIDATE, record_id, plan_id=context, payload=payload)
        self.store.add_event(EventKind.VERIFICATION, record_id, plan_id=context,
                             payload={'accepted': True, **payload})

    def verified_updates(self, context: str) -> list[dict[str, Any]]:
        return [r.payload for r in self.store.events(EventKind.VERIFICATION, context)
                if r.payload.get('accepted')]

    def related_observations(self, features: Sequence[str], queries: np.ndarray,
                             exclude: set[str], labels: Sequence[str] = (),
                             k: int = NEIGHBOURS) -> list[FeatureSet]:
        """Observations of K_t sharing inputs (nearest to any query row) or outputs (labels)."""
        found: dict[str, FeatureSet] = {}
        if labels:
            for r in self.store.related(query_labels=list(labels)).observations:
                if r.episode_id not in exclude:
                    found.setdefault(r.episode_id, r.features)
        else:
            for row in np.atleast_2d(queries):
                answer = self.store.related(query_features=list(features),
                                            query_values=row.tolist(),
                                            max_results=k + len(exclude))
                picked = [r for r in answer.observations if r.episode_id not in exclude][:k]
                for r in picked:
                    found.setdefault(r.episode_id, r.features)
        return [self._labelled(fs) for fs in found.values()]

    def related_executions(self, goal: str = '', actions: Sequence[str] = ()) -> list[Execution]:
        """Executions of K_t sharing the goal and/or containing the action pattern."""
        answer = self.store.related(goal=goal, query_actions=list(actions),
                                    goal_of=_goal_of, actions_of=_actions_of)
        return [r.payload for r in answer.executions]

    def _labelled(self, fs: FeatureSet) -> FeatureSet:
        return FeatureSet(fs.episode_id, fs.stamp_ns, fs.features, self.store.label(fs.episode_id))


class Camera:
    """A tabletop world seen through perception: place, render, extract every feature.

    ``replay``: observations an earlier run of the same round made (the problems ask the world
    for the same objects in the same order whatever the method): they are used instead of
    rendering again. Every observation made or replayed is in `made`, for the next run.
    """

    def __init__(self, world, round_: Round, replay: Sequence[tuple] = ()) -> None:
        self.world = world
        self.round = round_
        _, _, fx, fy, cx, cy = world.camera_intrinsics()
        self.intrinsics = Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy)
        self.offered = tuple(world.scenario.perception.offered_features)
        self._replay = list(replay)
        self.made: list[tuple] = []

    def observe(self, name: str | None = None, labelled: bool = True) -> FeatureSet:
        index = len(self.made)
        if self._replay:
            if index >= len(self._replay) or self._replay[index][0] != (name, labelled):
                raise RuntimeError('the replayed observations do not match this round '
                                   '(delete the world cache)')
            _, fs, label = self._replay[index]
        else:
            truth = self.world.place_object(name)
            rgb, depth = self.world.render()
            extracted = extract_features(rgb, depth, self.intrinsics, self.world.scale_force(),
                                         self.offered)
            fs = FeatureSet(truth.episode_id, self.world.sim_time_ns,
                            {n: np.asarray(f.values, dtype=float) for n, f in extracted.items()})
            label = self.world.label(truth.episode_id) if labelled else ''
        self.made.append(((name, labelled), fs, label))
        store = self.round.store
        store.add_observation(fs)
        if label:
            store.add_label(fs.episode_id, label)
        return FeatureSet(fs.episode_id, fs.stamp_ns, fs.features, label)


def _matrix(samples: Sequence[FeatureSet], names: Sequence[str],
            extra: dict[str, np.ndarray] | None = None) -> np.ndarray:
    X = (np.vstack([s.vector(list(names)) for s in samples]) if names
         else np.zeros((len(samples), 0)))
    if extra:
        X = np.hstack([X] + [np.atleast_2d(np.vstack([extra[s.episode_id] for s in samples]))])
    return X


def _accuracy(train: Sequence[FeatureSet], test: Sequence[FeatureSet], names: Sequence[str],
              seed: int, extra: dict[str, np.ndarray] | None = None,
              model_type: str = MODEL_TYPE) -> float:
    y = [s.label for s in train]
    if len(set(y)) < 2:
        return float(np.mean([s.label == y[0] for s in test])) if test else math.nan
    model = _estimator(seed, model_type).fit(_matrix(train, names, extra), y)
    return accuracy(model.predict(_matrix(test, names, extra)).tolist(), [s.label for s in test])


class _Problem:
    """What every learning problem here shares: the sources and relations it offers."""

    def __init__(self, sources: Sequence[str]) -> None:
        self._sources = tuple(sources)

    def sources(self) -> Sequence[str]:
        return self._sources

    def relations(self) -> Sequence[str]:
        return RELATIONS


# --- experiment 1: a recognition need ---


class RecognitionProblem(_Problem):
    """The current inputs do not tell the labelled objects apart: which evidence fixes it?"""

    def __init__(self, camera: Camera, inputs: Sequence[str], batch: int, holdout: int,
                 sources: Sequence[str], protocol: Protocol) -> None:
        super().__init__(sources)
        self.camera, self.round = camera, camera.round
        self.inputs = tuple(inputs)
        self.context = context_key('inputs', 'insufficient_accuracy')
        self.batch = [camera.observe() for _ in range(batch)]
        self.holdout = [camera.observe() for _ in range(holdout)]
        self.seed = int(self.round.rng(0).integers(2**31))
        self.protocol = protocol
        self._noise = self.round.rng(1)

    def direct_records(self) -> int:
        return len(self.batch)

    def _own(self) -> set[str]:
        return {s.episode_id for s in self.batch + self.holdout}

    def _related(self, relation: str) -> list[FeatureSet]:
        if relation == SHARED_OUTPUTS:
            found = self.round.related_observations((), np.zeros((0, 0)), self._own(),
                                                    labels=sorted({s.label for s in self.batch}))
        elif relation == SHARED_INPUTS:
            found = self.round.related_observations(
                self.inputs, _matrix(self.batch, self.inputs), self._own())
        else:
            found = []   # executions share no observation with a recognition need
        return [s for s in found if s.label and all(n in s.features for n in self.inputs)]

    def collect(self, source: str, scope: str = DIRECT) -> Retrieval:
        related = self._related(scope) if scope != DIRECT else []
        train = list(self.batch) + related
        payload: dict[str, Any] = {'train': train}
        if source in self.camera.offered:
            payload['inputs'] = (source,)
        elif source == NOISE:
            payload['extra'] = {s.episode_id: self._noise.normal(size=3)
                                for s in train + self.holdout}
        elif source == UNKNOWN_CLUSTERS:
            payload['extra'] = self._cluster_inputs(train)
        elif source == PAST_TASKS:
            past = self.round.verified_updates(self.context)
            payload['inputs'] = tuple(dict.fromkeys(n for u in past for n in u.get('inputs', ())))
        elif source == PARTIAL_MATCHES:   # more material, no candidate input
            payload['train'] = train + [s for s in self._related(SHARED_INPUTS)
                                        if s.episode_id not in {t.episode_id for t in train}]
        else:
            payload['train'] = []      # executions: nothing a recognition model learns from
        # records: the material, when the evidence holds a candidate input to judge with it
        usable = bool(payload.get('inputs')) or 'extra' in payload
        return Retrieval(source, scope, len(payload['train']) if usable else 0, 1.0, payload,
                         related=len(related) if payload['train'] else 0)

    def _cluster_inputs(self, train: Sequence[FeatureSet]) -> dict[str, np.ndarray]:
        everyone = list(train) + list(self.holdout)
        X = _matrix(everyone, self.inputs)
        k = max(2, len({s.label for s in train}))
        if len(everyone) <= k:
            return {}
        km = KMeans(n_clusters=k, n_init=4, random_state=self.seed).fit(X[:len(train)])
        one_hot = np.eye(k)[km.predict(X)]
        return {s.episode_id: row for s, row in zip(everyone, one_hot)}

    def learn_and_verify(self, evidence: Retrieval) -> Outcome:
        """A new input is verified as in experiment 1: repeated splits of the material (current
        inputs vs with the candidate, on the same material) and a fresh held-out set."""
        p = evidence.payload
        train = p['train']
        new_inputs = tuple(n for n in p.get('inputs', ()) if n not in self.inputs)
        extra = p.get('extra')
        if not train:
            return Outcome(False, 'no observations in this evidence')
        if 'extra' in p and not extra:
            return Outcome(False, 'too few samples to cluster')
        if not new_inputs and not extra:
            return Outcome(False, 'no candidate input in this evidence'
                           + (' (only more material)' if len(train) > len(self.batch) else ''))
        candidate = self.inputs + new_inputs
        labels = [s.label for s in train]
        if len(set(labels)) < 2:
            return Outcome(False, 'fewer than two classes in the material', inconclusive=True)
        splits = make_splits([s.episode_id for s in train], labels, self.protocol.repeats,
                             self.protocol.holdout_fraction, self.seed)
        by_id = {s.episode_id: s for s in train}
        base, cand = [], []
        for k, (tr, te) in enumerate(splits):
            tr_s, te_s = [by_id[e] for e in tr], [by_id[e] for e in te]
            base.append(_accuracy(tr_s, te_s, self.inputs, self.seed + k))
            cand.append(_accuracy(tr_s, te_s, candidate, self.seed + k, extra))
        hb = _accuracy(train, self.holdout, self.inputs, self.seed)
        hc = _accuracy(train, self.holdout, candidate, self.seed, extra)
        verdict = verify(base, cand, self.protocol, hb, hc)
        if not verdict.accepted:
            # a gain as large as required but not yet consistent/significant: more may help
            return Outcome(False, verdict.reason,
                           inconclusive=verdict.mean_improvement >= self.protocol.min_improvement)
        update = {'inputs': list(new_inputs), 'holdout': [hb, hc]}
        self.round.remember_update(self.context, self.round.next_id('inputs'), update)
        return Outcome(True, verdict.reason, update)


# --- experiment 2: a category need ---


class CategoryProblem(_Problem):
    """Observations the current model does not explain: which evidence forms the category?"""

    def __init__(self, camera: Camera, inputs: Sequence[str], known: Sequence[str],
                 new: Sequence[str], distractors: Sequence[str], known_batch: int,
                 new_count: int, distractor_count: int, sources: Sequence[str],
                 criteria: CategoryCriteria, repeats: int = 3) -> None:
        super().__init__(sources)
        self.camera, self.round = camera, camera.round
        self.inputs = tuple(inputs)
        self.context = context_key('outputs', 'unexplained_observations')
        rng = self.round.rng(2)
        self.known = [camera.observe(known[i % len(known)]) for i in range(known_batch)]
        names = [known[int(rng.integers(len(known)))] for _ in range(known_batch // 2)]
        names += [new[int(rng.integers(len(new)))] for _ in range(new_count)]
        names += [distractors[int(rng.integers(len(distractors)))]
                  for _ in range(distractor_count)] if distractors else []
        self.unlabelled = [camera.observe(names[i], labelled=False)
                           for i in rng.permutation(len(names))]
        self.seed = int(rng.integers(2**31))
        self._noise = self.round.rng(3)
        self.criteria = criteria
        self.repeats = repeats
        data = construct_data(self.known, self.inputs)
        self._model = _estimator(self.seed).fit(data.X, data.y)
        self._novelty = ClassNovelty(seed=self.seed).fit(data.X, data.y)
        self.unexplained = self._unexplained(self.unlabelled)

    def _unexplained(self, samples: Sequence[FeatureSet]) -> list[FeatureSet]:
        usable = [s for s in samples if all(n in s.features for n in self.inputs)]
        if not usable:
            return []
        judged = self._novelty.judge(_matrix(usable, self.inputs))
        return [s for s, explained in zip(usable, judged.explained) if not explained]

    def direct_records(self) -> int:
        return len(self.unexplained)

    def _own(self) -> set[str]:
        return {s.episode_id for s in self.known + self.unlabelled}

    def _related(self, relation: str) -> list[FeatureSet]:
        if relation == SHARED_INPUTS and self.unexplained:
            found = self.round.related_observations(
                self.inputs, _matrix(self.unexplained, self.inputs), self._own())
        elif relation == SHARED_OUTPUTS and self.unexplained:
            guessed = self._model.predict(_matrix(self.unexplained, self.inputs)).tolist()
            found = self.round.related_observations((), np.zeros((0, 0)), self._own(),
                                                    labels=sorted(set(guessed)))
        else:
            found = []
        known = {s.label for s in self.known}
        return self._unexplained([s for s in found if s.label not in known])

    def collect(self, source: str, scope: str = DIRECT) -> Retrieval:
        related = self._related(scope) if scope != DIRECT else []
        pool = list(self.unexplained) + related
        if source == PARTIAL_MATCHES:
            seen = {s.episode_id for s in pool}
            pool += [s for s in self._related(SHARED_INPUTS) if s.episode_id not in seen]
        payload: dict[str, Any] = {'pool': pool, 'source': source}
        if source in (SUCCESSFUL, FAILED):
            payload['pool'] = []
        return Retrieval(source, scope, len(payload['pool']), 1.0, payload,
                         related=len(related) if payload['pool'] else 0)

    def _groups(self, source: str, pool: list[FeatureSet]) -> list[list[str]]:
        names = (source,) if source in self.camera.offered else self.inputs
        reference = _matrix(self.known, names)
        ref_labels = [s.label for s in self.known]
        vectors = {s.episode_id: s.vector(list(names)) for s in pool}
        if source == NOISE:   # a random subset of the pool
            ids = sorted(vectors)
            size = int(self._noise.integers(1, len(ids) + 1))
            return [sorted(self._noise.choice(ids, size=size, replace=False).tolist())]
        if source == PAST_TASKS:
            members = []
            for update in self.round.verified_updates(self.context):
                centre = np.asarray(update['centre'])
                radius = float(update['radius'])
                members += [e for e, v in vectors.items()
                            if np.linalg.norm(v[:len(centre)] - centre) <= radius]
            return [sorted(set(members))] if members else []
        views = {e: e for e in vectors}
        groups = find_groups(vectors, reference, ref_labels, views, {e: 'plan' for e in vectors},
                             self.criteria, self.seed)
        return [list(g.members) for g in sorted(groups, key=lambda g: -len(g.members))]

    def learn_and_verify(self, evidence: Retrieval) -> Outcome:
        pool = evidence.payload['pool']
        if not pool:
            return Outcome(False, 'no unexplained observations in this evidence')
        groups = self._groups(evidence.payload['source'], pool)
        few = len(pool) < 2 * self.criteria.min_instances   # too few to tell a group from noise
        if not groups:
            return Outcome(False, f'no group among {len(pool)} unexplained observations',
                           inconclusive=few)
        by_id = {s.episode_id: s for s in pool}
        reasons = []
        short = False
        for members in groups[:2]:
            verdict = self._verify_group([by_id[e] for e in members])
            failed = {c.name for c in verdict.criteria if not c.passed}
            short = short or failed == {'instances'}
            if verdict.accepted:
                X = _matrix([by_id[e] for e in members], self.inputs)
                centre = X.mean(axis=0)
                radius = float(2.0 * np.max(np.linalg.norm(X - centre, axis=1)))
                update = {'members': members, 'centre': centre.tolist(), 'radius': radius}
                for e in members:
                    self.round.store.add_label(e, f'new-{self.context}')
                self.round.remember_update(self.context, self.round.next_id('outputs'), update)
                return Outcome(True, verdict.reason, update)
            reasons.append(verdict.reason)
        return Outcome(False, '; '.join(reasons), inconclusive=short or few)

    def _verify_group(self, members: list[FeatureSet]):
        reference = _matrix(self.known, self.inputs)
        scaler = StandardScaler().fit(reference)
        Z = scaler.transform(_matrix(members, self.inputs))
        typical = known_spread(scaler.transform(reference), [s.label for s in self.known])
        group = Group(group_id='g', members=tuple(s.episode_id for s in members),
                      instances=tuple(s.episode_id for s in members), view_consistency=1.0,
                      sources=1, stability=1.0 if len(members) > 1 else 0.0,
                      spread_ratio=spread(Z) / typical if typical > 0 else math.inf)
        screen = screen_group(group, self.criteria)
        recalls, base, cand = [], [], []
        if all(c.passed for c in screen):
            labels = {s.episode_id: s.label for s in self.known}
            name = '__new__'
            samples = {s.episode_id: s for s in self.known + members}
            splits = instance_splits(list(labels), list(labels.values()),
                                     {s.episode_id: [s.episode_id] for s in members},
                                     self.repeats, 0.3, self.seed)
            member_ids = {s.episode_id for s in members}
            for k, (train, check) in enumerate(splits):
                known_train = [samples[e] for e in train if e not in member_ids]
                known_check = [samples[e] for e in check if e not in member_ids]
                all_train = [FeatureSet(e, 0, samples[e].features,
                                        name if e in member_ids else labels[e]) for e in train]
                base.append(_accuracy(known_train, known_check, self.inputs, self.seed + k,
                                      model_type=DEFAULT_MODEL_TYPE))
                model = _estimator(self.seed + k, DEFAULT_MODEL_TYPE).fit(
                    _matrix(all_train, self.inputs), [s.label for s in all_train])
                held = [samples[e] for e in check if e in member_ids]
                cand.append(accuracy(model.predict(_matrix(known_check, self.inputs)).tolist(),
                                     [s.label for s in known_check]))
                recalls.append(float(np.mean(model.predict(_matrix(held, self.inputs)) == name))
                               if held else 0.0)
        return category_verdict(screen, recalls, base, cand, self.criteria)


# --- experiment 3: a routine need ---


class Device:
    """The simulated device driven step by step: RoutineRun + actions + display readings."""

    def __init__(self, world, round_: Round) -> None:
        self.world = world
        self.round = round_
        self.scenario = world.scenario
        self.task = world.scenario.robot.task
        d = world.description()
        self.labels, self.rows = d.indicator_labels, d.indicator_rows
        self.executions = 0    # in the current problem

    def _look(self) -> tuple[bool, list[str]]:
        if not self.world.run('observe').success:
            return False, []
        reading = read_display(self.world.render()[0], self.labels, self.rows)
        return reading.valid, list(reading.lit_labels)

    def execute(self, routine: Routine, purpose: str) -> Execution:
        execution_id = self.round.next_id('x')
        self.executions += 1
        self.world.reset(int(self.round.rng(4, self.executions).integers(2**31)))
        task = self.task
        run = RoutineRun(routine, task.target, task.done_labels)
        began = self.world.sim_time
        last_act = None
        while (step := run.next_step()) is not None:
            if step.kind == DECIDE:
                run.decide()
                continue
            if step.action == 'observe':
                valid, lit = self._look()
                run.record(','.join(sorted(lit)) if valid else 'invalid', valid, 1,
                           self.world.sim_time)
                continue
            out = self.world.run(step.action)
            run.record(out.outcome, out.success, out.attempts, self.world.sim_time)
            if step.kind == ACT:
                last_act = out.felt_at if out.felt_at is not None else self.world.sim_time
        if not routine.reactive and not run.failed:
            run.set_final_reading(self._look()[1])
        duration = (last_act - began) if last_act is not None else 0.0
        in_time = duration <= task.time_limit_s
        execution = run.to_execution(execution_id, duration, task.time_limit_s, in_time,
                                     purpose)
        self.round.store.add_event(EventKind.EXECUTION, execution.execution_id,
                                   plan_id=routine.name, payload=execution)
        return execution


class RoutineProblem(_Problem):
    """A reactive routine reaches the goal, slowly: which evidence shortens it safely?"""

    def __init__(self, device: Device, routine: Routine, executions: int,
                 sources: Sequence[str], verify_runs: int = 2) -> None:
        super().__init__(sources)
        self.device, self.round = device, device.round
        self.routine = routine
        self.goal = goal_key(device.task.target, device.task.done_labels)
        self.context = context_key('actions', 'inefficient_routine')
        device.executions = 0
        self.direct = [device.execute(routine, 'task') for _ in range(executions)]
        self._noise = self.round.rng(5)
        self.verify_runs = verify_runs

    def direct_records(self) -> int:
        return len(self.direct)

    def _history(self, relation: str) -> list[Execution]:
        own = {e.execution_id for e in self.direct}
        if relation == SHARED_GOAL:
            found = self.round.related_executions(goal=self.goal)
        elif relation == SHARED_ACTIONS:
            found = self.round.related_executions(actions=self.direct[0].acting_actions)
        else:
            found = []    # observations: nothing a routine is made of
        return [e for e in found if e.execution_id not in own and e.routine == self.routine.name]

    def collect(self, source: str, scope: str = DIRECT) -> Retrieval:
        related = self._history(scope) if scope != DIRECT else []
        executions = list(self.direct) + related
        payload: dict[str, Any] = {'executions': [], 'candidate': None}
        # a sequence succeeded when it brought the device to the goal (in time or not)
        if source == SUCCESSFUL:
            payload['executions'] = [e for e in executions if e.goal_reached]
        elif source == FAILED:
            payload['executions'] = [e for e in executions if not e.goal_reached]
        elif source == PAST_TASKS:
            past = [u for u in self.round.verified_updates(self.context)
                    if u.get('goal') == self.goal]
            if past:
                payload['candidate'] = open_loop(f'{self.routine.name}_recalled',
                                                 past[-1]['actions'], ORIGIN_SEARCHED, self.goal)
        elif source == NOISE:
            rng = self._noise
            acts = [a for a in self.device.world.actions() if kind_of(a) == ACT]
            seq = [acts[int(i)] for i in rng.integers(len(acts), size=int(rng.integers(2, 7)))]
            payload['candidate'] = open_loop(f'{self.routine.name}_noise', seq, ORIGIN_SEARCHED,
                                             self.goal)
        records = len(payload['executions']) + (payload['candidate'] is not None)
        used = source in (SUCCESSFUL, FAILED) and payload['executions']
        return Retrieval(source, scope, records, 1.0, payload,
                         related=sum(e in payload['executions'] for e in related) if used else 0)

    def learn_and_verify(self, evidence: Retrieval) -> Outcome:
        candidate = evidence.payload['candidate']
        executions = evidence.payload['executions']
        if candidate is None:
            if not executions:
                return Outcome(False, 'no routine executions in this evidence')
            proposal = reconstruct(self.routine, executions, min_support=MIN_SUPPORT)
            if proposal.candidate is None:
                return Outcome(False, proposal.reason, inconclusive=proposal.support
                               < MIN_SUPPORT and not proposal.contradicting)
            candidate = proposal.candidate
        length = float(np.mean([len(e.steps) for e in self.direct]))
        runs = []
        for _ in range(self.verify_runs):
            runs.append(self.device.execute(candidate, 'verification'))
            verdict = routine_verdict(candidate, length, runs, self.verify_runs)
            if verdict.accepted is False:
                return Outcome(False, verdict.reason)
        if not verdict.accepted:
            return Outcome(False, verdict.reason)
        update = {'goal': self.goal, 'actions': [s.action for s in candidate.steps]}
        self.round.remember_update(self.context, self.round.next_id('actions'), update)
        return Outcome(True, verdict.reason, update)


def all_sources(offered: Sequence[str]) -> list[str]:
    """Every source K_t and the world can serve: the offered features and the history kinds."""
    return list(dict.fromkeys([*offered, *HISTORY_SOURCES]))
