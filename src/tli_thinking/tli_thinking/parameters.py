"""The thinking node's parameters (one table, `tli_common.parameters`) and the core's
configuration made from their values."""

from __future__ import annotations

from collections.abc import Mapping
import dataclasses
from typing import Any

from tli_common.parameters import Param, ParameterTable

from tli_thinking.categories import CategoryCriteria
from tli_thinking.loop import Config
from tli_thinking.reasoning import VerificationProtocol
from tli_thinking.vocabulary import ROUTINE_STRATEGIES, STRATEGIES

PARAMETERS = ParameterTable((
    Param('strategy', 'proposed',
          f'thinking strategy: {", ".join(STRATEGIES)} (fixed never changes the objects, '
          'random expands them without evidence or verification; no_improvement and '
          'memory_only verify but select evidence without learning from the verdicts)'),
    Param('initial_features', (), 'X_0: the input features active at start (unset: none)',
          array=True),
    Param('seed', 0, 'seed of every random choice'),
    Param('state_file', '',
          'JSON file keeping Phi_t, O_t and the kept rejections across restarts '
          "('': nothing kept; delete the file to reset)"),
    Param('sufficient_accuracy', 0.9,
          'cross-validated accuracy at which the current objects count as sufficient',
          dynamic=True),
    Param('min_samples', 12,
          'labelled observations needed before the objects are evaluated (fewer: the need is '
          'evidence itself, and the plan collects it)', low=2, dynamic=True),
    Param('cv_folds', 5, 'folds of the evaluation cross-validation', dynamic=True),
    Param('evidence_batch', 40, 'world episodes collected as training evidence per plan',
          low=0, dynamic=True),
    Param('holdout_batch', 20,
          'fresh world episodes held out for verification per plan (0: none)', low=0,
          dynamic=True),
    Param('category_batch', -1,
          'unlabelled world episodes a new-category plan collects (-1: evidence_batch)',
          dynamic=True),
    Param('category_extensions', 0,
          'more such batches Verify may collect when a group fails only criteria more '
          'observations settle (stability, recall of the new category); the groups are '
          'formed and verified again on the grown pool (0: off)', low=0, dynamic=True),
    Param('category_dispute_views', 0,
          'times Verify may look once more at the disputed instances of a group that fails '
          'view consistency because of them (as many views in another cluster as in the '
          'group) and otherwise only what more observations settle; the groups are formed '
          'and verified again with the new views (0: off)', low=0, dynamic=True),
    Param('category_odd_views', False,
          "a new category learns its instances' odd views too (their views in no cluster, the "
          'same objects seen again) and, as their counterpart, the known categories another '
          'view of each labelled episode of the situation, collected with the plan and '
          'labelled as the episode it shows again; Verify checks forgetting on those views',
          dynamic=True),
    Param('view_variations', False,
          'every Learn request thinking sends (M_t in Evaluate, the candidates and the splits '
          'of Verify of the input and the output problem, the updated M_t) also names the pairs '
          'of views of one object thinking has seen (an episode and another view of it), none '
          'with a view the model is checked on: learning trains every class with the '
          'differences between a usual and an odd view they show, so that a category formed '
          'from unlabelled normal views learns odd looks as the known ones do', dynamic=True),
    Param('views_kept', 5000,
          'pairs of views of one object thinking keeps (an episode and another view of it: '
          'the instances of the output problem, the pairs of view_variations); beyond, the '
          'oldest are forgotten (logged)', low=1, high=10_000_000, dynamic=True),
    Param('verify.repeats', 5, 'repeated train/check splits in Verify',
          renamed_from=('verify_repeats',), dynamic=True),
    Param('verify.holdout_fraction', 0.3, 'check fraction per split',
          renamed_from=('verify_holdout_fraction',), dynamic=True),
    Param('verify.min_improvement', 0.03, 'minimum accuracy gain to accept',
          renamed_from=('min_improvement',), dynamic=True),
    Param('verify.min_win_fraction', 0.8, 'fraction of repeats a candidate must win',
          renamed_from=('min_win_fraction',), dynamic=True),
    Param('verify.confidence', 0.95, 'one-sided confidence of the gain bound',
          renamed_from=('confidence',), dynamic=True),
    Param('verify.holdout_confidence', 0.95,
          'one-sided confidence that the gain on the fresh held-out episodes is no chance (an '
          'exact sign test on the episodes the two models disagree on, its level shared among '
          'the 1 + verify.holdout_extensions looks; 0: any gain)',
          renamed_from=('holdout_confidence',), dynamic=True),
    Param('verify.holdout_extensions', 2,
          'more fresh held-out batches Verify may collect while the gain on them is large '
          'enough but may still be chance (decided again on all of them)', low=0,
          renamed_from=('holdout_extensions',), dynamic=True),
    Param('reverify_growth', 2.0,
          'a rejected candidate feature is a source again once the labelled evidence grew by '
          'this factor'),
    Param('evidence_budget', 3,
          'evidence selections per learning problem (one instance of a need)', low=1,
          dynamic=True),
    Param('screening', True,
          "Phi_t also weighs the evidence at hand (e.g. a candidate feature's mutual "
          'information with the labels) where verification has taught nothing yet'),
    Param('evidence_aspiration', 0.4,
          "Phi_t's satisficing level: a source whose posterior usefulness reaches it is "
          'exploited rather than searching on (a new state file starts with it)'),
    Param('min_screening', 0.2, 'screening score a source needs to be preferred on it'),
    Param('control_sources', (),
          "controls offered as evidence sources besides the real ones (e.g. ['random_noise'])",
          array=True, dynamic=True),
    Param('situation_window', 500,
          'the most recent observations that make the situation when a goal names none',
          low=1, dynamic=True),
    Param('max_cycles', 6, 'default cycle limit of one Adapt goal', dynamic=True),
    Param('service_timeout', 120.0,
          '[s] how long a service call waits for its answer (an idempotent one is sent again '
          'meanwhile): a link to another host may be down this long', dynamic=True),
    Param('collect_timeout', 10.0, '[s] how long to wait for collected episodes to reach memory',
          dynamic=True),
    Param('collect_retries', 2,
          'times the world is asked again for collected episodes that did not reach memory',
          low=0, dynamic=True),
    Param('max_outstanding', 8,
          'flow control: episodes requested from the world but not yet observed',
          dynamic=True),
    Param('autonomous', False,
          'run cycles by itself whenever enough new labelled evidence arrived'),
    Param('autonomous_period', 1.0, '[s] autonomous check period'),
    Param('evaluate_every', 20,
          'autonomous mode: new labelled episodes between two evaluations', dynamic=True),
    Param('watch_window', 40,
          'autonomous mode: M_t is judged on its latest this many labelled episodes it was '
          'not trained on, and learned again at once when too few are right (0: no watch)',
          low=0, dynamic=True),
    Param('watch_alpha', 0.05,
          'autonomous mode: significance of the binomial test that says M_t fell below '
          'sufficient_accuracy on the watched episodes', low=1e-6, high=0.5, dynamic=True),
    Param('open_set', True,
          'judge whether unlabelled observations are explained by Y_t (false: closed set)',
          dynamic=True),
    Param('min_unexplained', 3,
          'unexamined unexplained observations needed before a new category is considered',
          dynamic=True),
    Param('review_limit', 60,
          'most other views requested per plan (one per unexplained observation)', dynamic=True),
    Param('category.min_instances', 6, 'distinct object instances a new category needs',
          renamed_from=('category_min_instances',), dynamic=True),
    Param('category.min_view_consistency', 0.8,
          'share of instances none of whose views lies in another cluster (a view in no '
          'cluster, such as a glitched frame, is odd itself and does not count)',
          renamed_from=('category_min_view_consistency',), dynamic=True),
    Param('category.min_sources', 2,
          "evidence sources (before the plan, the plan's new episodes) a category must "
          'recur in',
          renamed_from=('category_min_sources',), dynamic=True),
    Param('category.min_stability', 0.75,
          'mean best Jaccard of the group over subsampled re-clusterings',
          renamed_from=('category_min_stability',), dynamic=True),
    Param('category.link_share', 0.25,
          'kinds whose look depends on the pose: clusters holding views of the same object '
          "instances join when they share this share of the smaller one's instances "
          '(0: never)',
          renamed_from=('category_link_share',), dynamic=True),
    Param('category.max_spread_ratio', 2.0,
          'group spread over the median spread of the known categories, in the inputs of M_t',
          renamed_from=('category_max_spread_ratio',), dynamic=True),
    Param('category.min_novelty', 1.07,
          "members' median novelty score over the open-set threshold (above 1: the known "
          "categories' own odd observations lie just beyond the threshold)",
          renamed_from=('category_min_novelty',), dynamic=True),
    Param('category.min_new_recall', 0.9,
          'held-out members the candidate model must call the new category',
          renamed_from=('category_min_recall',), dynamic=True),
    Param('category.max_forgetting', 0.05,
          'allowed mean loss of held-out accuracy on the known categories',
          renamed_from=('category_max_forgetting',), dynamic=True),
    Param('category.max_swallowed', 0.5,
          'share of the other persistently and clearly unexplained observations (not of the '
          'group, novelty at least category.min_novelty) that the candidate model with its '
          'open-set detector may explain as a known category: the known categories may not '
          'take over what is still unknown (1: no check)', low=0.0, high=1.0, dynamic=True),
    Param('initial_routine', '',
          'A_0: the reactive routine as JSON of its list form (action names and {loop: [...], '
          "max: n}); '' disables the action-routine branch (no PerformTask server)"),
    Param('routine_strategy', '',
          f'how A_t adapts: {", ".join(ROUTINE_STRATEGIES)}; empty: the strategy parameter'),
    Param('routine_min_support', 2,
          'executions reaching the goal that must agree before learning proposes a routine',
          low=1, dynamic=True),
    Param('routine_verify_runs', 2,
          'successful repeated executions a candidate routine needs before it replaces A_t',
          low=1, dynamic=True),
    Param('routine_keep_confidence', 0.95,
          'an adopted routine that fails a task stays only when its record beats the '
          "reactive routine's at this confidence (one-sided Fisher exact test); 1: any "
          'failure drops it', low=0.0, high=1.0, dynamic=True),
    Param('routine_min_efficiency', 0.5,
          'a reactive routine whose acting steps are a smaller share of its steps is '
          'inefficient', dynamic=True),
    Param('routine_search_budget', 10,
          'trials of random action search (Q-learning gets three times as many)', low=1,
          dynamic=True),
    Param('action_timeout', 60.0, '[s] wall time allowed for one ExecuteActions goal',
          dynamic=True),
    Param('reading_timeout', 10.0,
          '[s] wall time an observe step waits for the display reading of its image; then '
          'it counts as unreadable and the step looks again', dynamic=True),
))


def config_from(values: Mapping[str, Any]) -> Config:
    """The core's configuration from the parameters' values (`ParameterTable.values`): each
    field of `Config` is the parameter of its name, `Config.verify` the ``verify.*`` ones and
    `Config.category` the ``category.*`` ones; the node's own parameters are left out."""
    def group(prefix: str) -> dict[str, Any]:
        return {k.removeprefix(prefix): v for k, v in values.items() if k.startswith(prefix)}

    flat = {f.name for f in dataclasses.fields(Config)} - {'verify', 'category'}
    verify = VerificationProtocol(**group('verify.'),
                                  use_fresh_holdout=int(values['holdout_batch']) > 0)
    return Config(**{k: v for k, v in values.items() if k in flat}, verify=verify,
                  category=CategoryCriteria(**group('category.')))


def config_problem(values: Mapping[str, Any]) -> str:
    """Why these values make no configuration ('' when they do)."""
    try:
        config_from(values)
    except (TypeError, ValueError) as exc:
        return str(exc)
    return ''
