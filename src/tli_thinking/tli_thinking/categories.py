"""Candidate output categories (ROS-free): from unexplained observations to a verified Y_t change.

A new category is never created from one odd observation. The steps, all on runtime data:

1. Persistence over views: every unexplained episode is looked at again (the world presents the
   same object once more). An episode whose other view is explained was a transient anomaly
   (a sensor glitch) and leaves the pool; only instances unexplained in both views stay.
2. Grouping: only views clearly outside the known categories are grouped (each view's novelty
   score at least `min_novelty` times the open-set threshold; the few known views still beyond
   the threshold lie from 1.01x to 2.3x, median 1.2-1.3x, a new object kind from 1.09x (a new
   shape) or 1.23x (a new colour), median 1.5-1.7x: `scripts/novelty_ratio.py`), by
   agglomerative clustering (scikit-learn, average linkage), standardised on the known labelled
   data, cut at a distance of `link_ratio` times the spread of a typical known category: a
   group is as tight as the categories the robot already knows. Both the standardisation and
   the known spread are taken from the labelled views that show their class
   (`reference_inliers`): a few odd labelled frames would widen every distance. A kind whose
   look depends on its pose falls into several clusters; with `link_share` > 0 (default 0.25)
   the views of one instance link them (`link_views`: an instance seen in two clusters is one
   object in two poses). Groups smaller than
   `min_instances` are noise, which is what unrelated odd objects are. (HDBSCAN was tried
   first; on a few dozen points it keeps only the densest core of a group.)
3. Verification of each group (`CategoryCriteria`): enough distinct instances; the views of an
   instance in the same group (a view in another cluster counts against it; a view that falls
   into no cluster, an outlier of the pool such as a colour-cast frame, does not: it is odd
   itself, and says nothing of where the instance's kind lies; an instance with as many views
   in another cluster as in the group is disputed, and thinking may look at it once more); seen
   in at least two evidence sources (before the plan and in the plan's new episodes: it
   recurs); clusterwise stability under subsampling (mean best Jaccard, Hennig 2007);
   compactness relative to the known categories; clearly outside the known ones (the members'
   median novelty score at least `min_novelty` times the open-set threshold, which the grouping
   floor already ensures for groups thinking forms); and, through learning, separable from the
   known categories without forgetting them on held-out splits (`category_verdict`).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
import math

import numpy as np
from sklearn.cluster import AgglomerativeClustering
from sklearn.preprocessing import StandardScaler

from tli_thinking.port import Criterion
from tli_thinking.reasoning import make_splits


@dataclass(frozen=True)
class CategoryCriteria:
    """What a group of unexplained observations must show before it becomes a category."""

    min_instances: int = 6            # distinct object instances (an instance has >= 1 views)
    min_view_consistency: float = 0.8  # instances more of whose views are in the group than
                                       # in other clusters
    min_sources: int = 2              # evidence sources the instances come from
    min_stability: float = 0.75       # mean best Jaccard over subsampled re-clusterings
    max_spread_ratio: float = 2.0     # group spread / median spread of the known categories
    link_ratio: float = 2.0           # grouping distance / median spread of the known categories
    link_share: float = 0.25          # clusters sharing this share of instances are one
                                      # kind (0: clusters are never joined)
    min_novelty: float = 1.07         # median novelty score of the members / the threshold
    min_new_recall: float = 0.9       # held-out members recognised as the new category
    max_forgetting: float = 0.05      # allowed loss of known-category accuracy on held-out data
    max_swallowed: float = 0.5        # share of the other clearly unexplained observations the
                                      # candidate model may explain as a known category
    resamples: int = 20
    subsample: float = 0.8


@dataclass(frozen=True)
class Group:
    """A candidate category: a dense group of persistently unexplained observations."""

    group_id: str
    members: tuple[str, ...]           # episode ids, every view
    instances: tuple[str, ...]         # instance keys (the first view's episode id)
    view_consistency: float
    sources: int
    stability: float
    spread_ratio: float
    novelty: float = math.inf          # median novelty of the members / the open-set threshold
    poses: tuple[tuple[str, ...], ...] = ()   # the members by the cluster their views linked
                                              # (one pose each; empty: not linked)
    disputed: tuple[str, ...] = ()     # instances with as many views elsewhere as here: another
                                       # view would decide where they belong


@dataclass(frozen=True)
class CategoryVerdict:
    accepted: bool
    reason: str
    criteria: tuple[Criterion, ...] = field(default_factory=tuple)


def split_persistent(unexplained: set[str], views: Mapping[str, str]
                     ) -> tuple[list[str], list[str]]:
    """(persistent, transient) episodes from the open-set result and the other views.

    ``views`` maps an other-view episode to the episode whose object it shows again. An episode
    is persistent when it and its other view are unexplained, transient when it is unexplained but
    its other view is explained (or the other way round). Episodes without another view are in
    neither list. The persistent list holds both views.
    """
    persistent, transient = [], []
    for again, first in sorted(views.items()):
        a, b = first in unexplained, again in unexplained
        if a and b:
            persistent.extend((first, again))
        elif a or b:
            transient.append(first if a else again)
    return sorted(set(persistent)), sorted(set(transient))


def instance_keys(episode_ids: Sequence[str], views: Mapping[str, str]) -> dict[str, str]:
    """episode id -> its instance key: the first view's id (following chains of views)."""
    keys = {}
    for e in episode_ids:
        k, seen = e, set()
        while k in views and k not in seen:
            seen.add(k)
            k = views[k]
        keys[e] = k
    return keys


def spread(Z: np.ndarray) -> float:
    """Root mean square distance of the rows to their centroid."""
    if len(Z) < 2:
        return 0.0
    return float(np.sqrt(np.mean(np.sum((Z - Z.mean(axis=0)) ** 2, axis=1))))


def known_spread(Z: np.ndarray, labels: Sequence[str]) -> float:
    """Median spread of the known categories (each with >= 2 samples)."""
    labels = np.asarray(labels)
    values = [spread(Z[labels == c]) for c in sorted(set(labels.tolist()))
              if np.sum(labels == c) >= 2]
    return float(np.median(values)) if values else float('nan')


# A labelled view farther from its class's median than this many times the class's median
# distance is an odd view of it (a colour cast, an occlusion), not the class's width: far beyond
# a compact class's own tail, so that the known spread a new group is compared with is the
# classes' width, not their odd views (docs/measurements.md).
OUTLIER_RATIO = 3.5


def reference_inliers(Z: np.ndarray, labels: Sequence[str],
                      ratio: float = OUTLIER_RATIO) -> np.ndarray:
    """Rows of labelled data within `ratio` times their class's median distance of the
    class's median (coordinate-wise): the mask of the views that show what a class is like."""
    labels = np.asarray(labels)
    keep = np.ones(len(labels), dtype=bool)
    for c in set(labels.tolist()):
        rows = np.flatnonzero(labels == c)
        distance = np.linalg.norm(Z[rows] - np.median(Z[rows], axis=0), axis=1)
        width = np.median(distance)
        if width > 0:          # (a class of identical views has no width to judge by)
            keep[rows] = distance <= ratio * width
    return keep


def _agglomerate(Z: np.ndarray, distance: float) -> np.ndarray:
    """Average-linkage clusters cut at `distance` (every row in one when there is one row)."""
    if len(Z) < 2:
        return np.zeros(len(Z), dtype=int)
    return AgglomerativeClustering(n_clusters=None, distance_threshold=distance,
                                   linkage='average').fit(Z).labels_


def link_views(labels: np.ndarray, keys: Sequence[str], share: float,
               min_pose: int = 1) -> np.ndarray:
    """Clusters that hold views of the same object instances are one kind seen in different
    poses. Two clusters of at least `min_pose` instances each (a look that recurs) are joined
    when the instances they share are at least `share` of the smaller one's; a smaller cluster
    (a few odd views, such as a glitched frame, which may lie near anything) joins none: it
    stays noise, and noise does not count against an instance. Joined clusters are judged
    again as one until nothing more joins; each is labelled by its smallest member cluster's
    label."""
    merged = {int(c): {int(c)} for c in set(labels.tolist())}   # label -> raw clusters
    instances: dict[int, set[str]] = {}
    for c, k in zip(labels.tolist(), keys):
        instances.setdefault(int(c), set()).add(k)
    changed = True
    while changed:
        changed = False
        for a, b in sorted((a, b) for a in instances for b in instances if a < b):
            shared = len(instances[a] & instances[b])
            smaller = min(len(instances[a]), len(instances[b]))
            if smaller >= min_pose and shared and shared >= share * smaller:
                instances[a] |= instances.pop(b)
                merged[a] |= merged.pop(b)
                changed = True
                break
    label_of = {raw: label for label, raws in merged.items() for raw in raws}
    return np.array([label_of[int(c)] for c in labels.tolist()], dtype=int)


def _cluster(Z: np.ndarray, min_size: int, distance: float,
             keys: Sequence[str] | None = None, link_share: float = 0.0,
             raw: np.ndarray | None = None) -> np.ndarray:
    """Cluster labels; members of clusters smaller than min_size are noise (-1). With `keys`
    (each row's object instance), clusters linked by their instances' views are joined first
    (`link_views`). `raw`: the agglomerative clusters of these rows, if already computed."""
    if len(Z) < max(2, min_size):
        return np.full(len(Z), -1)
    labels = _agglomerate(Z, distance) if raw is None else raw
    if keys is not None and link_share > 0:
        labels = link_views(labels, keys, link_share, max(1, math.ceil(min_size / 2)))
    sizes = np.bincount(labels)
    out = np.full(len(Z), -1)
    for new, c in enumerate(c for c in np.argsort(-sizes, kind='stable') if sizes[c] >= min_size):
        out[labels == c] = new
    return out


def stability(Z: np.ndarray, members: np.ndarray, min_cluster_size: int, distance: float,
              resamples: int, fraction: float, seed: int,
              keys: Sequence[str] | None = None, link_share: float = 0.0) -> float:
    """Clusterwise stability: mean over subsamples of the best Jaccard match of the group
    (re-clustered as the group was found: with `keys`, linked by instances)."""
    rng = np.random.default_rng(seed)
    n = len(Z)
    size = max(min_cluster_size, int(round(fraction * n)))
    if size >= n:
        return 1.0
    values = []
    for _ in range(resamples):
        idx = np.sort(rng.choice(n, size=size, replace=False))
        labels = _cluster(Z[idx], min_cluster_size, distance,
                          None if keys is None else [keys[i] for i in idx], link_share)
        target = members[idx]
        if not target.any():
            continue
        best = 0.0
        for c in set(labels.tolist()) - {-1}:
            found = labels == c
            best = max(best, float(np.sum(found & target) / np.sum(found | target)))
        values.append(best)
    return float(np.mean(values)) if values else 0.0


def find_groups(pool: Mapping[str, np.ndarray], reference: np.ndarray,
                reference_labels: Sequence[str], views: Mapping[str, str],
                source_of: Mapping[str, str], criteria: CategoryCriteria, seed: int,
                prefix: str = 'group', model_space: GroupSpace | None = None) -> list[Group]:
    """Group the pooled unexplained views; every cluster becomes a candidate Group.

    ``pool`` maps episode ids to feature vectors laid out like ``reference`` (the known labelled
    data, which also sets the standardisation and the known spread). ``source_of`` names the
    evidence each episode came from. ``model_space``: where a group's spread is judged (the
    space of the recognition relation that would hold the category, M_t's inputs) when the
    grouping space is another one (a single feature, say); default: the grouping space.
    """
    space = GroupSpace(pool, reference, reference_labels)
    if not space.ids or not space.usable:
        return []
    distance = criteria.link_ratio * space.typical
    keys = instance_keys(space.ids, views)
    row_keys = [keys[e] for e in space.ids]
    raw = _agglomerate(space.Z, distance)
    labels = _cluster(space.Z, criteria.min_instances, distance, row_keys,
                      criteria.link_share, raw)
    outliers = {e for e, c in zip(space.ids, labels) if c < 0}
    groups = []
    for index, c in enumerate(sorted(set(labels.tolist()) - {-1})):
        inside = labels == c
        members = [e for e, m in zip(space.ids, inside) if m]
        poses = [[e for e, m in zip(space.ids, inside & (raw == r)) if m]
                 for r in sorted(set(raw[inside].tolist()))]
        groups.append(assess_group(f'{prefix}-{index}', members, space, views, source_of,
                                   criteria, seed + index, model_space, poses, outliers))
    return groups


class GroupSpace:
    """Vectors of a pool standardised on the known labelled data, with the known spread."""

    def __init__(self, pool: Mapping[str, np.ndarray], reference: np.ndarray,
                 reference_labels: Sequence[str]) -> None:
        self.ids = sorted(pool)
        # standardised and measured on the labelled views that show their class: a few odd
        # labelled views (colour casts, occlusions) would widen both the scale and the known
        # spread, and with them every grouping distance
        labels = np.asarray(reference_labels)
        inliers = reference_inliers(StandardScaler().fit_transform(reference), labels) \
            if len(reference) else np.ones(0, dtype=bool)
        scaler = StandardScaler().fit(reference[inliers])
        self.Z = scaler.transform(np.vstack([pool[e] for e in self.ids])) if self.ids \
            else np.zeros((0, reference.shape[1]))
        self.row = {e: i for i, e in enumerate(self.ids)}
        self.typical = known_spread(scaler.transform(reference[inliers]), labels[inliers])

    @property
    def usable(self) -> bool:
        return bool(np.isfinite(self.typical) and self.typical > 0)

    def spread_ratio(self, members: Sequence[str],
                     poses: Sequence[Sequence[str]] = ()) -> float:
        """Spread of the members over the known spread; with `poses` (a partition of the
        members into the clusters their instances' views linked), the root mean square
        distance of each member to its own pose's centroid: a kind is as tight as a known
        category in every pose, not over all its poses at once."""
        if not self.usable:
            return math.inf
        if len(poses) < 2:
            rows = [self.row[e] for e in members if e in self.row]
            return spread(self.Z[rows]) / self.typical
        squares, count = 0.0, 0
        for pose in poses:
            Z = self.Z[[self.row[e] for e in pose if e in self.row]]
            if len(Z):
                squares += float(np.sum((Z - Z.mean(axis=0)) ** 2))
                count += len(Z)
        return math.sqrt(squares / count) / self.typical if count else 0.0


def assess_group(group_id: str, members: Sequence[str], space: GroupSpace,
                 views: Mapping[str, str], source_of: Mapping[str, str],
                 criteria: CategoryCriteria, seed: int,
                 model_space: GroupSpace | None = None,
                 poses: Sequence[Sequence[str]] = (),
                 outliers: Collection[str] | None = None) -> Group:
    """The Group of given members of a pool: its instances, view consistency, evidence
    sources, stability (re-clustering subsamples of the pool) and spread ratio (within each
    of `poses` when the grouping linked several clusters). `outliers`: the pool's views that
    fall into no cluster, if the caller has clustered the pool (else clustered here)."""
    members = sorted(set(members) & set(space.ids))
    keys = instance_keys(space.ids, views)
    instances = sorted({keys[e] for e in members})
    distance = criteria.link_ratio * space.typical if space.usable else 0.0
    if outliers is None:
        labels = _cluster(space.Z, criteria.min_instances, distance,
                          [keys[e] for e in space.ids], criteria.link_share) \
            if space.usable else np.full(len(space.ids), -1)
        outliers = {e for e, c in zip(space.ids, labels) if c < 0}
    # An instance is consistent when more of its views in the pool are in the group than in
    # other clusters (a view in no cluster at all, an odd frame, counts for neither): with two
    # views, both here or one here and one odd; a view the clustering put in another cluster
    # places the instance elsewhere as much as here (disputed: a third view decides).
    inside_set = set(members)
    here: dict[str, int] = {k: 0 for k in instances}
    elsewhere: dict[str, int] = {k: 0 for k in instances}
    for e in space.ids:
        k = keys[e]
        if k in here:
            if e in inside_set:
                here[k] += 1
            elif e not in outliers:
                elsewhere[k] += 1
    consistent = sum(here[k] > elsewhere[k] for k in instances)
    disputed = tuple(k for k in instances if here[k] == elsewhere[k])
    inside = np.array([e in inside_set for e in space.ids])
    judged = model_space if model_space is not None else space
    poses = tuple(kept for kept in (tuple(e for e in pose if e in inside_set)
                                    for pose in poses) if kept)
    poses = poses if len(poses) > 1 else ()
    return Group(
        group_id=group_id, members=tuple(members), instances=tuple(instances),
        view_consistency=consistent / len(instances) if instances else 0.0,
        sources=len({source_of.get(k, '') for k in instances}),
        stability=stability(space.Z, inside, criteria.min_instances, distance,
                            criteria.resamples, criteria.subsample, seed,
                            [keys[e] for e in space.ids], criteria.link_share)
        if space.usable and members else 0.0,
        spread_ratio=judged.spread_ratio(members, poses),
        poses=poses, disputed=disputed)


def screen_group(group: Group, criteria: CategoryCriteria) -> list[Criterion]:
    """The checks that need no learning."""
    c = criteria
    return [
        Criterion('instances', len(group.instances), c.min_instances,
                  len(group.instances) >= c.min_instances),
        Criterion('view_consistency', group.view_consistency, c.min_view_consistency,
                  group.view_consistency >= c.min_view_consistency),
        Criterion('evidence_sources', group.sources, c.min_sources,
                  group.sources >= c.min_sources),
        Criterion('stability', group.stability, c.min_stability,
                  group.stability >= c.min_stability),
        Criterion('spread_ratio', group.spread_ratio, c.max_spread_ratio,
                  group.spread_ratio <= c.max_spread_ratio),
        Criterion('novelty', group.novelty, c.min_novelty, group.novelty >= c.min_novelty),
    ]


def instance_splits(known_ids: Sequence[str], known_labels: Sequence[str],
                    group_instances: Mapping[str, Sequence[str]], repeats: int,
                    holdout_fraction: float, seed: int) -> list[tuple[list[str], list[str]]]:
    """Train/check splits of known episodes (stratified) and group members (by instance).

    All views of one instance go to the same side, so a check member never has a twin in
    training. Deterministic for a seed.
    """
    known = make_splits(known_ids, known_labels, repeats, holdout_fraction, seed)
    keys = sorted(group_instances)
    rng = np.random.default_rng(seed)
    n_check = min(max(1, int(round(holdout_fraction * len(keys)))), max(len(keys) - 1, 1))
    out = []
    for train, check in known:
        order = rng.permutation(len(keys))
        held = {keys[i] for i in order[:n_check]}
        out.append((train + [e for k in keys if k not in held for e in group_instances[k]],
                    check + [e for k in keys if k in held for e in group_instances[k]]))
    return out


def category_verdict(screen: Sequence[Criterion], new_recalls: Sequence[float],
                     known_baseline: Sequence[float], known_candidate: Sequence[float],
                     criteria: CategoryCriteria,
                     swallowed: float | None = None) -> CategoryVerdict:
    """Accept only when every screening check passed and learning confirms the group.

    new_recalls: per split, the share of held-out members the candidate model calls the new
    category; known_baseline / known_candidate: per split, the accuracy on held-out known
    episodes of the current objects and of the candidate (forgetting = the mean loss);
    swallowed: the share of the other persistently unexplained observations (another kind's,
    say) that the candidate model, open-set detector and all, explains as a known category
    (None: none to judge).
    """
    checks = list(screen)
    if len(new_recalls):
        recall = float(np.mean(new_recalls))
        forgetting = float(np.mean(np.asarray(known_baseline) - np.asarray(known_candidate)))
        checks.append(Criterion('new_recall', recall, criteria.min_new_recall,
                                recall >= criteria.min_new_recall))
        checks.append(Criterion('forgetting', forgetting, criteria.max_forgetting,
                                forgetting <= criteria.max_forgetting))
    if swallowed is not None:
        checks.append(Criterion('unknown_kept', swallowed, criteria.max_swallowed,
                                swallowed <= criteria.max_swallowed))
    failed = [c for c in checks if not c.passed]
    if not len(new_recalls) and not failed:
        failed = [Criterion('held_out_splits', 0.0, 1.0, False)]
        checks += failed
    if failed:
        reason = '; '.join(f'{c.name} {c.value:.3f} vs {c.threshold:.3f}' for c in failed)
        return CategoryVerdict(False, f'rejected: {reason}', tuple(checks))
    summary = ', '.join(f'{c.name} {c.value:.3f}' for c in checks)
    return CategoryVerdict(True, f'stable new category ({summary})', tuple(checks))


def category_name(existing: Sequence[str]) -> str:
    """A generated name for a new category that no existing output has."""
    taken = set(existing)
    k = len(taken) + 1
    while f'category_{k}' in taken:
        k += 1
    return f'category_{k}'


def random_groups(pool: Mapping[str, np.ndarray], reference: np.ndarray,
                  reference_labels: Sequence[str], rng: np.random.Generator,
                  criteria: CategoryCriteria, create_probability: float = 0.5
                  ) -> list[list[str]]:
    """The random-expansion baseline: the candidates a first look offers, decided at random.

    The unexplained observations are clustered as `find_groups` does (same standardisation and
    linkage distance) but without other views, more evidence or a minimum size, so a single odd
    observation is a candidate too. A coin decides (``create_probability``) whether a category
    is created at all, and a uniform draw which candidate becomes it. Nothing is verified.
    """
    ids = sorted(pool)
    if not ids or rng.random() >= create_probability:
        return []
    space = GroupSpace(pool, reference, reference_labels)
    if len(ids) == 1 or not space.usable:
        labels = np.zeros(len(ids), dtype=int)
    else:
        labels = _cluster(space.Z, 1, criteria.link_ratio * space.typical)
    chosen = int(rng.integers(labels.max() + 1))
    return [[e for e, c in zip(ids, labels) if c == chosen]]
