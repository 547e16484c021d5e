"""Thinking steps as pure functions: Evaluate, IdentifyNeed, screening, PlanEvidence, Verify.

Nothing here knows any object, category, feature or evidence source by name: names are runtime
data coming from perception, feedback and memory.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
import math

import numpy as np
from scipy import stats
from sklearn.feature_selection import mutual_info_classif
from sklearn.model_selection import StratifiedShuffleSplit

from tli_common.features import FeatureSet

COMPONENT_NONE = 0
COMPONENT_INPUTS = 1
COMPONENT_OUTPUTS = 2
COMPONENT_MODEL = 3
COMPONENT_ACTIONS = 4


@dataclass(frozen=True)
class Evaluation:
    """q_t: how well the current objects explain the labelled evidence."""

    accuracy: float
    classes: tuple[str, ...]
    confusion: np.ndarray  # true x predicted counts
    samples: int

    def confused_classes(self, mass: float = 0.8) -> tuple[str, ...]:
        """Classes involved in the largest confusions that together hold `mass` of all errors."""
        cm = np.asarray(self.confusion, dtype=float)
        off = cm.copy()
        np.fill_diagonal(off, 0.0)
        total = off.sum()
        if total <= 0:
            return ()
        order = np.argsort(off, axis=None)[::-1]
        chosen: set[int] = set()
        acc = 0.0
        for flat in order:
            value = off.flat[flat]
            if value <= 0 or acc >= mass * total:
                break
            i, j = np.unravel_index(flat, off.shape)
            chosen.update((int(i), int(j)))
            acc += value
        return tuple(self.classes[i] for i in sorted(chosen))


@dataclass(frozen=True)
class Need:
    """I_t: which component of O_t needs learning and why."""

    component: int
    kind: str
    description: str
    score: float
    threshold: float


def identify_need(evaluation: Evaluation, active: Sequence[str], candidates: Sequence[str],
                  sufficient_accuracy: float, min_samples: int) -> Need | None:
    """IdentifyNeed: None when the objects are sufficient (or nothing can be done yet)."""
    if evaluation.samples < min_samples or not math.isfinite(evaluation.accuracy):
        return None
    if evaluation.accuracy >= sufficient_accuracy:
        return None
    if not candidates:
        return None
    confused = evaluation.confused_classes()
    return Need(component=COMPONENT_INPUTS, kind='insufficient_inputs',
                description=(f'cross-validated accuracy {evaluation.accuracy:.3f} with inputs '
                             f'{list(active)} is below {sufficient_accuracy:.3f}; errors '
                             f'concentrate on {list(confused)}; {len(candidates)} unused '
                             f'candidate features are observed'),
                score=evaluation.accuracy, threshold=sufficient_accuracy)


def identify_output_need(unexplained: int, fresh: int, checked: int, outputs: Sequence[str],
                         min_unexplained: int) -> Need | None:
    """IdentifyNeed for Y_t: enough observations the outputs do not explain, not yet examined.

    One odd observation is never a need: at least `min_unexplained` unexamined unexplained
    observations are required before evidence is planned.
    """
    if fresh < max(1, min_unexplained):
        return None
    share = unexplained / checked if checked else 0.0
    return Need(component=COMPONENT_OUTPUTS, kind='unexplained_observations',
                description=(f'{unexplained} of {checked} unlabelled observations are not '
                             f'explained by the outputs {list(outputs)} ({fresh} not examined '
                             f'yet); they may be a category of their own'),
                score=1.0 - share, threshold=float(min_unexplained))


def identify_outdated_model(correct: Sequence[bool], sufficient_accuracy: float,
                            alpha: float, model_id: str) -> Need | None:
    """IdentifyNeed for M_t while it is deployed: `correct` says, for the latest labelled
    episodes M_t was not trained on, whether it named them right. A need when so few are right
    that an accuracy of `sufficient_accuracy` is implausible (one-sided exact binomial test at
    `alpha`): the world has moved away from the evidence M_t learned from (a property that
    drifts), and the model is to be learned again on what memory now holds. A single error,
    or a few among many, is no need."""
    n, right = len(correct), int(sum(bool(c) for c in correct))
    if n == 0:
        return None
    p = float(stats.binomtest(right, n, sufficient_accuracy, alternative='less').pvalue)
    if p >= alpha:
        return None
    return Need(component=COMPONENT_MODEL, kind='outdated_model',
                description=(f'M_t ({model_id}) named {right} of the {n} latest labelled '
                             f'episodes it was not trained on right ({right / n:.3f} < '
                             f'{sufficient_accuracy:.3f}, binomial p = {p:.2g}): the evidence '
                             'it learned from no longer describes the world'),
                score=right / n, threshold=sufficient_accuracy)


class AccuracyWatch:
    """What the accuracy watch knows of the deployed M_t: the labelled episodes it has been
    trained with or judged on, and whether it named each of the latest `window` right."""

    def __init__(self, window: int = 0) -> None:
        self.model_id = ''
        self.window = window
        self.seen: set[str] = set()
        self.total = 0                  # labelled episodes in memory at the last look
        self.results: deque[bool] = deque(maxlen=max(window, 1))

    def adopt(self, model_id: str, window: int, held: Sequence[str], total: int) -> None:
        """A new M_t (or window): what memory holds now counts as its training data."""
        self.model_id, self.window, self.total = model_id, window, total
        self.seen = set(held)
        self.results = deque(maxlen=max(window, 1))

    def due(self, total: int) -> bool:
        """Look once the window can fill, then every quarter window of new labels."""
        return total - self.total >= max(self.window - len(self.results), self.window // 4, 1)

    def take(self, labelled: Sequence[str], total: int) -> list[str]:
        """The labelled episodes not seen yet, in memory's order; from now on seen."""
        fresh = [e for e in labelled if e not in self.seen]
        self.seen.update(fresh)
        self.total = total
        return fresh

    def record(self, correct: Sequence[bool]) -> None:
        self.results.extend(bool(c) for c in correct)

    def clear(self) -> None:
        self.results.clear()

    def need(self, sufficient_accuracy: float, alpha: float) -> Need | None:
        """The outdated-model need once the window is full (`identify_outdated_model`)."""
        if len(self.results) < self.window:
            return None
        return identify_outdated_model(list(self.results), sufficient_accuracy, alpha,
                                       self.model_id)


def screen_candidates(samples: Sequence[FeatureSet], candidates: Sequence[str],
                      focus_classes: Sequence[str], seed: int,
                      preference: dict[str, float] | None = None,
                      preference_weight: float = 0.0) -> list[tuple[str, float]]:
    """Rank candidate features by how much they tell apart the confused classes.

    Score: the largest mutual information (nats) between one component of the candidate and the
    label, over the samples of the confused classes (all samples if there are none), plus an
    optional learned preference (Phi_t). Deterministic for a seed.
    """
    focus = set(focus_classes)
    pool = [s for s in samples if s.label and (not focus or s.label in focus)]
    if len({s.label for s in pool}) < 2:
        pool = [s for s in samples if s.label]
    labels = np.array([s.label for s in pool])
    ranked = []
    for name in candidates:
        usable = [(s.features[name], lab) for s, lab in zip(pool, labels)
                  if name in s.features and np.all(np.isfinite(s.features[name]))]
        if len(usable) < 4 or len({lab for _, lab in usable}) < 2:
            score = 0.0
        else:
            x = np.vstack([np.asarray(v, dtype=float).ravel() for v, _ in usable])
            y = np.array([lab for _, lab in usable])
            mi = mutual_info_classif(x, y, discrete_features=False,
                                     n_neighbors=min(3, len(y) - 1), random_state=seed)
            score = float(np.max(mi))
        if preference:
            score += preference_weight * (preference.get(name, 0.5) - 0.5)
        ranked.append((name, score))
    ranked.sort(key=lambda item: (-item[1], item[0]))
    return ranked


def make_splits(episode_ids: Sequence[str], labels: Sequence[str], repeats: int,
                holdout_fraction: float, seed: int) -> list[tuple[list[str], list[str]]]:
    """Repeated stratified train/check splits of labelled episodes (deterministic)."""
    ids = np.asarray(episode_ids)
    y = np.asarray(labels)
    if len(ids) != len(y):
        raise ValueError(f'{len(ids)} episodes but {len(y)} labels')
    if repeats < 1:
        raise ValueError('repeats must be at least 1')
    counts = {c: int(np.sum(y == c)) for c in set(y.tolist())}
    n_check = max(len(counts), int(round(holdout_fraction * len(ids))))
    if min(counts.values(), default=0) >= 2 and n_check < len(ids) - len(counts) + 1:
        splitter = StratifiedShuffleSplit(n_splits=repeats, test_size=n_check,
                                          random_state=seed)
        splits = splitter.split(ids.reshape(-1, 1), y)
    else:
        rng = np.random.default_rng(seed)
        splits = []
        for _ in range(repeats):
            perm = rng.permutation(len(ids))
            splits.append((perm[n_check:], perm[:n_check]))
    return [(ids[tr].tolist(), ids[te].tolist()) for tr, te in splits]


@dataclass(frozen=True)
class VerificationProtocol:
    """How a candidate update is verified (mirrors tli_msgs/VerificationProtocol)."""

    repeats: int = 5
    holdout_fraction: float = 0.3
    min_improvement: float = 0.03
    min_win_fraction: float = 0.8
    confidence: float = 0.95
    use_fresh_holdout: bool = True
    holdout_confidence: float = 0.95
    holdout_extensions: int = 2

    @property
    def holdout_alpha(self) -> float:
        """The sign test's level at each look at the fresh episodes: the sequential check looks
        up to 1 + holdout_extensions times, so each look gets an equal share (Bonferroni) and the
        whole check calls a chance gain real with probability <= 1 - holdout_confidence."""
        return (1.0 - self.holdout_confidence) / (1 + max(0, self.holdout_extensions))


@dataclass(frozen=True)
class Verdict:
    accepted: bool
    mean_improvement: float
    lower_bound: float
    win_fraction: float
    holdout_baseline: float
    holdout_candidate: float
    reason: str
    baseline_scores: tuple[float, ...] = field(default_factory=tuple)
    candidate_scores: tuple[float, ...] = field(default_factory=tuple)
    # every rule held but the sign test on the fresh episodes: more of them may decide
    holdout_undecided: bool = False


def accuracy(predicted: Sequence[str], truth: Sequence[str]) -> float:
    if len(predicted) != len(truth):
        raise ValueError(f'{len(predicted)} predictions for {len(truth)} labels')
    if not truth:
        return float('nan')
    return float(np.mean([p == t for p, t in zip(predicted, truth)]))


def verify(baseline_scores: Sequence[float], candidate_scores: Sequence[float],
           protocol: VerificationProtocol, holdout_baseline: float = float('nan'),
           holdout_candidate: float = float('nan'),
           holdout_disagreements: tuple[int, int] | None = None) -> Verdict:
    """Verify: accept only a gain that is large, consistent, significant and holds on fresh data.

    Rules (all must hold): mean gain >= min_improvement; the candidate wins in at least
    min_win_fraction of the repeats; the one-sided Student-t lower confidence bound of the gain is
    > 0; and, when a fresh held-out set was used, the gain there is >= min_improvement and, given
    `holdout_disagreements` (held-out episodes only the candidate got right, only the current
    objects got right), no chance: a one-sided exact sign test on the episodes where the two
    disagree, at `VerificationProtocol.holdout_alpha` (the level `1 - holdout_confidence`
    shared among the looks the sequential check may take). The repeated splits share their
    records, so their t bound is optimistic on a small pool; the fresh episodes are the
    independent check. A verdict that fails the sign test alone is `holdout_undecided`: the
    caller may collect more fresh episodes (up to `holdout_extensions` times) and verify again
    on all of them.
    """
    b = np.asarray(baseline_scores, dtype=float)
    c = np.asarray(candidate_scores, dtype=float)
    if b.shape != c.shape or b.size == 0:
        raise ValueError(f'need equally many baseline and candidate scores, got {b.size}/{c.size}')
    d = c - b
    mean = float(np.mean(d))
    wins = float(np.mean(d > 0))
    if d.size > 1:
        sd = float(np.std(d, ddof=1))
        t = float(stats.t.ppf(protocol.confidence, d.size - 1))
        lower = mean - t * sd / math.sqrt(d.size) if sd > 0 else mean
    else:
        lower = mean
    base = dict(mean_improvement=mean, lower_bound=lower, win_fraction=wins,
                holdout_baseline=holdout_baseline, holdout_candidate=holdout_candidate,
                baseline_scores=tuple(b.tolist()), candidate_scores=tuple(c.tolist()))
    if mean < protocol.min_improvement:
        return Verdict(False, reason=f'mean gain {mean:+.3f} < {protocol.min_improvement:.3f}',
                       **base)
    if wins < protocol.min_win_fraction:
        return Verdict(False, reason=f'won {wins:.0%} of repeats < '
                       f'{protocol.min_win_fraction:.0%}', **base)
    if lower <= 0:
        return Verdict(False, reason=f'lower confidence bound {lower:+.3f} <= 0', **base)
    if protocol.use_fresh_holdout:
        if not (math.isfinite(holdout_baseline) and math.isfinite(holdout_candidate)):
            return Verdict(False, reason='no fresh held-out result', **base)
        gain = holdout_candidate - holdout_baseline
        if gain < protocol.min_improvement:
            return Verdict(False, reason=f'fresh held-out gain {gain:+.3f} < '
                           f'{protocol.min_improvement:.3f}', **base)
        if holdout_disagreements is not None and protocol.holdout_confidence > 0:
            won, lost = (int(n) for n in holdout_disagreements)
            if won < 0 or lost < 0:
                raise ValueError(f'disagreements must be counts, got {holdout_disagreements}')
            p = float(stats.binomtest(won, won + lost, 0.5, alternative='greater').pvalue) \
                if won + lost else 1.0
            if p > protocol.holdout_alpha:
                return Verdict(False, reason=f'fresh held-out gain {gain:+.3f} may be chance '
                               f'({won} episodes won, {lost} lost: p {p:.3f} > '
                               f'{protocol.holdout_alpha:.3f})',
                               holdout_undecided=True, **base)
    checked = (f'fresh held-out {holdout_baseline:.3f} -> {holdout_candidate:.3f}'
               if protocol.use_fresh_holdout else
               f'on {d.size} repeated splits of the episodes memory holds (no fresh held-out '
               'episodes)')
    return Verdict(True, reason=f'gain {mean:+.3f} (lower bound {lower:+.3f}, won {wins:.0%}), '
                   + checked, **base)
