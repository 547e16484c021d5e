"""Algorithm 1 of the paper, one core for every learning object (no ROS).

`ThinkingCore` owns O_t, Phi_t and the thinking state (the kept rejections, the open learning
problems); the ten steps of the loop are the module-level functions below, each named as in the
paper and each delegating what differs between the learning objects to a *branch*: inputs X_t
(`tli_thinking.inputs`), outputs and model Y_t / M_t (`tli_thinking.outputs`) and action
routines A_t / R_t^act (`tli_thinking.actions`); what they talk about (situation, plan,
evidence, candidate, phases, outcomes) is `tli_thinking.vocabulary`, which imports neither
the loop nor a branch. The graph is reached only through a `Port`
(`tli_thinking.port`): the thinking node implements it with rclpy, tests with fakes.

One pass (`ThinkingCore.cycle`):

1. `evaluate`        q_t: how well O_t serves the situation s_t, component by component;
2. `identify_need`   I_t: the first insufficient component (no evidence at all is a need too);
3. `plan_evidence`   P_t: Phi_t selects an evidence source and a scope for the need's problem
                     (memory is asked whether it holds anything for it: an empty recall is not
                     a selection), the branch says what to collect and how to verify;
4. `collect`         E_t: world episodes, memory recalls, related history;
5. `construct_data`  D_t: the branch's learning material;
6. `learn`           L_t: learning's Learn / ProposeRoutine (or thinking's grouping) on D_t;
7. `verify`          v_t: the branch's one verification (pending until enough runs, routines);
8. `update_object`   O_{t+1}: only after a positive verdict;
9. `update_knowledge` K_{t+1}: the verdict to memory; rejected candidates kept;
10. `improve_thinking` Phi_{t+1}: the verdict updates the evidence-selection strategy.

Steps 8 and 9 run in the order 9, 8 (`ThinkingCore.conclude`): memory and every observer hold
the verdict before O_t changes, so that nothing is ever in use unverified.

The core's state is written here only: a branch returns what it found (an evaluation, a
candidate, a `Verification` with the candidates it rejected on the way, the number of
unverified expansions) and changes O_t only through `ThinkingCore.replace_objects` in its
UpdateObject; the loop counts, records the verdicts, opens and closes the problems. Device
tasks enter through `ThinkingCore.routine_for_task` and `ThinkingCore.after_task`, an Adapt
goal through `ThinkingCore.adapt`.

Strategies are chosen once: ``fixed`` never changes O_t (it still evaluates and reports the
need), ``random`` expands without evidence or verification (the paper's random baselines), and
the verified loop selects evidence as ``proposed`` (learns), ``no_improvement`` or
``memory_only`` (see `tli_thinking.evidence_selection`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence, Set
from dataclasses import dataclass, field
import math
from typing import Any

import numpy as np

from tli_common.features import FeatureSet

from tli_thinking.actions import ActionsBranch
from tli_thinking.inputs import InputsBranch
from tli_thinking.outputs import OutputsBranch
from tli_thinking.categories import CategoryCriteria
from tli_thinking.evidence_preferences import context_key, ThinkingMemory
from tli_thinking.objects import LearningObjectSet
from tli_thinking.candidate_book import CandidateBook
from tli_thinking.port import (EvidenceRecord, Port,
                               HISTORY_SOURCES, RELATIONS, Verdict,
                               VerdictRecord)
from tli_thinking.reasoning import COMPONENT_MODEL, Need, VerificationProtocol
from tli_thinking.evidence_selection import Choice, make_selection, Problem, SelectionStrategy
from tli_thinking.vocabulary import (
    ACCEPTED, ADAPTED, Branch, Candidate, COLLECTED, COLLECT, CycleError, EVALUATE, Evidence,
    IDENTIFY_NEED, IDLE, LEARN, OPEN, PENDING, Phase, Plan, PLAN_EVIDENCE, REJECTED,
    ROUTINE_STRATEGIES, Situation, STRATEGIES, SUFFICIENT, TaskOutcome, UPDATE, VERIFY)
from tli_common.routines import Execution, Routine


@dataclass(frozen=True)
class Config:
    """The thinking parameters the core uses: each field is the thinking node's parameter of
    the same name (`tli_thinking.parameters`, which documents them), `verify` the
    ``verify.*`` parameters and `category` the ``category.*`` ones."""

    strategy: str = 'proposed'
    routine_strategy: str = ''
    seed: int = 0
    initial_features: tuple[str, ...] = ()
    sufficient_accuracy: float = 0.9
    min_samples: int = 12
    cv_folds: int = 5
    evidence_batch: int = 40
    holdout_batch: int = 20
    verify: VerificationProtocol = field(default_factory=VerificationProtocol)
    reverify_growth: float = 2.0
    evidence_budget: int = 3
    screening: bool = True
    min_screening: float = 0.2
    control_sources: tuple[str, ...] = ()
    situation_window: int = 500
    open_set: bool = True
    min_unexplained: int = 3
    review_limit: int = 60
    category_batch: int = -1
    category_extensions: int = 0
    category_dispute_views: int = 0
    category_odd_views: bool = False
    view_variations: bool = False
    views_kept: int = 5000
    category: CategoryCriteria = field(default_factory=CategoryCriteria)
    routine_min_support: int = 2
    routine_verify_runs: int = 2
    routine_keep_confidence: float = 0.95
    routine_min_efficiency: float = 0.5
    routine_search_budget: int = 10

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f'strategy {self.strategy!r} is not one of {STRATEGIES}')
        if self.routine_strategy and self.routine_strategy not in ROUTINE_STRATEGIES:
            raise ValueError(f'routine strategy {self.routine_strategy!r} is not one of '
                             f'{ROUTINE_STRATEGIES}')
        if self.evidence_budget < 1:
            raise ValueError(f'the evidence budget must be >= 1, got {self.evidence_budget}')
        if not 0.0 <= self.routine_keep_confidence <= 1.0:
            raise ValueError('routine_keep_confidence must lie in [0, 1], got '
                             f'{self.routine_keep_confidence}')

    def _strategy(self, component: str) -> str:
        if component == 'actions':
            return self.routine_strategy or self.strategy
        return self.strategy

    def mode(self, component: str) -> str:
        """'verified' (the loop with a selection), 'fixed' or 'random' / 'rl' for a component."""
        name = self._strategy(component)
        return name if name in ('fixed', 'random', 'rl') else 'verified'

    def selection_name(self, component: str) -> str:
        """How the verified loop of a component selects evidence
        (`tli_thinking.evidence_selection`)."""
        name = self._strategy(component)
        return name if name in ('proposed', 'no_improvement', 'memory_only') else 'proposed'


class ThinkingCore:
    """Owns O_t, Phi_t and the thinking state; runs Algorithm 1 through a Port."""

    def __init__(self, config: Config, port: Port, memory: ThinkingMemory | None = None,
                 objects: LearningObjectSet | None = None,
                 on_objects: Callable[[], None] = lambda: None,
                 on_phase: Callable[[int, str], None] = lambda phase, detail: None,
                 on_state: Callable[[], None] = lambda: None) -> None:
        """`on_objects`: O_t changed; `on_phase`: the loop entered a phase (with a detail);
        `on_state`: Phi_t or the kept rejections changed (the node republishes, saves)."""
        self.config = config
        self.port = port
        self.memory = memory if memory is not None else ThinkingMemory()
        self.initial = LearningObjectSet(input_features=tuple(config.initial_features))
        self.objects = objects if objects is not None else self.initial
        self.rng = np.random.default_rng(config.seed)
        self.book = CandidateBook(regrowth=config.reverify_growth)
        self.offered: set[str] = set(self.objects.input_features) | set(
            self.objects.candidate_features)
        self.selections: dict[str, SelectionStrategy] = {}
        self.problems: dict[str, Problem] = {}     # context/task -> the open problem
        self.problem_ids: list[str] = []           # of the current goal
        self.closed_problems: list[str] = []       # every problem closed, in order
        self.phase = IDLE
        self.need: Need | None = None
        self.score = math.nan
        self.cycles = 0
        self.accepted = 0
        self.rejected = 0
        self.cost = 0.0
        self.plan_id = ''
        self.pending: list[str] = []
        self._plans = 0
        self._problems = 0
        self._next_config: Config | None = None
        self.on_objects = on_objects
        self.on_phase = on_phase
        self.on_state = on_state
        # other view of an episode -> the episode it shows again (every revisit thinking asked
        # for): the output problem's instances, and the view pairs every model learns from
        self.views: dict[str, str] = {}
        self.inputs = InputsBranch(self)
        self.outputs = OutputsBranch(self)
        self.actions = ActionsBranch(self)

    # --- state -----------------------------------------------------------------------------

    def note_views(self, revisit_of: Mapping[str, str]) -> None:
        """Other views thinking collected (other view -> the episode it shows again); beyond
        `views_kept` the oldest are forgotten, and the log says how many."""
        self.views.update(revisit_of)
        over = len(self.views) - self.config.views_kept
        if over > 0:
            for key in list(self.views)[:over]:
                del self.views[key]
            self.port.log('info', f'forgot the {over} oldest view pair(s): {len(self.views)} '
                                  f'kept (views_kept)')

    def view_pairs(self, leave_out: Set[str] = frozenset()) -> tuple[tuple[str, str], ...]:
        """With `view_variations`: every pair of views of one object thinking has seen (the
        episode, the other view of it), but none with a view in `leave_out` (what the model
        will be checked on), for a Learn request; else none."""
        if not self.config.view_variations:
            return ()
        return tuple(sorted((b, a) for a, b in self.views.items()
                            if a not in leave_out and b not in leave_out))

    def reconfigure(self, config: Config) -> None:
        """A configuration set while running: at once when the loop is idle, else from the
        next cycle or task on (a step never sees two configurations)."""
        self._next_config = config
        if self.phase == IDLE:
            self._take_config()

    def _take_config(self) -> None:
        if self._next_config is not None:
            self.config, self._next_config = self._next_config, None

    def selection(self, component: str) -> SelectionStrategy:
        name = self.config.selection_name(component)
        if name not in self.selections:
            self.selections[name] = make_selection(
                name, self.memory, self.config.seed, screening=self.config.screening,
                min_screen=self.config.min_screening)
        return self.selections[name]

    def replace_objects(self, objects: LearningObjectSet) -> None:
        """O_t changes (only the steps below call this); the node publishes it."""
        self.objects = objects
        self.on_objects()

    def set_phase(self, phase: Phase, detail: str = '') -> None:
        self.phase = Phase(phase)
        self.on_phase(self.phase, detail)

    def spend(self, record: EvidenceRecord) -> None:
        """An evidence batch of a plan: published, and its cost counted."""
        self.port.publish(record)
        self.cost += float(record.cost)

    def next_plan_id(self) -> str:
        self._plans += 1
        return f'plan-{self.config.seed}-{self._plans}'

    def restart(self, initial_features: Sequence[str] = ()) -> None:
        """A new learning task: O_t back to O_0 (a new revision), K_t and Phi_t kept."""
        for key in list(self.problems):
            self.close_problem(self.problems[key])
        features = tuple(initial_features) or tuple(self.config.initial_features)
        routines = self.initial.routines or tuple(
            r for r in self.objects.routines if not r.goal)
        self.replace_objects(LearningObjectSet(
            revision=self.objects.revision + 1, input_features=features, routines=routines))
        self.outputs.reset()
        self.actions.reset()

    def note_offered(self, offered: set[str]) -> None:
        """The features the situation's observations offer (O_t's candidate inputs)."""
        self.objects = self.objects.with_offered(offered)

    def set_initial_routine(self, routine: Routine, restored: bool) -> None:
        """A_0: the reactive routine every goal starts from (kept in O_t unless restored)."""
        self.actions.initial = routine
        self.initial = self.initial.with_initial_routine(routine)
        if not restored:
            self.objects = self.objects.with_initial_routine(routine)

    def device_offers(self, actions: Sequence[str]) -> None:
        """The acting actions the device describes (what a search baseline may press)."""
        self.actions.device_actions = tuple(actions)

    def kept(self) -> dict[str, Any]:
        """The kept rejections and the view pairs, as the state file holds them (O_t and
        Phi_t apart)."""
        return {'rejected': dict(self.book.rejected_),
                'rejected_groups': dict(self.outputs.rejected_groups),
                'category_names': sorted(self.outputs.names),
                'rejected_routines': {k: list(v) for k, v in self.actions.rejected_.items()},
                'views': dict(self.views)}

    def restore(self, objects: LearningObjectSet, kept: dict[str, Any]) -> None:
        """O_t, the kept rejections and the view pairs from a state file (`kept`'s form; a
        file written before the view pairs were kept has none)."""
        self.objects = objects
        self.offered |= set(objects.input_features) | set(objects.candidate_features)
        self.book.rejected_ = {str(k): int(v) for k, v in kept.get('rejected', {}).items()}
        self.outputs.rejected_groups = {str(k): int(v) for k, v in
                                        kept.get('rejected_groups', {}).items()}
        self.outputs.names = set(kept.get('category_names', []))
        self.actions.rejected_ = {str(k): (str(v[0]), int(v[1])) for k, v in
                                  kept.get('rejected_routines', {}).items()}
        self.views = {}
        self.note_views({str(k): str(v) for k, v in kept.get('views', {}).items()})

    def rejected_at(self) -> dict[str, int]:
        """Every kept rejection -> the evidence (records, executions) it was rejected at."""
        return {**self.book.rejected_, **self.outputs.rejected_groups,
                **{k: n for k, (_, n) in self.actions.rejected_.items()}}

    async def situation_observations(self, situation: Situation,
                                     labelled_only: bool) -> list[FeatureSet]:
        """The observations of s_t: the goal's, or the most recent `situation_window` ones (a
        bounded window: what one cycle moves does not grow with K_t)."""
        if situation.episode_ids is None:
            return await self.port.observations(labelled_only=labelled_only,
                                                max_results=self.config.situation_window)
        if not situation.episode_ids:
            return []
        return await self.port.observations(list(situation.episode_ids),
                                            labelled_only=labelled_only)

    def sources(self, observations: Sequence[FeatureSet] = ()) -> list[str]:
        """The evidence sources that exist at run time: the features perception offers (every
        one observed so far), the kinds of history memory holds, the configured controls; the
        same for every need: which helps which need is for Phi_t to learn."""
        for sample in observations:
            self.offered.update(sample.features)
        return list(dict.fromkeys([*sorted(self.offered), *HISTORY_SOURCES,
                                   *self.config.control_sources]))

    def problem_for(self, need: Need, branch: Branch, direct_records: int,
                    task: str = '') -> Problem:
        """The open problem of this need (opened now if there is none)."""
        context = context_key(branch.component, need.kind)
        key = f'{context}@{task}'
        problem = self.problems.get(key)
        if problem is not None and not problem.closed:
            if branch.waits:   # it waited for more direct evidence: earlier tries may be redone
                problem.grow(direct_records)
            return problem
        self._problems += 1
        problem = Problem(problem_id=f'problem-{self.config.seed}-{self._problems}',
                          context=context, direct_records=int(direct_records),
                          budget=self.config.evidence_budget, relations=RELATIONS)
        self.problems[key] = problem
        self.selection(branch.component).opened(problem)
        self.port.log('info', f'{problem.problem_id}: {need.description}')
        return problem

    def close_problem(self, problem: Problem, component: str | None = None) -> None:
        if problem.closed:
            return
        problem.closed = True
        component = component or problem.context.split('/')[0]
        self.selection(component).closed(problem)
        self.closed_problems.append(problem.problem_id)
        self.branch(component).closed(problem)
        self.problems = {k: p for k, p in self.problems.items() if p is not problem}

    def branch(self, component: str) -> Branch:
        return {'inputs': self.inputs, 'outputs': self.outputs, 'actions': self.actions,
                'model': self.inputs}[component]

    def open_problems(self) -> list[Problem]:
        return [p for p in self.problems.values() if not p.closed]

    # --- one pass of the loop --------------------------------------------------------------

    async def cycle(self, situation: Situation) -> str:
        """One pass of Algorithm 1 for the observations of a situation (inputs, outputs)."""
        self._take_config()
        self.cycles += 1
        self.plan_id = ''
        self.pending = []
        quality = await evaluate(self, situation)
        found = identify_need(self, quality)
        if found is None:
            for problem in self.open_problems():
                if not problem.context.startswith('actions'):
                    self.close_problem(problem)
            return SUFFICIENT
        branch, need, evaluation = found
        mode = self.config.mode(branch.component)
        if need.component != COMPONENT_MODEL:   # no evidence yet: every strategy collects it
            if mode == 'fixed':
                return OPEN     # the fixed baselines report the need and change nothing
            if mode == 'random':
                return await expand_unverified(self, branch, need, evaluation)
        return await self.select_and_learn(branch, need, evaluation)

    async def adapt(self, situation: Situation, max_cycles: int, max_problems: int = 0,
                    restart: bool = False, initial_features: Sequence[str] = (),
                    cancelled: Callable[[], bool] = lambda: False,
                    collected: Callable[[], Sequence[str]] = lambda: ()) -> str:
        """One adaptation goal: cycles on the situation until O_t is sufficient, a need is
        left open, `max_cycles` ran or `max_problems` problems closed; the episodes the plans
        collected (`collected`) join the situation. The last outcome, or 'cancelled'."""
        self.problem_ids = []
        if restart:
            self.restart(tuple(initial_features))
        closed_before = len(self.closed_problems)
        outcome = OPEN
        for _ in range(max_cycles):
            if cancelled():
                return 'cancelled'
            outcome = await self.cycle(situation)
            situation.add(collected())
            if outcome not in (ACCEPTED, REJECTED, COLLECTED):
                break
            if max_problems and len(self.closed_problems) - closed_before >= max_problems:
                break
        return outcome

    # --- device tasks: A_t ------------------------------------------------------------------

    def routine_for_task(self, goal: str, restart: bool = False) -> tuple[Routine, str]:
        """The routine the next task of a goal runs, and what for (task, verification,
        trial); `restart`: the goal's task starts anew from A_0."""
        if restart:
            self.actions.reset(goal)
            self.replace_objects(self.objects.without_routine_for(goal))
            problem = self.actions.problem(goal)     # the goal's open one (reset forgot the last)
            if problem is not None:
                self.close_problem(problem, 'actions')
        return self.actions.choose(goal)

    async def after_task(self, goal: str, routine: Routine, execution: Execution,
                         learn: bool = True) -> TaskOutcome:
        """What thinking makes of one execution, per the routine strategy: a verification
        run (the verdict concludes once the runs are in), a search baseline's trial, the
        weighing of an adopted routine that failed, or the loop on the routine's need."""
        self._take_config()
        actions = self.actions
        actions.executed(goal, execution)
        mode = self.config.mode(actions.component)
        revision = self.objects.revision
        if actions.verifies(goal, execution):
            concluded = await actions.verification_run(goal, execution)
            if concluded is not None:
                if await self.conclude(actions, *concluded) == ACCEPTED:
                    self.need = None
        elif actions.searches_with(goal, execution):
            if actions.search_step(goal, execution):
                self.accepted += 1
        elif actions.failed_adopted(routine, execution, mode):
            await actions.weigh_failure(goal, routine, execution)
        elif mode != 'fixed' and learn:
            await self._adapt_routine(goal, routine, mode)
        problem = actions.problem(goal)
        return TaskOutcome(adapted=self.objects.revision != revision,
                           problem_id=problem.problem_id if problem else '',
                           problem_open=problem is not None and not problem.closed
                           or actions.verifying_for(goal))

    async def _adapt_routine(self, goal: str, routine: Routine, mode: str) -> None:
        """Evaluate and IdentifyNeed for the routine that served a task; the search baselines
        start a search, the verified loop selects evidence until a selection is not rejected
        (at most the evidence budget and one more)."""
        actions = self.actions
        evaluation = await actions.evaluate(Situation(goal=goal, routine=routine))
        need = actions.identify_need(evaluation)
        self.need = need
        self.set_phase(IDENTIFY_NEED)
        if need is None:
            return
        if mode in ('random', 'rl'):
            actions.start_search(goal, routine, mode)
            return
        self.cycles += 1
        for _ in range(self.config.evidence_budget + 1):
            outcome = await self.select_and_learn(actions, need, evaluation, task=goal)
            actions.remember_problem(goal)
            if outcome != REJECTED:
                return

    async def select_and_learn(self, branch: Branch, need: Need, evaluation: Any,
                               task: str = '') -> str:
        """PlanEvidence -> ... -> ImproveThinking for one selection of a need's problem."""
        problem = None
        if need.component != COMPONENT_MODEL:   # no evidence: nothing to choose from
            problem = self.problem_for(need, branch, branch.direct_records(evaluation), task)
            if problem.problem_id not in self.problem_ids:
                self.problem_ids.append(problem.problem_id)
            if problem.spent:
                self.close_problem(problem, branch.component)
                return OPEN
        plan = await plan_evidence(self, branch, need, evaluation, problem)
        if plan is None:
            if problem is not None and not branch.waits:
                self.close_problem(problem, branch.component)
            return OPEN
        evidence = await collect(self, branch, plan, evaluation)
        if plan.collect_only:
            return COLLECTED
        material = await construct_data(self, branch, plan, evidence, evaluation)
        candidate = await learn(self, branch, plan, material)
        verdict = await verify(self, branch, plan, candidate, material)
        return await self.conclude(branch, plan, evidence, candidate, material, verdict)

    async def conclude(self, branch: Branch, plan: Plan, evidence: Evidence,
                       candidate: Candidate, material: Any, verdict: Verdict) -> str:
        """Steps 8-10 once a verdict is known (routines: after their verification runs)."""
        if verdict.pending:
            return PENDING
        # K_t (and every observer) holds v_t before O_t changes: nothing is used unverified
        update_knowledge(self, branch, plan, evidence, candidate, material, verdict)
        if verdict.accepted:
            await update_object(self, branch, plan, candidate, material, verdict)
        improve_thinking(self, branch, plan, evidence, verdict)
        if verdict.accepted:
            return ACCEPTED
        return REJECTED if plan.problem is None or not plan.problem.closed else OPEN


# --- the ten steps -----------------------------------------------------------------------------


@dataclass
class Quality:
    """q_t: the evaluation of every component the situation concerned, in order."""

    parts: list[tuple[Branch, Any]] = field(default_factory=list)


async def evaluate(core: ThinkingCore, situation: Situation) -> Quality:
    """Evaluate (step 1): q_t = Evaluate(s_t, O_t, K_t). The inputs first; the outputs only
    once the inputs are sufficient and a model exists (an open-set check needs M_t)."""
    core.set_phase(EVALUATE)
    quality = Quality()
    inputs = await core.inputs.evaluate(situation)
    quality.parts.append((core.inputs, inputs))
    core.score = inputs.accuracy
    if core.inputs.identify_need(inputs) is None and core.config.open_set \
            and core.objects.model.model_id:
        quality.parts.append((core.outputs, await core.outputs.evaluate(situation)))
    return quality


def identify_need(core: ThinkingCore, quality: Quality) -> tuple[Branch, Need, Any] | None:
    """IdentifyNeed (step 2): I_t, the first component whose evaluation shows a need."""
    core.set_phase(IDENTIFY_NEED)
    for branch, evaluation in quality.parts:
        need = branch.identify_need(evaluation)
        if need is not None:
            core.need = need
            return branch, need, evaluation
    core.need = None
    return None


async def plan_evidence(core: ThinkingCore, branch: Branch, need: Need, evaluation: Any,
                        problem: Problem | None) -> Plan | None:
    """PlanEvidence (step 3): P_t = Think(I_t, O_t, K_t, Phi_t).

    Phi_t (the component's selection strategy) chooses an evidence source and a scope for the
    problem; memory is asked what it holds for that choice, and a choice for which it holds
    nothing is not a selection (the strategy chooses again). None when nothing is left to
    select, or the budget is spent."""
    core.set_phase(PLAN_EVIDENCE)
    plan_id = core.next_plan_id()
    core.plan_id = plan_id
    if problem is None:   # a need without sources to choose from: collect what it lacks
        plan = Plan(plan_id=plan_id, problem=None, need=need, collect_only=True,
                    selection='no evidence to choose from yet: collect it')
        plan.requests = branch.requests(plan, evaluation)
        core.port.publish(plan.record(core.config.strategy, branch.target,
                                      core.config.verify))
        return plan
    selection = core.selection(branch.component)
    sources = branch.sources(need, evaluation)
    screening = await branch.screen(need, evaluation, sources) \
        if selection.learns and core.config.screening else {}
    past = await core.port.past_plans() if selection.name == 'memory_only' else []
    for _ in range(4 * len(sources) * (1 + len(problem.relations)) + 1):
        if problem.spent:
            return None
        choice = selection.choose(problem, sources, screening, past)
        if choice is None:
            return None
        source, scope, reason = choice
        retrieval = await branch.retrieve(need, evaluation, source, scope)
        if retrieval.records == 0:
            problem.empty_at[(source, scope)] = problem.direct_records
            selection.found_nothing(problem, source, scope)
            core.port.log('info', f'{problem.problem_id}: memory holds nothing for {source}'
                                  + (f' widened by {scope}' if scope else '')
                                  + ' (not a selection)')
            continue
        problem.tried[(source, scope)] = problem.direct_records
        plan = Plan(plan_id=plan_id, problem=problem, need=need, source=source, scope=scope,
                    selection=reason, retrieval=retrieval)
        plan.requests = branch.requests(plan, evaluation)
        plan.candidate_features = retrieval.candidates
        plan.candidate_scores = tuple(float(screening.get(f, math.nan))
                                      for f in plan.candidate_features)
        core.pending = list(plan.candidate_features)
        core.port.publish(plan.record(selection.name if core.config.mode(branch.component)
                                      == 'verified' else core.config.strategy,
                                      branch.target, core.config.verify))
        core.port.log('info', f'{plan_id} for {problem.problem_id}: {source}'
                              + (f' widened by {scope}' if scope else '') + f' ({reason})')
        return plan
    return None


async def collect(core: ThinkingCore, branch: Branch, plan: Plan, evaluation: Any) -> Evidence:
    """Collect (step 4): E_t = Collect(P_t, s_t, K_t, A_t) from the world and memory."""
    core.set_phase(COLLECT, plan.plan_id)
    return await branch.collect(plan, evaluation)


async def construct_data(core: ThinkingCore, branch: Branch, plan: Plan, evidence: Evidence,
                         evaluation: Any) -> Any:
    """ConstructData (step 5): D_t = ConstructData(E_t, P_t, K_t)."""
    core.set_phase(LEARN, plan.plan_id)
    return await branch.construct_data(plan, evidence, evaluation)


async def learn(core: ThinkingCore, branch: Branch, plan: Plan, material: Any) -> Candidate:
    """Learn (step 6): L_t = Learn(D_t, O_t), through learning's services."""
    core.set_phase(LEARN, plan.plan_id)
    candidate = await branch.learn(plan, material)
    if branch.pends and candidate.payload is not None:
        core.pending = [candidate.candidate_id]
    return candidate


async def verify(core: ThinkingCore, branch: Branch, plan: Plan, candidate: Candidate,
                 material: Any) -> Verdict:
    """Verify (step 7): v_t = Verify(L_t, E_t, K_t), the branch's one verification."""
    core.set_phase(VERIFY, candidate.candidate_id)
    if candidate.payload is None:
        return Verdict(False, candidate.reason or 'learning made no candidate of this evidence',
                       inconclusive=candidate.inconclusive)
    verification = await branch.verify(plan, candidate, material)
    for look in verification.earlier:   # K_t holds each rejection before the final verdict
        core.port.publish(VerdictRecord(look.candidate_id, plan.plan_id, look.verdict,
                                        tuple(look.evidence_ids)))
        core.rejected += 1
    return verification.verdict


async def update_object(core: ThinkingCore, branch: Branch, plan: Plan, candidate: Candidate,
                        material: Any, verdict: Verdict) -> None:
    """UpdateObject (step 8): O_{t+1} = UpdateObject(O_t, L_t, v_t), after a positive v_t."""
    if not verdict.accepted:
        raise CycleError(f'{candidate.candidate_id}: UpdateObject without a positive verdict')
    core.set_phase(UPDATE, candidate.candidate_id)
    core.accepted += 1
    await branch.update_object(plan, candidate, material, verdict)
    core.port.log('info', f'accepted {candidate.candidate_id}: {verdict.reason}')


def update_knowledge(core: ThinkingCore, branch: Branch, plan: Plan, evidence: Evidence,
                     candidate: Candidate, material: Any, verdict: Verdict) -> None:
    """UpdateKnowledge (step 9): K_{t+1}: the verdict goes to memory (and the bag) with the
    evidence it rests on; a rejected candidate is kept for later evidence."""
    core.port.publish(VerdictRecord(candidate.candidate_id, plan.plan_id, verdict,
                                    tuple(evidence.evidence_ids)))
    core.pending = [p for p in core.pending if p != candidate.candidate_id]
    if not verdict.accepted and candidate.payload is not None:
        core.rejected += 1
        branch.rejected(plan, candidate, material, verdict)
        core.port.log('info', f'rejected {candidate.candidate_id}: {verdict.reason}')


def improve_thinking(core: ThinkingCore, branch: Branch, plan: Plan, evidence: Evidence,
                     verdict: Verdict) -> None:
    """ImproveThinking (step 10): Phi_{t+1} from the verdict: the selection's outcome, and
    when the problem is solved or its budget spent, one outcome per source it tried."""
    problem = plan.problem
    if problem is None:
        return
    choice = Choice(source=plan.source, scope=plan.scope, records=evidence.records,
                    related=len(evidence.related), useful=bool(verdict.accepted),
                    inconclusive=bool(verdict.inconclusive), reason=verdict.reason,
                    plan_id=plan.plan_id)
    problem.choices.append(choice)
    selection = core.selection(branch.component)
    selection.selected(problem, choice)
    if verdict.accepted:
        problem.solved = True
    if problem.solved or (problem.spent and not problem.widen):
        core.close_problem(problem, branch.component)
    core.on_state()


async def expand_unverified(core: ThinkingCore, branch: Branch, need: Need,
                            evaluation: Any) -> str:
    """The random baselines in place of steps 3-10: the branch plans an expansion of O_t, the
    plan is published, the branch collects and expands O_t without verification, and every
    expansion counts as an accepted update."""
    core.set_phase(PLAN_EVIDENCE)
    plan = Plan(plan_id=core.next_plan_id(), problem=None, need=need)
    core.plan_id = plan.plan_id
    branch.plan_unverified(plan, evaluation)
    core.port.publish(plan.record(core.config.strategy, branch.target, core.config.verify))
    core.pending = list(plan.candidate_features)
    adopted = await branch.expand_unverified(plan, evaluation)
    core.need = None
    core.pending = []
    core.accepted += adopted
    return ADAPTED if adopted else OPEN
