"""The inputs branch of the loop (no ROS): X_t, and the model-evidence need before it.

Evaluate: cross-validated accuracy of X_t on the situation's labelled observations (through
learning's Learn service); the model trained on all of them becomes M_t. IdentifyNeed: too
little labelled evidence to evaluate at all (``model/no_evidence``: the plan collects labelled
episodes from the world), or an accuracy below ``sufficient_accuracy``
(``inputs/insufficient_accuracy``).

What a selected evidence source gives an inputs need:

* a feature perception offers that is not in X_t: that feature as the candidate input, with the
  situation's labelled observations (and `evidence_batch` new labelled world episodes) as
  material and `holdout_batch` fresh labelled episodes to verify on;
* past similar tasks: the inputs verified updates of earlier problems of this kind added;
* the other sources (a feature already in X_t, unexplained or misclassified observations,
  partially matching observations, executions, a noise control) bring material but no
  candidate input: learning makes nothing of them.

A widened scope adds related labelled observations from memory: near the situation's in X_t
(shared inputs) or with its labels (shared outputs). Verify: repeated stratified splits of the
material (X_t against X_t + candidate, same splits) and the fresh held-out episodes
(`reasoning.verify`); a gain as large as required but not yet significant is inconclusive.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math
import numpy as np

from tli_common.features import FeatureSet

from tli_thinking.vocabulary import (Candidate, CycleError, Evidence, evidence_record, Plan,
                                     Retrieval, Situation, Verification)
from tli_thinking.objects import ModelRecord
from tli_thinking.candidate_book import random_expansion
from tli_thinking.port import (DIRECT, FAILED, HOLDOUT, LearnAnswer, LearnSpec, MEMORY,
                               OP_ADD_INPUT_FEATURES, PARTIAL_MATCHES, PAST_TASKS, RANDOM_NOISE,
                               Request, SHARED_INPUTS, SHARED_OUTPUTS, SUCCESSFUL, TRAIN,
                               UNKNOWN_CLUSTERS, Verdict, WORLD)
from tli_thinking.reasoning import (accuracy, COMPONENT_INPUTS, COMPONENT_MODEL, Evaluation,
                                    make_splits, Need, screen_candidates, verify)

NEIGHBOURS = 4      # related observations per situation sample (shared inputs)
RELATED_LIMIT = 200  # most related observations one widening adds


@dataclass
class InputsEvaluation:
    samples: list[FeatureSet]
    offered: set[str]
    evaluation: Evaluation | None = None
    accuracy: float = math.nan


@dataclass
class InputsRetrieval:
    related: list[FeatureSet] = field(default_factory=list)
    extra: list[FeatureSet] = field(default_factory=list)   # more material, no candidate


@dataclass
class InputsMaterial:
    pool_ids: list[str]
    pool_labels: list[str]
    holdout_ids: list[str]
    labels: dict[str, str]
    candidates: tuple[str, ...]
    more_material: bool
    evidence_ids: tuple[str, ...] = ()


class InputsBranch:
    component = 'inputs'
    target = COMPONENT_INPUTS
    waits = False
    pends = False

    def __init__(self, core) -> None:
        self.core = core

    @property
    def port(self):
        return self.core.port

    def _seed(self) -> int:
        return self.core.config.seed * 1000 + self.core.cycles

    def closed(self, problem) -> None:
        """Nothing to do when a problem closes."""

    # --- Evaluate / IdentifyNeed -----------------------------------------------------------

    async def evaluate(self, situation: Situation) -> InputsEvaluation:
        core = self.core
        samples = await core.situation_observations(situation, labelled_only=True)
        if not samples:
            return InputsEvaluation([], set())
        offered = set.intersection(*(set(s.features) for s in samples))
        core.note_offered(offered)
        missing = [f for f in core.objects.input_features if f not in offered]
        if missing:
            raise CycleError(f'active features {missing} are not in the observations '
                             f'(observed: {sorted(offered)})')
        result = InputsEvaluation(samples, offered)
        if len(samples) < core.config.min_samples or len({s.label for s in samples}) < 2:
            return result
        answer = await self.port.learn(LearnSpec(
            features=core.objects.input_features, train_ids=tuple(s.episode_id for s in samples),
            cv_folds=core.config.cv_folds, candidate_id=f'eval-{core.cycles}',
            seed=self._seed(), model_type=core.objects.model.model_type,
            view_pairs=core.view_pairs()))
        n = len(answer.classes)
        confusion = answer.confusion if answer.confusion.shape == (n, n) else np.zeros((n, n))
        result.evaluation = Evaluation(accuracy=float(answer.cv_accuracy),
                                       classes=tuple(answer.classes), confusion=confusion,
                                       samples=len(samples))
        result.accuracy = float(answer.cv_accuracy)
        self._adopt(answer.model, result.accuracy)
        return result

    def _adopt(self, model: ModelRecord, reliability: float) -> None:
        """M_t: the model trained on all the situation's labelled evidence for X_t."""
        core = self.core
        if model.model_id and model.model_id != core.objects.model.model_id:
            core.replace_objects(core.objects.with_model(
                model, reliability if math.isfinite(reliability) else 0.0))

    def identify_need(self, ev: InputsEvaluation) -> Need | None:
        config = self.core.config
        classes = len({s.label for s in ev.samples})
        if len(ev.samples) < config.min_samples or classes < 2 or not math.isfinite(ev.accuracy):
            return Need(COMPONENT_MODEL, 'no_evidence',
                        f'{len(ev.samples)} labelled observations of {classes} classes in the '
                        f'situation: at least {config.min_samples} of two classes, with two of '
                        'each, are needed to evaluate the objects',
                        score=0.0, threshold=float(config.min_samples))
        if ev.accuracy >= config.sufficient_accuracy:
            return None
        confused = ev.evaluation.confused_classes()
        active = list(self.core.objects.input_features)
        return Need(COMPONENT_INPUTS, 'insufficient_accuracy',
                    f'cross-validated accuracy {ev.accuracy:.3f} with inputs {active} is below '
                    f'{config.sufficient_accuracy:.3f}; errors concentrate on {list(confused)}',
                    score=ev.accuracy, threshold=config.sufficient_accuracy)

    def direct_records(self, ev: InputsEvaluation) -> int:
        return len(ev.samples)

    # --- PlanEvidence ----------------------------------------------------------------------

    def _candidate_features(self, ev: InputsEvaluation) -> list[str]:
        active = set(self.core.objects.input_features)
        return self.core.book.eligible(sorted(ev.offered - active), len(ev.samples))

    def sources(self, need: Need, ev: InputsEvaluation) -> list[str]:
        rejected = set(ev.offered - set(self.core.objects.input_features)) - set(
            self._candidate_features(ev))
        return [s for s in self.core.sources(ev.samples) if s not in rejected]

    async def screen(self, need: Need, ev: InputsEvaluation,
                     sources: Sequence[str]) -> dict[str, float]:
        """The evidence at hand on the candidate features: the mutual information of each with
        the labels of the confused classes, as a share of the labels' entropy [0, 1]."""
        if ev.evaluation is None:
            return {}
        candidates = [s for s in sources if s in self._candidate_features(ev)]
        confused = ev.evaluation.confused_classes()
        ranked = screen_candidates(ev.samples, candidates, confused, self._seed())
        focus = [s.label for s in ev.samples if not confused or s.label in set(confused)]
        _, counts = np.unique(focus, return_counts=True)
        p = counts / counts.sum()
        entropy = float(-np.sum(p * np.log(p))) if len(p) > 1 else 0.0
        return {name: float(min(1.0, score / entropy)) if entropy > 0 else 0.0
                for name, score in ranked}

    async def retrieve(self, need: Need, ev: InputsEvaluation, source: str,
                       scope: str) -> Retrieval:
        if need.component == COMPONENT_MODEL:
            return Retrieval(records=0)
        payload = InputsRetrieval()
        if scope != DIRECT:
            payload.related = await self._related(ev, scope)
            if not payload.related:
                return Retrieval(records=0)
        active = set(self.core.objects.input_features)
        candidates: tuple[str, ...] = ()
        records = len(ev.samples) + len(payload.related)
        if source in ev.offered:
            candidates = (source,) if source not in active else ()
        elif source == PAST_TASKS:
            context = f'{self.component}/{need.kind}'
            past = [u for u in await self.port.past_updates() if u.context == context]
            if not past:
                return Retrieval(records=0)
            # the input past problems of this kind added most often (one: an input that rode
            # along with a useful one in a past update must not ride along again)
            counts: dict[str, int] = {}
            for u in past:
                for f in u.features:
                    if f not in active and f in ev.offered:
                        counts[f] = counts.get(f, 0) + 1
            if counts:
                top = max(counts.values())
                candidates = (min(f for f, n in counts.items() if n == top),)
        elif source == PARTIAL_MATCHES:
            payload.extra = [s for s in await self._related(ev, SHARED_INPUTS)
                             if s.episode_id not in {r.episode_id for r in payload.related}]
            if not payload.extra and not payload.related:
                return Retrieval(records=0)
            records += len(payload.extra)
        elif source == UNKNOWN_CLUSTERS:
            # the observations M_t gets wrong: where the inputs fall short, no input of its own
            cm = ev.evaluation.confusion if ev.evaluation is not None else np.zeros((0, 0))
            records = int(cm.sum() - np.trace(cm)) if cm.size else 0
        elif source in (SUCCESSFUL, FAILED):
            executions = await self.port.executions()
            records = sum(e.goal_reached == (source == SUCCESSFUL) for e in executions)
        elif source != RANDOM_NOISE:
            records = 0
        return Retrieval(records=records, related=tuple(s.episode_id for s in payload.related),
                         payload=payload, candidates=candidates)

    async def _related(self, ev: InputsEvaluation, relation: str) -> list[FeatureSet]:
        """Labelled observations of K_t related to the situation (not in it)."""
        own = {s.episode_id for s in ev.samples}
        active = list(self.core.objects.input_features)
        if relation == SHARED_INPUTS and active:
            rows = np.vstack([s.vector(active) for s in ev.samples])
            found = await self.port.related_observations(
                features=active, rows=rows, max_results=NEIGHBOURS + len(own))
        elif relation == SHARED_OUTPUTS:
            found = await self.port.related_observations(
                labels=sorted({s.label for s in ev.samples}),
                max_results=RELATED_LIMIT + len(own))
        else:
            return []   # executions share nothing with a recognition need
        seen: set[str] = set()
        out = []
        for s in found:
            if s.episode_id in own or s.episode_id in seen or not s.label:
                continue
            if all(n in s.features for n in ev.offered):
                seen.add(s.episode_id)
                out.append(s)
        return out[:RELATED_LIMIT]

    def requests(self, plan: Plan, ev: InputsEvaluation) -> tuple[Request, ...]:
        config = self.core.config
        if plan.collect_only:
            return (Request(WORLD, max(config.evidence_batch, config.min_samples), TRAIN,
                            'labelled episodes: too little evidence to evaluate the objects',
                            labelled=True),)
        out = []
        if plan.retrieval.related or (plan.retrieval.payload and plan.retrieval.payload.extra):
            out.append(Request(MEMORY, len(plan.retrieval.related) + len(
                plan.retrieval.payload.extra), TRAIN, 'related labelled history from memory'))
        if not plan.retrieval.candidates:
            if plan.source not in ev.offered:
                out.append(Request(plan.source, plan.retrieval.records, TRAIN,
                                   f'{plan.source} from memory'))
            return tuple(out)
        if config.evidence_batch > 0:
            out.append(Request(WORLD, config.evidence_batch, TRAIN,
                               'more labelled episodes, all candidate features observed',
                               labelled=True))
        if config.verify.use_fresh_holdout and config.holdout_batch > 0:
            out.append(Request(WORLD, config.holdout_batch, HOLDOUT,
                               'fresh episodes never used for training, to verify on',
                               labelled=True))
        return tuple(out)

    # --- Collect / ConstructData -----------------------------------------------------------

    async def collect(self, plan: Plan, ev: InputsEvaluation) -> Evidence:
        evidence = Evidence(records=plan.retrieval.records if plan.retrieval else 0,
                            related=plan.retrieval.related if plan.retrieval else ())
        train: list[str] = []
        holdout: list[str] = []
        for request in plan.requests:
            if request.source == WORLD:
                got = await self.port.collect_episodes(request.count, labelled=True)
                kind = 'holdout' if request.purpose == HOLDOUT else 'train'
                evidence.evidence_ids.append(evidence_record(
                    self.core, plan, kind, WORLD, request.purpose, got.episode_ids,
                    cost=got.requested, records=len(got.episode_ids)).evidence_id)
                (holdout if request.purpose == HOLDOUT else train).extend(got.episode_ids)
            else:
                payload = plan.retrieval.payload
                ids = [s.episode_id for s in (payload.related + payload.extra)] \
                    if request.source == MEMORY else []
                evidence.evidence_ids.append(evidence_record(
                    self.core, plan, 'memory' if request.source == MEMORY else 'history',
                    MEMORY, TRAIN, ids, cost=0.1 * request.count, records=request.count,
                    related=plan.retrieval.related).evidence_id)
        evidence.payload = (train, holdout)
        return evidence

    async def construct_data(self, plan: Plan, evidence: Evidence,
                             ev: InputsEvaluation) -> InputsMaterial:
        """D_t: the labelled material (situation, related history, new episodes) and the
        held-out episodes, with their labels from memory."""
        train, holdout = evidence.payload
        payload = plan.retrieval.payload if plan.retrieval else None
        extra = (payload.related + payload.extra) if payload else []
        new = await self.port.labels(list(train) + list(holdout))
        labels = {s.episode_id: s.label for s in ev.samples + extra}
        labels.update({e: lab for e, lab in new.items() if lab})
        held = set(holdout)
        pool = [s.episode_id for s in ev.samples + extra if s.episode_id not in held]
        pool += [e for e in train if e in labels and e not in held]
        pool = list(dict.fromkeys(pool))
        # only labelled episodes can verify an input change (the teacher may not know some)
        return InputsMaterial(pool, [labels[e] for e in pool],
                              [e for e in holdout if e in labels], labels,
                              tuple(plan.retrieval.candidates), bool(extra),
                              tuple(evidence.evidence_ids))

    # --- Learn / Verify / UpdateObject -----------------------------------------------------

    async def learn(self, plan: Plan, material: InputsMaterial) -> Candidate:
        if not material.candidates:
            return Candidate(f'{plan.plan_id}-none', None, 'no candidate input in this evidence'
                             + (' (only more material)' if material.more_material else ''))
        cid = f'{plan.plan_id}-add-{"+".join(material.candidates)}'
        if len(set(material.pool_labels)) < 2:
            return Candidate(cid, None, 'fewer than two classes in the material',
                             inconclusive=True)
        features = tuple(self.core.objects.input_features) + material.candidates
        final = await self.port.learn(LearnSpec(
            features=features, train_ids=tuple(material.pool_ids),
            check_ids=tuple(material.holdout_ids), candidate_id=cid, plan_id=plan.plan_id,
            operation=OP_ADD_INPUT_FEATURES, changed=material.candidates,
            evidence_ids=material.evidence_ids, publish=True, seed=self._seed(),
            model_type=self.core.objects.model.model_type,
            view_pairs=self.core.view_pairs(set(material.holdout_ids))))
        return Candidate(cid, (material.candidates, final))

    async def verify(self, plan: Plan, candidate: Candidate,
                     material: InputsMaterial) -> Verification:
        """Repeated splits of the material (X_t vs X_t + candidate on the same splits) and the
        fresh held-out episodes; `reasoning.verify` decides."""
        core = self.core
        names, final = candidate.payload
        active = tuple(core.objects.input_features)
        seed = self._seed()
        splits = make_splits(material.pool_ids, material.pool_labels, core.config.verify.repeats,
                             core.config.verify.holdout_fraction, seed)
        model_type = core.objects.model.model_type
        base, cand = [], []
        for k, (train, check) in enumerate(splits):
            pairs = core.view_pairs(set(check))
            for features, scores in ((active, base), (active + names, cand)):
                answer = await self.port.learn(LearnSpec(
                    features=features, train_ids=tuple(train), check_ids=tuple(check),
                    seed=seed + k, model_type=model_type, plan_id=plan.plan_id,
                    predictions_only=True, view_pairs=pairs))
                scores.append(accuracy(list(answer.predictions),
                                       [material.labels[e] for e in answer.check_ids]))
        v = verify(base, cand, core.config.verify)
        if material.holdout_ids:
            v = await self._verify_holdout(plan, material, names, final, base, cand)
        return Verification(Verdict(
            accepted=v.accepted, reason=v.reason,
            inconclusive=not v.accepted
            and v.mean_improvement >= core.config.verify.min_improvement,
            baseline_scores=v.baseline_scores, candidate_scores=v.candidate_scores,
            mean_improvement=v.mean_improvement, lower_bound=v.lower_bound,
            win_fraction=v.win_fraction, holdout_baseline=v.holdout_baseline,
            holdout_candidate=v.holdout_candidate))

    async def _verify_holdout(self, plan: Plan, material: InputsMaterial, names: tuple[str, ...],
                              final: LearnAnswer, base: list[float], cand: list[float]):
        """The fresh held-out check, sequential: while the gain there is large enough but may
        still be chance (`holdout_undecided`), up to `holdout_extensions` more fresh batches are
        collected and the verdict is taken again on all fresh episodes. Both models are trained
        on the material alone; the candidate's answers on the first batch are `final`'s."""
        core = self.core
        protocol = core.config.verify
        active = tuple(core.objects.input_features)
        seed = self._seed()
        model_type = core.objects.model.model_type
        labels = dict(material.labels)
        was: dict[str, bool] = {}
        now = {e: p == labels[e] for e, p in zip(final.check_ids, final.predictions)}
        check = tuple(material.holdout_ids)
        extension = 0
        while True:
            rb = await self.port.learn(LearnSpec(
                features=active, train_ids=tuple(material.pool_ids), check_ids=check,
                seed=seed, model_type=model_type, plan_id=plan.plan_id, predictions_only=True,
                view_pairs=core.view_pairs(set(check))))
            was.update({e: p == labels[e] for e, p in zip(rb.check_ids, rb.predictions)})
            both = [e for e in now if e in was]
            v = verify(base, cand, protocol, float(np.mean([was[e] for e in both]))
                       if both else math.nan,
                       float(np.mean([now[e] for e in both])) if both else math.nan,
                       (sum(now[e] and not was[e] for e in both),
                        sum(was[e] and not now[e] for e in both)))
            if not v.holdout_undecided or extension >= protocol.holdout_extensions \
                    or core.config.holdout_batch <= 0:
                return v
            extension += 1
            got = await self.port.collect_episodes(core.config.holdout_batch, labelled=True)
            evidence_record(core, plan, f'holdout-{extension + 1}', WORLD, HOLDOUT,
                            got.episode_ids, cost=got.requested, records=len(got.episode_ids))
            labels.update({e: lab for e, lab in (await self.port.labels(
                list(got.episode_ids))).items() if lab})
            check = tuple(e for e in got.episode_ids if e in labels)
            if not check:
                return v
            rc = await self.port.learn(LearnSpec(
                features=active + names, train_ids=tuple(material.pool_ids), check_ids=check,
                seed=seed, model_type=model_type, plan_id=plan.plan_id, predictions_only=True,
                view_pairs=core.view_pairs(set(check))))
            now.update({e: p == labels[e] for e, p in zip(rc.check_ids, rc.predictions)})

    async def update_object(self, plan: Plan, candidate: Candidate, material: InputsMaterial,
                            verdict: Verdict) -> None:
        core = self.core
        names, final = candidate.payload
        for name in names:
            core.book.accept(name)
        objects = core.objects.with_inputs(tuple(core.objects.input_features) + names,
                                           candidate.candidate_id)
        if final.model.model_id:
            objects = objects.with_model(final.model, verdict.holdout_candidate
                                         if math.isfinite(verdict.holdout_candidate)
                                         else final.model.validation_score,
                                         candidate.candidate_id)
        core.replace_objects(objects)

    def rejected(self, plan: Plan, candidate: Candidate, material: InputsMaterial,
                 verdict: Verdict) -> None:
        if candidate.payload is not None:
            for name in candidate.payload[0]:
                self.core.book.reject(name, len(material.pool_ids))

    # --- the random-expansion baseline -----------------------------------------------------

    def plan_unverified(self, plan: Plan, ev: InputsEvaluation) -> None:
        """A random number of random candidate features, and the training episodes for them."""
        core = self.core
        chosen = random_expansion(self._candidate_features(ev), core.rng)
        plan.selection = 'random expansion (no verification)'
        plan.candidate_features = tuple(chosen)
        plan.candidate_scores = tuple(math.nan for _ in chosen)
        plan.requests = (Request(WORLD, core.config.evidence_batch, TRAIN,
                                 'training material for the expanded feature set',
                                 labelled=True),)

    async def expand_unverified(self, plan: Plan, ev: InputsEvaluation) -> int:
        """The plan's features adopted without verification, M_t trained with them; the
        number adopted."""
        core = self.core
        chosen = plan.candidate_features
        got = await self.port.collect_episodes(core.config.evidence_batch, labelled=True)
        record = evidence_record(core, plan, 'train', WORLD, TRAIN, got.episode_ids,
                                 cost=got.requested, records=len(got.episode_ids))
        if not chosen:
            return 0
        cid = f'{plan.plan_id}-add-{"+".join(chosen)}'
        features = tuple(core.objects.input_features) + tuple(chosen)
        pool = [s.episode_id for s in ev.samples] + list(got.episode_ids)
        answer = await self.port.learn(LearnSpec(
            features=features, train_ids=tuple(pool), candidate_id=cid, plan_id=plan.plan_id,
            operation=OP_ADD_INPUT_FEATURES, changed=tuple(chosen),
            evidence_ids=(record.evidence_id,), publish=True, seed=core.config.seed,
            model_type=core.objects.model.model_type, view_pairs=core.view_pairs()))
        objects = core.objects.with_inputs(features, cid)
        core.replace_objects(objects.with_model(answer.model, answer.model.validation_score, cid))
        return len(chosen)
