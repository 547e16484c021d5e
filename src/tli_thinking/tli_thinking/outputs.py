"""The outputs branch of the loop (no ROS): Y_t and M_t, new categories from evidence.

Evaluate: the open-set check of the situation's unlabelled observations with M_t (learning's
criterion: is an observation explained by the known classes?), published as an OpenSetCheck.
IdentifyNeed: at least `min_unexplained` unexplained observations not judged before
(``outputs/unexplained_observations``); one odd observation never is a need.

What a selected evidence source gives an outputs need: a pool of unexplained observations and
a space to group them in.

* a feature perception offers: the pool grouped on that feature alone;
* unknown sample clusters: the pool grouped on M_t's inputs;
* partial input matches: the pool plus unexplained observations of K_t near it in M_t's inputs;
* past similar tasks: the pool members lying in a category a past problem of this kind
  verified (its members' region in M_t's inputs), less the strays far from the rest;
* a noise control: a random subset of the pool;
* executions: nothing to group.

For every source that gives a pool the plan then collects what the category criteria need:
more unlabelled world episodes (does the kind recur?), another view of every pooled
observation (a transient anomaly does not persist), the known labelled categories. A widened
scope adds related unexplained history (shared inputs). Verify (`categories`): enough distinct
instances; no view of an instance in another cluster; seen before the plan and in its new
episodes; stable under subsampling; no wider than a known category *in M_t's input space*,
whatever the grouping space; and, through learning on instance-grouped train/check splits,
held-out members recalled without forgetting the known categories. UpdateObject: a generated
name, the members' labels to memory, M_t retrained with the model type reselected by
validation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
import math

import numpy as np

from tli_common.features import FeatureSet

from tli_thinking.categories import (assess_group, category_name, category_verdict, Group,
                                     GroupSpace, find_groups, instance_keys, instance_splits,
                                     random_groups, screen_group, split_persistent)
from tli_thinking.vocabulary import (Candidate, candidate_record, Evidence, evidence_record,
                                     Look, Plan, Retrieval, Situation, Verification)
from tli_thinking.port import (Criterion, DIRECT, FAILED, LabelRecord, LearnSpec, MEMORY,
                               OP_ADD_OUTPUTS, OpenSetRecord, PARTIAL_MATCHES, PAST_TASKS,
                               RANDOM_NOISE, Request, SHARED_INPUTS, SHARED_OUTPUTS, SUCCESSFUL,
                               TRAIN, Verdict, WORLD)
from tli_thinking.reasoning import (accuracy, COMPONENT_OUTPUTS, identify_output_need, Need)

NEIGHBOURS = 4
# criteria more observations of the same kind can settle
SETTLED_BY_MORE = frozenset({'instances', 'stability', 'new_recall'})
BEFORE_PLAN = 'before-plan'


@dataclass
class OutputsEvaluation:
    known: list[FeatureSet]                 # the situation's labelled observations
    checked: dict[str, FeatureSet]          # unlabelled observations M_t could judge
    unexplained: set[str]
    fresh: set[str]                         # unexplained, not judged before


@dataclass
class OutputsRetrieval:
    space: tuple[str, ...] = ()             # the grouping space (feature names)
    pool: dict[str, FeatureSet] = field(default_factory=dict)
    regions: list[tuple[np.ndarray, float]] = field(default_factory=list)   # past categories
    noise: bool = False
    groups: bool = True                     # the source gives something to group


@dataclass
class OutputsMaterial:
    groups: list[Group]
    known: list[FeatureSet]
    features: list[str]
    evidence_ids: tuple[str, ...]
    # what the groups were formed from (Verify may grow it with more evidence)
    pool: dict[str, FeatureSet] = field(default_factory=dict)
    unexplained: set[str] = field(default_factory=set)
    evaluation: OutputsEvaluation | None = None
    # other views of the known labelled episodes -> the label of the one each shows again
    known_views: dict[str, str] = field(default_factory=dict)


class OutputsBranch:
    component = 'outputs'
    target = COMPONENT_OUTPUTS
    waits = False
    pends = False

    def __init__(self, core) -> None:
        self.core = core
        self.source_of: dict[str, str] = {}    # episode -> evidence it was collected as
        self.examined: set[str] = set()        # unexplained episodes already judged
        self.judged: set[str] = set()          # ... by the open problem (examined once closed)
        self.rejected_groups: dict[str, int] = {}   # rejected group -> its size
        self.names: set[str] = set()           # every category name generated so far
        self.past_labels: dict[str, str] = {}  # related episode -> its category Y_t lacks
        self.novelty: dict[str, float] = {}    # episode -> novelty score / threshold (M_t's)
        self.disputes: set[str] = set()        # disputed instances looked at once more
        self.known_views: dict[str, str] = {}  # other view of a labelled episode -> that one
        self.rejected_members: set[str] = set()   # members of the open problem's rejected groups
        self._last: OutputsEvaluation | None = None

    @property
    def port(self):
        return self.core.port

    @property
    def views(self) -> dict[str, str]:
        """Other-view episode -> the episode it shows again (the core's)."""
        return self.core.views

    def reset(self) -> None:
        """A new task: nothing of it has been judged yet."""
        self.examined = set()
        self.judged = set()
        self.novelty = {}
        self.known_views = {}
        self.rejected_members = set()

    def closed(self, problem) -> None:
        """A problem is closed: what it judged is examined (a need again only with new
        unexplained evidence); while it is open, its pool is the need it works on."""
        self.examined |= self.judged
        self.judged = set()
        self.rejected_members = set()

    def _features(self) -> list[str]:
        return list(self.core.objects.model.input_features)

    def _seed(self) -> int:
        return self.core.config.seed * 1000 + self.core.cycles

    # --- Evaluate / IdentifyNeed -----------------------------------------------------------

    async def _open_set(self, samples: Sequence[FeatureSet]) -> tuple[set[str], dict]:
        """Open-set check of unlabelled observations with M_t (published); observations M_t
        cannot read are logged and left out."""
        needed = set(self._features())
        usable = {}
        for fs in samples:
            if fs.label:
                continue
            if not needed <= set(fs.features):
                self.port.log('warning', f'open-set check skips {fs.episode_id}: it lacks '
                                         f'{sorted(needed - set(fs.features))}')
                continue
            if not all(np.all(np.isfinite(fs.features[n])) for n in needed):
                self.port.log('warning', f'open-set check skips {fs.episode_id}: non-finite')
                continue
            usable[fs.episode_id] = fs
        if not usable:
            return set(), {}
        objects = self.core.objects
        answer = await self.port.recognize_open(list(usable.values()), objects.model.model_id)
        self.port.publish(OpenSetRecord(answer.model_id, tuple(objects.outputs), answer))
        if answer.threshold > 0 and math.isfinite(answer.threshold):
            self.novelty.update({e: s / answer.threshold
                                 for e, s in zip(answer.episode_ids, answer.scores)})
        return {e for e, ok in zip(answer.episode_ids, answer.explained) if not ok}, usable

    async def evaluate(self, situation: Situation) -> OutputsEvaluation:
        everything = await self.core.situation_observations(situation, labelled_only=False)
        known = [s for s in everything if s.label]
        unexplained, checked = await self._open_set([s for s in everything if not s.label])
        self._last = OutputsEvaluation(known, checked, unexplained, unexplained - self.examined)
        return self._last

    def identify_need(self, ev: OutputsEvaluation) -> Need | None:
        return identify_output_need(len(ev.unexplained), len(ev.fresh), len(ev.checked),
                                    self.core.objects.outputs, self.core.config.min_unexplained)

    def direct_records(self, ev: OutputsEvaluation) -> int:
        return len(ev.unexplained)

    def sources(self, need: Need, ev: OutputsEvaluation) -> list[str]:
        return self.core.sources(ev.known + list(ev.checked.values()))

    # --- PlanEvidence ----------------------------------------------------------------------

    def _space_of(self, source: str, ev: OutputsEvaluation) -> tuple[str, ...]:
        offered = set.intersection(*(set(s.features) for s in ev.known)) if ev.known else set()
        if source in offered:
            return (source,)
        return tuple(self._features())

    async def screen(self, need: Need, ev: OutputsEvaluation,
                     sources: Sequence[str]) -> dict[str, float]:
        """The evidence at hand: a first look at the pool grouped in each source's space (no
        other views yet): the share of the first-look criteria (instances, stability, spread in
        M_t's inputs) its largest group passes."""
        pool = {e: ev.checked[e] for e in ev.unexplained}
        if len(pool) < self.core.config.category.min_instances or not ev.known:
            return {}
        scores = {}
        model = self._model_space(pool, ev)
        for source in sources:
            if source in (SUCCESSFUL, FAILED, PAST_TASKS, RANDOM_NOISE, PARTIAL_MATCHES):
                continue
            space = self._space_of(source, ev)
            groups = self._group(pool, ev, space, {e: e for e in pool}, self._seed(), model)
            if not groups:
                scores[source] = 0.0
                continue
            best = max(groups, key=lambda g: len(g.instances))
            passed = {c.name for c in screen_group(best, self.core.config.category) if c.passed}
            scores[source] = len(passed & {'instances', 'stability', 'spread_ratio'}) / 3.0
        return scores

    def _model_space(self, pool: Mapping[str, FeatureSet], ev: OutputsEvaluation) -> GroupSpace:
        features = self._features()
        return GroupSpace({e: s.vector(features) for e, s in pool.items()},
                          np.vstack([s.vector(features) for s in ev.known]),
                          [s.label for s in ev.known])

    def _group(self, pool: Mapping[str, FeatureSet], ev: OutputsEvaluation,
               space: Sequence[str], views: Mapping[str, str], seed: int,
               model: GroupSpace, prefix: str = 'group') -> list[Group]:
        names = list(space)
        return find_groups({e: s.vector(names) for e, s in pool.items()},
                           np.vstack([s.vector(names) for s in ev.known]),
                           [s.label for s in ev.known], views,
                           {e: self.source_of.get(e, BEFORE_PLAN) for e in pool},
                           self.core.config.category, seed, prefix=prefix, model_space=model)

    async def retrieve(self, need: Need, ev: OutputsEvaluation, source: str,
                       scope: str) -> Retrieval:
        pool = {e: ev.checked[e] for e in sorted(ev.unexplained)}
        related: list[FeatureSet] = []
        if scope != DIRECT:
            related = await self._related(ev, pool, scope)
            if not related:
                return Retrieval(records=0)
        payload = OutputsRetrieval(space=self._space_of(source, ev))
        payload.pool = {**pool, **{s.episode_id: s for s in related}}
        if source in (SUCCESSFUL, FAILED):
            executions = await self.port.executions()
            n = sum(e.goal_reached == (source == SUCCESSFUL) for e in executions)
            return Retrieval(records=n, payload=OutputsRetrieval(groups=False))
        if source == PARTIAL_MATCHES:
            extra = [s for s in await self._related(ev, payload.pool, SHARED_INPUTS)
                     if s.episode_id not in payload.pool]
            if not extra and not related:
                return Retrieval(records=0)
            payload.pool.update({s.episode_id: s for s in extra})
        elif source == PAST_TASKS:
            payload.regions = await self._past_regions(need)
            if not payload.regions:
                return Retrieval(records=0)
        elif source == RANDOM_NOISE:
            payload.noise = True
        return Retrieval(records=len(payload.pool),
                         related=tuple(s.episode_id for s in related), payload=payload)

    async def _related(self, ev: OutputsEvaluation, pool: Mapping[str, FeatureSet],
                       relation: str) -> list[FeatureSet]:
        """Unexplained observations of K_t related to the pool (not in the situation)."""
        features = self._features()
        own = set(ev.checked) | {s.episode_id for s in ev.known}
        if relation == SHARED_INPUTS and pool:
            rows = np.vstack([s.vector(features) for s in pool.values()])
            found = await self.port.related_observations(features=features, rows=rows,
                                                         max_results=NEIGHBOURS + len(own))
        elif relation == SHARED_OUTPUTS and pool:
            # observations M_t gives the same labels as the pool's (the ones it forces them into)
            answer = await self.port.recognize_open(list(pool.values()),
                                                    self.core.objects.model.model_id)
            found = await self.port.related_observations(
                features=features, rows=np.vstack([s.vector(features) for s in pool.values()]),
                max_results=NEIGHBOURS * 4 + len(own))
            predicted = set(answer.labels)
            if found:
                again = await self.port.recognize_open(found, self.core.objects.model.model_id)
                found = [s for s, label in zip(found, again.labels) if label in predicted]
        else:
            return []
        # the ones Y_t does not explain: unlabelled, or labelled with a category Y_t lacks (one
        # a past problem verified, which a task started again from O_0 does not know); a
        # label of Y_t's is that category's already
        outputs = set(self.core.objects.outputs)
        fresh = {s.episode_id: s for s in found if s.episode_id not in own
                 and s.episode_id not in pool and s.label not in outputs}
        self.past_labels.update({e: s.label for e, s in fresh.items() if s.label})
        unexplained, checked = await self._open_set(
            [FeatureSet(s.episode_id, s.stamp_ns, s.features) for s in fresh.values()])
        return [checked[e] for e in sorted(unexplained)]

    async def _past_regions(self, need: Need) -> list[tuple[np.ndarray, float]]:
        """Where the categories past problems of this kind verified lie in M_t's inputs."""
        context = f'{self.component}/{need.kind}'
        features = self._features()
        regions = []
        for update in await self.port.past_updates():
            if update.context != context or not update.episode_ids:
                continue
            members = [s for s in await self.port.observations(list(update.episode_ids))
                       if all(n in s.features for n in features)]
            if len(members) < 2:
                continue
            X = np.vstack([s.vector(features) for s in members])
            centre = X.mean(axis=0)
            regions.append((centre, float(2.0 * np.max(np.linalg.norm(X - centre, axis=1)))))
        return regions

    def requests(self, plan: Plan, ev: OutputsEvaluation) -> tuple[Request, ...]:
        payload = plan.retrieval.payload
        if not payload.groups:
            return (Request(plan.source, plan.retrieval.records, TRAIN,
                            f'{plan.source} from memory'),)
        config = self.core.config
        batch = config.evidence_batch if config.category_batch < 0 else config.category_batch
        views = self._needs_view(set(payload.pool))
        out = [Request(WORLD, batch, TRAIN, 'more unlabelled episodes: does the unexplained '
                                            'kind recur, and in how many instances?'),
               Request(WORLD, len(views), TRAIN, 'another view of every pooled observation: a '
                                                  'transient anomaly does not persist (the list '
                                                  'grows with the new unexplained ones)',
                       episode_ids=tuple(views)),
               Request(MEMORY, len(ev.known), TRAIN, 'the labelled known categories, to '
                                                      'compare the groups with and to check '
                                                      'for forgetting')]
        if plan.retrieval.related:
            out.append(Request(MEMORY, len(plan.retrieval.related), TRAIN,
                               'related unexplained history'))
        return tuple(out)

    def _needs_view(self, unexplained: set[str]) -> list[str]:
        seen = set(self.views.values()) | set(self.views)
        return sorted(e for e in unexplained if e not in seen)[:self.core.config.review_limit]

    # --- Collect / ConstructData -----------------------------------------------------------

    async def collect(self, plan: Plan, ev: OutputsEvaluation) -> Evidence:
        core = self.core
        payload: OutputsRetrieval = plan.retrieval.payload
        evidence = Evidence(records=plan.retrieval.records, related=plan.retrieval.related)
        if not payload.groups:
            evidence.evidence_ids.append(evidence_record(
                core, plan, 'history', MEMORY, TRAIN, [], cost=0.1 * plan.retrieval.records,
                records=plan.retrieval.records).evidence_id)
            evidence.payload = {}
            return evidence
        for e in payload.pool:
            self.source_of.setdefault(e, BEFORE_PLAN)
        if plan.retrieval.related:
            evidence.evidence_ids.append(evidence_record(
                core, plan, 'related', MEMORY, TRAIN, plan.retrieval.related,
                cost=0.1 * len(plan.retrieval.related), records=len(plan.retrieval.related),
                related=plan.retrieval.related).evidence_id)
        pool = dict(payload.pool)
        unexplained = set(pool)
        batch = next(r for r in plan.requests if r.source == WORLD and not r.episode_ids)
        evidence.evidence_ids += await self._gather(plan, pool, unexplained, batch.count)
        evidence.payload = {'pool': pool, 'unexplained': unexplained}
        evidence.records = len(pool)
        return evidence

    async def _gather(self, plan: Plan, pool: dict[str, FeatureSet], unexplained: set[str],
                      count: int, suffix: str = '', again: Sequence[str] = ()) -> list[str]:
        """`count` unlabelled world episodes, then another view of every unexplained pooled
        observation without one and of every instance in `again` (the episode it was first
        seen in): the evidence ids. `pool` grows by the new unexplained episodes and every
        other view, `unexplained` by the ones M_t does not explain."""
        core = self.core
        ids = []
        if count > 0:
            got = await self.port.collect_episodes(count, labelled=False)
            record = evidence_record(core, plan, f'train{suffix}', WORLD, TRAIN, got.episode_ids,
                                     cost=got.requested, records=len(got.episode_ids))
            ids.append(record.evidence_id)
            for e in got.episode_ids:
                self.source_of.setdefault(e, record.evidence_id)
            fresh = await self.port.observations(list(got.episode_ids))
            found, checked = await self._open_set(fresh)
            pool.update({e: checked[e] for e in found})
            unexplained |= found
        views = self._needs_view(unexplained & set(pool))
        views += [k for k in again if k not in views]
        if views:
            got = await self.port.collect_episodes(len(views), labelled=False,
                                                   revisit_ids=views)
            record = evidence_record(core, plan, f'views{suffix}', WORLD, TRAIN, got.episode_ids,
                                     cost=got.requested, records=len(got.episode_ids),
                                     revisit_of=[got.revisit_of[e] for e in got.episode_ids])
            ids.append(record.evidence_id)
            self.core.note_views(got.revisit_of)
            for e in got.episode_ids:
                self.source_of.setdefault(e, record.evidence_id)
            again = await self.port.observations(list(got.episode_ids))
            found, checked = await self._open_set(again)
            pool.update(checked)
            unexplained |= found
        return ids

    async def construct_data(self, plan: Plan, evidence: Evidence,
                             ev: OutputsEvaluation) -> OutputsMaterial:
        """D_t: the persistent unexplained views (in both views unexplained) grouped in the
        source's space, against the known labelled categories."""
        if not evidence.payload:
            return OutputsMaterial([], ev.known, self._features(), tuple(evidence.evidence_ids))
        return self._material(plan, ev, evidence.payload['pool'],
                              evidence.payload['unexplained'], tuple(evidence.evidence_ids),
                              f'{plan.plan_id}-group')

    def _material(self, plan: Plan, ev: OutputsEvaluation, pool: dict[str, FeatureSet],
                  unexplained: set[str], evidence_ids: tuple[str, ...],
                  prefix: str) -> OutputsMaterial:
        features = self._features()
        persistent, transient = split_persistent(
            unexplained, {a: b for a, b in self.views.items() if a in pool and b in pool})
        payload: OutputsRetrieval = plan.retrieval.payload
        # A category is made of observations clearly outside the known categories: a view
        # just beyond the open-set threshold (below `min_novelty` times it, where the known
        # categories' own odd observations lie) joins no group.
        floor = self.core.config.category.min_novelty
        faint = {e for e in persistent if self.novelty.get(e, 0.0) < floor}
        kept = {e: pool[e] for e in persistent if e not in faint}
        if payload.regions:
            kept = {e: s for e, s in kept.items()
                    if any(np.linalg.norm(s.vector(features) - c) <= r
                           for c, r in payload.regions)}
        seed = self._seed()
        groups: list[Group] = []
        if kept and ev.known:
            model = self._model_space(kept, ev)
            if payload.noise or payload.regions:
                members = sorted(kept)
                if payload.noise:
                    rng = np.random.default_rng([seed, 0x0715])
                    size = int(rng.integers(1, len(members) + 1))
                    members = sorted(rng.choice(members, size=size, replace=False).tolist())
                space = GroupSpace({e: s.vector(features) for e, s in kept.items()},
                                   np.vstack([s.vector(features) for s in ev.known]),
                                   [s.label for s in ev.known])
                groups = [assess_group(f'{prefix}-0', members, space, self.views,
                                       {e: self.source_of.get(e, BEFORE_PLAN) for e in kept},
                                       self.core.config.category, seed, model)]
                if payload.regions:
                    # what lies in a past category's region, without the strays that lie there
                    # too but far from the rest (the noise control stays as drawn)
                    groups = [self._consolidate(g, kept, ev, features, model, seed)
                              for g in groups]
            else:
                groups = self._group(kept, ev, payload.space, self.views, seed, model, prefix)
                if tuple(payload.space) != tuple(features):
                    groups = [self._consolidate(g, kept, ev, payload.space, model, seed)
                              for g in groups]
        groups = [replace(g, novelty=float(np.median([self.novelty.get(e, 0.0)
                                                      for e in g.members]))
                          if g.members else 0.0)
                  for g in groups]
        # a category answers this need only if it holds some of what is unexplained here (the
        # situation's, or what the plan collected from the world now): a group of related
        # history alone is another task's kind (related scopes bring those in too)
        history = set(plan.retrieval.related)
        if history:
            keys = instance_keys(sorted(kept), self.views)
            alone = [g for g in groups if all(keys.get(e, e) in history for e in g.members)]
            if alone:
                self.port.log('info', f'{len(alone)} group(s) of related history alone set '
                                      'aside: they explain nothing of this situation')
            groups = [g for g in groups if g not in alone]
        grouped = {e for g in groups for e in g.members}
        self.judged |= set(transient) | (unexplained - grouped)
        self.port.log('info', f'{len(unexplained)} unexplained, {len(transient)} transient, '
                              f'{len(persistent)} persistent views ({len(faint)} of them '
                              f'faint) in {len(groups)} group(s)')
        groups.sort(key=lambda g: (-len(g.instances), g.group_id))
        return OutputsMaterial(groups, ev.known, features, evidence_ids, pool, unexplained, ev)

    def _consolidate(self, group: Group, kept: Mapping[str, FeatureSet],
                     ev: OutputsEvaluation, space: Sequence[str], model: GroupSpace,
                     seed: int) -> Group:
        """A group found in another space than M_t's inputs, or taken whole from a past
        category's region, made a category of the recognition relation: members farther from
        their median in M_t's inputs than the grouping distance (a stray that only the one
        feature, or the region's margin, put there) leave it. In a group whose clusters the
        views of its instances linked, each member is measured against its own pose's median:
        a kind seen lying and standing keeps both."""
        if not group.members:
            return group
        limit = self.core.config.category.link_ratio * model.typical
        members = []
        for pose in group.poses or (group.members,):
            Z = model.Z[np.array([model.row[e] for e in pose])]
            distance = np.linalg.norm(Z - np.median(Z, axis=0), axis=1)
            members += [e for e, d in zip(pose, distance) if d <= limit]
        if len(members) == len(group.members):
            return group
        names = list(space)
        source = GroupSpace({e: s.vector(names) for e, s in kept.items()},
                            np.vstack([s.vector(names) for s in ev.known]),
                            [s.label for s in ev.known])
        return assess_group(group.group_id, sorted(members), source, self.views,
                            {e: self.source_of.get(e, BEFORE_PLAN) for e in kept},
                            self.core.config.category, seed, model, group.poses)

    # --- Learn / Verify / UpdateObject -----------------------------------------------------

    async def learn(self, plan: Plan, material: OutputsMaterial) -> Candidate:
        if not material.groups:
            few = plan.retrieval.records < 2 * self.core.config.category.min_instances
            return Candidate(f'{plan.plan_id}-none', None,
                             'no group among the unexplained observations of this evidence'
                             if plan.retrieval.payload.groups
                             else 'nothing in this evidence to form a category from',
                             inconclusive=few and plan.retrieval.payload.groups)
        name = category_name(tuple(self.core.objects.outputs) + tuple(sorted(self.names)))
        return Candidate(f'{material.groups[0].group_id}-add-output', (name, material.groups))

    async def verify(self, plan: Plan, candidate: Candidate,
                     material: OutputsMaterial) -> Verification:
        """Every group in turn (see `_verify_groups`). When one of them failed view consistency
        because of disputed instances (as many views in another cluster as in it), and
        otherwise only what more observations settle, thinking looks at each of those
        instances once more (up to `category_dispute_views` times per plan) and forms and
        verifies the groups again: the third view decides where an instance belongs. When one
        failed only criteria that more observations of the same kind can settle (stability,
        new-category recall, with or without too few instances; too few instances alone is what
        a wider scope is for), up to `category_extensions` more unlabelled world batches are
        collected, with other views, and the groups are formed and verified again."""
        config = self.core.config
        name, groups = candidate.payload
        looks: list[Look] = []
        verdict, unsettled, disputed = await self._verify_groups(plan, candidate, material,
                                                                 name, groups, looks)
        batch = next((r.count for r in plan.requests if r.source == WORLD and not r.episode_ids),
                     0)
        extensions = config.category_extensions if batch > 0 else 0
        disputes = config.category_dispute_views
        step = 1
        while not verdict.accepted:
            if disputed and disputes > 0:
                disputes -= 1
                self.disputes |= set(disputed[1])
                why = (f'{disputed[0]} failed view consistency on {len(disputed[1])} disputed '
                       'instance(s): each looked at once more')
                count, again = 0, disputed[1]
            elif unsettled and extensions > 0:
                extensions -= 1
                why = f'{unsettled[0]} failed {unsettled[1]} only: one more evidence batch'
                count, again = batch, ()
            else:
                break
            step += 1
            ids = await self._gather(plan, material.pool, material.unexplained, count,
                                     f'-{step}', again)
            grown = self._material(plan, material.evaluation, material.pool,
                                   material.unexplained, material.evidence_ids + tuple(ids),
                                   f'{plan.plan_id}-x{step}-group')
            material.evidence_ids = grown.evidence_ids
            if not grown.groups:
                break
            self.port.log('info', f'{why}; groups verified again with {len(ids)} more '
                                  'evidence record(s)')
            self._reject_group(candidate, material, verdict, candidate.payload[2], looks)
            material.groups = grown.groups
            verdict, unsettled, disputed = await self._verify_groups(
                plan, candidate, material, name, grown.groups, looks)
        return Verification(verdict, looks)

    def _reject_group(self, candidate: Candidate, material: OutputsMaterial, verdict: Verdict,
                      group: Group, looks: list[Look]) -> None:
        """A group rejected before the next group (or the next evidence): kept, and its verdict
        one of the verification's earlier looks."""
        looks.append(Look(candidate.candidate_id, verdict, tuple(material.evidence_ids)))
        self.rejected_groups[group.group_id] = len(group.members)
        self.judged |= set(group.members)
        self.rejected_members |= set(group.members)

    async def _verify_groups(self, plan: Plan, candidate: Candidate, material: OutputsMaterial,
                             name: str, groups: Sequence[Group], looks: list[Look]
                             ) -> tuple[Verdict, tuple[str, list[str]] | None,
                                        tuple[str, tuple[str, ...]] | None]:
        """Every group in turn (largest first) until one passes all criteria; the groups before
        it are earlier looks (`looks`), the last one is the verdict. Also the
        first group (its id, the failed criteria) that more evidence may settle, and the
        first (its id, the instances to look at again) that another view of its disputed
        instances may settle, if any."""
        verdict = None
        short = False
        unsettled = None
        disputed = None
        for index, group in enumerate(groups):
            if verdict is not None:   # the previous group was rejected
                self._reject_group(candidate, material, verdict, groups[index - 1], looks)
            candidate.candidate_id = f'{group.group_id}-add-output'
            own = self._name_of(group, name)
            candidate.payload = (own, groups, group)
            self.port.publish(candidate_record(
                plan, candidate, OP_ADD_OUTPUTS, outputs=(own,), episode_ids=group.members,
                evidence_ids=material.evidence_ids))
            verdict = await self._verify_group(plan, group, own, material)
            failed = {c.name for c in verdict.criteria if not c.passed}
            short = short or failed == {'instances'}
            if verdict.accepted:
                return verdict, None, None
            if unsettled is None and failed <= SETTLED_BY_MORE and not failed <= {'instances'}:
                unsettled = (group.group_id, sorted(failed))
            again = self._disputed(group)
            if disputed is None and again and 'view_consistency' in failed \
                    and failed - {'view_consistency'} <= SETTLED_BY_MORE:
                disputed = (group.group_id, again)
        few = plan.retrieval.records < 2 * self.core.config.category.min_instances
        return replace(verdict, inconclusive=short or few), unsettled, disputed

    def _disputed(self, group: Group) -> tuple[str, ...]:
        """The group's disputed instances not yet looked at again, when another view of each
        could make it consistent enough (were they all to fall in it)."""
        again = tuple(k for k in group.disputed if k not in self.disputes)
        if not again:
            return ()
        reachable = group.view_consistency + len(again) / len(group.instances)
        return again if reachable >= self.core.config.category.min_view_consistency else ()

    def _name_of(self, group: Group, generated: str) -> str:
        """The name a group would get: the category a past problem verified when the group
        holds members labelled with it (the robot meets a category again that a task started
        from O_0 does not know; a new name would relabel its members; with several, the one
        most of the labelled instances carry), else the generated one."""
        keys = instance_keys(group.members, self.views)
        votes: dict[str, set[str]] = {}
        for e in group.members:
            label = self.past_labels.get(e, '')
            if label and label not in self.core.objects.outputs:
                votes.setdefault(label, set()).add(keys[e])
        if not votes:
            return generated
        return max(votes.items(), key=lambda kv: (len(kv[1]), kv[0]))[0]

    async def _verify_group(self, plan: Plan, group: Group, name: str,
                            material: OutputsMaterial) -> Verdict:
        criteria = self.core.config.category
        protocol = self.core.config.verify
        screen = screen_group(group, criteria)
        recalls, base, cand = [], [], []
        known = material.known
        features = material.features
        seed = self._seed()
        if all(c.passed for c in screen):
            await self._view_known(plan, material)
            learnt = list(group.members) + self._odd_views(group, material)
            keys = instance_keys(learnt, self.views)
            by_instance: dict[str, list[str]] = {}
            for e in learnt:
                by_instance.setdefault(keys[e], []).append(e)
            assigned = {e: name for e in learnt}
            labels = {s.episode_id: s.label for s in known}
            splits = instance_splits([s.episode_id for s in known], [s.label for s in known],
                                     by_instance, protocol.repeats, protocol.holdout_fraction,
                                     seed)
            if material.known_views:
                # a known view goes with the episode it shows again, labelled as it
                labels.update(material.known_views)
                shown = {e: self.views[e] for e in material.known_views}

                def with_views(side: list[str]) -> list[str]:
                    ids = set(side)
                    return side + [e for e, o in shown.items() if o in ids]
                splits = [(with_views(train), with_views(check)) for train, check in splits]
            members = set(group.members)
            model_type = self.core.objects.model.model_type
            for k, (train, check) in enumerate(splits):
                # the known side: neither the group's members nor its odd views
                known_train = [e for e in train if e not in assigned]
                known_check = [e for e in check if e not in assigned]
                # both sides learn the same variations, none from a view they are checked on
                pairs = self.core.view_pairs(set(check))
                rb = await self.port.learn(LearnSpec(
                    features=tuple(features), train_ids=tuple(known_train),
                    check_ids=tuple(known_check), seed=seed + k, model_type=model_type,
                    assigned=material.known_views, plan_id=plan.plan_id,
                    predictions_only=True, view_pairs=pairs))
                rc = await self.port.learn(LearnSpec(
                    features=tuple(features), train_ids=tuple(train), check_ids=tuple(check),
                    seed=seed + k, model_type=model_type,
                    assigned={**material.known_views, **assigned}, plan_id=plan.plan_id,
                    predictions_only=True, view_pairs=pairs))
                base.append(accuracy(list(rb.predictions), [labels[e] for e in rb.check_ids]))
                predicted = dict(zip(rc.check_ids, rc.predictions))
                cand.append(accuracy([predicted[e] for e in known_check if e in predicted],
                                     [labels[e] for e in known_check if e in predicted]))
                held = [e for e in check if e in members and e in predicted]
                recalls.append(float(np.mean([predicted[e] == name for e in held]))
                               if held else 0.0)
        verdict = category_verdict(screen, recalls, base, cand, criteria)
        if verdict.accepted:
            swallowed = await self._swallowed(plan, group, name, material, assigned, seed)
            verdict = category_verdict(screen, recalls, base, cand, criteria, swallowed)
        return Verdict(
            accepted=verdict.accepted, reason=verdict.reason,
            criteria=tuple(Criterion(c.name, float(c.value), float(c.threshold), bool(c.passed))
                           for c in verdict.criteria),
            baseline_scores=tuple(base), candidate_scores=tuple(cand),
            mean_improvement=float(np.mean(np.subtract(cand, base))) if base else math.nan,
            holdout_candidate=float(np.mean(recalls)) if recalls else math.nan)

    async def _swallowed(self, plan: Plan, group: Group, name: str, material: OutputsMaterial,
                         assigned: Mapping[str, str], seed: int) -> float | None:
        """The share of the other persistently unexplained observations (both views unexplained
        by M_t, clearly: at least `category.min_novelty` times the threshold, of none of the
        group's instances: another kind's, or the same distractor seen twice) that the
        candidate model, trained on everything with its open-set detector, explains as a known
        category; None with fewer than two of them. Adding a category moves the detector's
        statistics; the known categories may not grow over what is clearly unknown (a view
        just beyond the threshold may fall either side of it after any retraining)."""
        views = {a: b for a, b in self.views.items()
                 if a in material.pool and b in material.pool}
        persistent, _ = split_persistent(material.unexplained, views)
        instances = set(group.instances)
        keys = instance_keys(persistent, self.views)
        floor = self.core.config.category.min_novelty
        others = [e for e in persistent if keys[e] not in instances and e not in assigned
                  and self.novelty.get(e, 0.0) >= floor]
        if len(others) < 2:
            return None
        known = [s.episode_id for s in material.known]
        answer = await self.port.learn(LearnSpec(
            features=tuple(material.features),
            train_ids=tuple(known + sorted(material.known_views) + sorted(assigned)),
            check_ids=tuple(others), seed=seed, model_type=self.core.objects.model.model_type,
            assigned={**material.known_views, **assigned}, plan_id=plan.plan_id,
            view_pairs=self.core.view_pairs(set(others))))
        if not answer.explained:
            return None
        swallowed = [ok and label != name for ok, label in zip(answer.explained,
                                                                answer.predictions)]
        return float(np.mean(swallowed))

    async def _view_known(self, plan: Plan, material: OutputsMaterial) -> None:
        """With `category_odd_views`, before the first group is learnt: another view of every
        labelled known episode that has none yet (at most `review_limit`, once per task),
        labelled as the episode it shows again, into `material.known_views`: the known
        categories' counterpart of a new category's odd views, and what Verify checks
        forgetting on."""
        if not self.core.config.category_odd_views:
            return
        labels = {s.episode_id: s.label for s in material.known}
        viewed = set(self.known_views.values())
        targets = sorted(e for e in labels if e not in viewed and e not in self.views)
        targets = targets[:max(0, self.core.config.review_limit - len(viewed))]
        if targets:
            got = await self.port.collect_episodes(len(targets), labelled=False,
                                                   revisit_ids=targets)
            record = evidence_record(self.core, plan, 'known-views', WORLD, TRAIN,
                                     got.episode_ids, cost=got.requested,
                                     records=len(got.episode_ids),
                                     revisit_of=[got.revisit_of[e] for e in got.episode_ids])
            material.evidence_ids += (record.evidence_id,)
            self.core.note_views(got.revisit_of)
            features = self._features()
            readable = [s.episode_id for s in await self.port.observations(
                list(got.episode_ids)) if all(n in s.features for n in features)]
            self.known_views.update({e: got.revisit_of[e] for e in readable})
        material.known_views = {e: labels[k] for e, k in self.known_views.items()
                                if k in labels}

    def _odd_views(self, group: Group, material: OutputsMaterial) -> list[str]:
        """The views of the group's instances in no group (an occluded or blurred view of the
        same object seen again), when `category_odd_views`; else none."""
        if not self.core.config.category_odd_views:
            return []
        instances = set(group.instances)
        grouped = {e for g in material.groups for e in g.members}
        pool = sorted(e for e in material.pool if e not in grouped)
        keys = instance_keys(pool, self.views)
        return [e for e in pool if keys[e] in instances]

    async def update_object(self, plan: Plan, candidate: Candidate, material: OutputsMaterial,
                            verdict: Verdict) -> None:
        name, _, group = candidate.payload
        # The groups this problem rejected were judged with the M_t the category changes:
        # still unexplained by the new one, they are a need again (a second kind whose group
        # fell short beside the first one's): once per update. Strays and transient views stay
        # examined.
        self.judged -= self.rejected_members - set(group.members)
        self.judged |= set(group.members)
        # One view per instance and pose becomes a labelled member: two views of one object in
        # one look are not two samples, and twins would make every cross-validation (model
        # selection, the novelty calibration) optimistic; in two looks (a capsule lying and
        # standing, the group's poses) they are no twins. (Its odd views, in no cluster, are
        # left out unless the known categories learn their own odd views beside them: learnt
        # as the kind's alone, occluded or blurred known objects are called the new category,
        # and the known kinds are forgotten; docs/measurements.md.)
        keys = instance_keys(group.members, self.views)
        pose_of = {e: i for i, pose in enumerate(group.poses) for e in pose}
        first: dict[tuple[str, int], str] = {}
        for e in sorted(group.members, key=lambda e: (e != keys[e], e)):
            first.setdefault((keys[e], pose_of.get(e, 0)), e)
        members = sorted(set(first.values()) | set(self._odd_views(group, material)))
        await self.add_category(name, members,
                                [s.episode_id for s in material.known], material.features,
                                plan.plan_id, candidate.candidate_id, material.evidence_ids,
                                verdict.holdout_candidate, material.known_views)

    async def add_category(self, name: str, members: list[str], known_ids: list[str],
                           features: list[str], plan_id: str, candidate_id: str,
                           evidence_ids: Sequence[str], reliability: float,
                           known_views: Mapping[str, str] | None = None) -> None:
        """Y_t + {name}, M_t retrained with the model type reselected by validation, R_t
        rebuilt; the members' labels (and those of `known_views`, other views of known
        episodes labelled as the episode each shows again) go to memory as thinking's
        feedback."""
        core = self.core
        self.names.add(name)
        known_views = dict(known_views or {})
        answer = await self.port.learn(LearnSpec(
            features=tuple(features),
            train_ids=tuple(known_ids + sorted(known_views) + members),
            cv_folds=core.config.cv_folds, candidate_id=candidate_id, plan_id=plan_id,
            operation=OP_ADD_OUTPUTS, publish=True, evidence_ids=tuple(evidence_ids),
            model_type='', select_model_type=True, seed=self._seed(),
            assigned={**known_views, **{e: name for e in members}},
            view_pairs=self.core.view_pairs()))
        for label in sorted(set(known_views.values())):
            self.port.publish(LabelRecord(
                tuple(sorted(e for e, v in known_views.items() if v == label)), label))
        self.port.publish(LabelRecord(tuple(members), name))
        model = answer.model
        core.replace_objects(core.objects.with_model(
            model, model.validation_score if math.isfinite(model.validation_score)
            else reliability, candidate_id))
        await self.port.wait_labelled(sorted(known_views) + members)
        tried = ', '.join(f'{t} {a:.3f}' for t, a in answer.model_types.items())
        self.port.log('info', f'Y_t now {list(core.objects.outputs)}; model type '
                              f'{model.model_type!r} selected by validation ({tried})')

    def rejected(self, plan: Plan, candidate: Candidate, material: OutputsMaterial,
                 verdict: Verdict) -> None:
        if candidate.payload is not None:
            group = candidate.payload[2] if len(candidate.payload) > 2 else None
            if group is not None:
                self.rejected_groups[group.group_id] = len(group.members)
                self.judged |= set(group.members)
                self.rejected_members |= set(group.members)
        for group in material.groups:
            self.judged |= set(group.members)

    # --- the random-expansion baseline -----------------------------------------------------

    def plan_unverified(self, plan: Plan, ev: OutputsEvaluation) -> None:
        plan.selection = 'random expansion (no evidence, no verification)'

    async def expand_unverified(self, plan: Plan, ev: OutputsEvaluation) -> int:
        """Decide at random whether to create categories and which first-look candidates
        become them, without more evidence and without verification; the number created."""
        core = self.core
        features = self._features()
        pool = {e: ev.checked[e].vector(features) for e in ev.unexplained}
        groups = random_groups(pool, np.vstack([s.vector(features) for s in ev.known]),
                               [s.label for s in ev.known], core.rng, core.config.category)
        self.examined |= ev.unexplained
        for index, members in enumerate(groups):
            name = category_name(tuple(core.objects.outputs) + tuple(sorted(self.names)))
            await self.add_category(name, members, [s.episode_id for s in ev.known], features,
                                    plan.plan_id, f'{plan.plan_id}-random-{index}-add-output',
                                    [], math.nan)
        return len(groups)
