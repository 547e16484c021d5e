"""The actions branch of the loop (no ROS): A_t and R_t^act, shorter routines from history.

The situation is a goal and the executions of its routine so far (since the goal's task was
restarted, or all of them). Evaluate (`routine_reasoning.evaluate_routine`): how efficient the
routine is. IdentifyNeed: a reactive routine that reaches the goal but mostly senses and
decides, or misses the time limit (``actions/inefficient_routine``).

What a selected evidence source gives an actions need:

* successful / failed executions: those executions of the routine (direct, or widened to
  related history of K_t by the shared goal or the shared acting actions); learning
  (ProposeRoutine) infers an open-loop candidate when every one that reached the goal pressed
  the same sequence, or says why not (too few: inconclusive);
* past similar tasks: the routine a verified update of an earlier problem adopted for the goal;
* a noise control: a random sequence of the device's actions;
* observations (features, unknown clusters, partial matches): nothing a routine is made of.

Verify: the candidate runs the next `routine_verify_runs` tasks (the evaluator prepares the
device for each, as for any task); any failure rejects it, all successes in time with fewer
steps accept it. Until then the verdict is pending and the problem stays open; a problem whose
evidence was too little waits for more executions. UpdateObject: A_t gains the routine and
R_t^act relates it to the goal with its verified success rate. When an adopted routine fails a
task, its record for the goal (every execution of it since the goal's task was restarted) is
weighed against the reactive routine's (`routine_reasoning.weigh_failed_routine`): it stays,
R_t^act carrying the record's success rate, only when it does the job more often by the test;
otherwise it is dropped (kept as evidence) and the goal falls back to the reactive routine.

The baselines: ``fixed`` keeps A_0; ``random`` (random action search) and ``rl`` (tabular
Q-learning) try open-loop sequences as tasks, without verification.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tli_common.routines import (ACT, Execution, kind_of, open_loop, ORIGIN_INITIAL,
                                 ORIGIN_SEARCHED, Routine)

from tli_thinking.vocabulary import (Candidate, candidate_record, Evidence, evidence_record,
                                     Plan, Retrieval, Situation, Verification)
from tli_thinking.port import (Criterion, DIRECT, EXECUTION, FAILED, HOLDOUT, MEMORY,
                               OP_REPLACE_ROUTINE, PAST_TASKS, RANDOM_NOISE, Request,
                               SHARED_ACTIONS, SHARED_GOAL, SUCCESSFUL, TRAIN, Verdict)
from tli_thinking.reasoning import COMPONENT_ACTIONS, Need
from tli_thinking.routine_reasoning import (evaluate_routine, identify_routine_need,
                                            RoutineEvaluation, routine_verdict,
                                            weigh_failed_routine)
from tli_thinking.routine_search import QLearningSearch, RandomActionSearch

PURPOSE_TASK = 'task'
PURPOSE_VERIFICATION = 'verification'
PURPOSE_TRIAL = 'trial'


@dataclass
class ActionsEvaluation:
    goal: str
    routine: Routine
    executions: list[Execution]
    quality: RoutineEvaluation


@dataclass
class ActionsRetrieval:
    executions: list[Execution] = field(default_factory=list)
    candidate: Routine | None = None


@dataclass
class Verifying:
    """A candidate routine under verification by the next tasks."""

    plan: Plan
    evidence: Evidence
    candidate: Candidate
    routine: Routine
    length: float
    runs: list[Execution] = field(default_factory=list)


class ActionsBranch:
    component = 'actions'
    target = COMPONENT_ACTIONS
    waits = True
    pends = True

    def __init__(self, core) -> None:
        self.core = core
        self.initial: Routine | None = None
        self.device_actions: tuple[str, ...] = ()
        self.verifying: dict[str, Verifying] = {}      # goal -> candidate under verification
        self.searches: dict[str, dict[str, Any]] = {}  # goal -> search baseline state
        self.since: dict[str, list[str]] = {}          # goal -> executions since its restart
        # rejected candidates (kept): id -> (why, executions run by then)
        self.rejected_: dict[str, tuple[str, int]] = {}
        self.count = 0                                 # executions this node ran
        self._last_problem: dict[str, Any] = {}        # goal -> its latest problem
        self._rng = np.random.default_rng([core.config.seed, 4])

    @property
    def port(self):
        return self.core.port

    def reset(self, goal: str = '') -> None:
        """A new task for a goal ('' : every goal): start from A_0, forget its search."""
        for g in ([goal] if goal else list(set(self.verifying) | set(self.searches)
                                            | set(self.since))):
            self.verifying.pop(g, None)
            self.searches.pop(g, None)
            self.since[g] = []
        if goal:
            self._last_problem.pop(goal, None)

    def closed(self, problem) -> None:
        """Nothing to do when a problem closes."""

    # --- which routine serves a task -------------------------------------------------------

    def choose(self, goal: str) -> tuple[Routine, str]:
        """The routine for the next task of a goal, and what its execution is for."""
        if goal in self.verifying:
            return self.verifying[goal].routine, PURPOSE_VERIFICATION
        search = self.searches.get(goal)
        if search is not None and not search['done']:
            sequence = search['agent'].propose()
            search['last'] = sequence
            name = f'{search["strategy"]}_trial_{search["agent"].trials + 1}'
            return open_loop(name, sequence, ORIGIN_SEARCHED, goal), PURPOSE_TRIAL
        routine = self.core.objects.routine_for(goal)
        if routine is None:
            raise ValueError('A_t holds no routine for this goal')
        return routine, PURPOSE_TASK

    # --- after a task ----------------------------------------------------------------------

    def executed(self, goal: str, execution: Execution) -> None:
        """One more execution this node ran (for the goal's record since its restart)."""
        self.count += 1
        if goal in self.since:
            self.since[goal].append(execution.execution_id)

    def verifies(self, goal: str, execution: Execution) -> bool:
        """The execution is a verification run of the goal's candidate."""
        return execution.purpose == PURPOSE_VERIFICATION and goal in self.verifying

    def verifying_for(self, goal: str) -> bool:
        return goal in self.verifying

    def searches_with(self, goal: str, execution: Execution) -> bool:
        """The execution is a trial of the goal's search baseline."""
        return execution.purpose == PURPOSE_TRIAL and goal in self.searches

    def failed_adopted(self, routine: Routine, execution: Execution, mode: str) -> bool:
        """An adopted routine failed a task: its record is weighed (the search baselines keep
        what they adopted: they neither verify nor monitor)."""
        return (mode == 'verified' and not routine.reactive and not execution.success
                and routine.origin != ORIGIN_INITIAL)

    def start_search(self, goal: str, routine: Routine, mode: str) -> None:
        """The search baseline of a goal (random action search or Q-learning), once."""
        if goal in self.searches:
            return
        budget = self.core.config.routine_search_budget
        agent = (RandomActionSearch(self.device_actions or routine.acting_actions, self._rng,
                                    budget=budget)
                 if mode == 'random' else QLearningSearch(routine, self._rng, budget=3 * budget))
        self.searches[goal] = {'agent': agent, 'done': False, 'last': (), 'strategy': mode}

    def remember_problem(self, goal: str) -> None:
        problem = self.problem(goal)
        if problem is not None:
            self._last_problem[goal] = problem

    async def weigh_failure(self, goal: str, routine: Routine, execution: Execution) -> None:
        """Keep the adopted routine that failed this task, or fall back (see the module doc)."""
        core = self.core
        executions = await self._executions(goal)
        if execution.execution_id not in {e.execution_id for e in executions}:
            executions.append(execution)
        planned = routine.acting_actions
        record = [e for e in executions if e.routine == routine.name
                  and e.acting_actions == planned[:len(e.acting_actions)]]
        fallback = [e for e in executions if e.origin == ORIGIN_INITIAL]
        weighed = weigh_failed_routine(record, fallback, core.config.routine_keep_confidence)
        if weighed.keep:
            core.replace_objects(core.objects.with_routine(
                routine, goal, weighed.successes / weighed.runs, core.objects.last_candidate_id))
            self.port.log('warning', f'{routine.name!r} failed task {execution.execution_id}: '
                                     f'{weighed.reason}')
            return
        self.rejected_[f'{routine.name}@{execution.execution_id}'] = (
            f'failed in task {execution.execution_id}: {weighed.reason}; fell back to the '
            'reactive routine', self.count)
        core.replace_objects(core.objects.without_routine_for(goal))
        self.port.log('warning', f'{routine.name!r} failed: {weighed.reason}; back to the '
                                 'reactive routine')

    def problem(self, goal: str):
        """The goal's open problem, or its latest one."""
        for key, problem in self.core.problems.items():
            if key.endswith(f'@{goal}'):
                return problem
        return self._last_problem.get(goal)

    async def _executions(self, goal: str, routine: str = '') -> list[Execution]:
        """Memory's executions for the goal (of one routine, or all) since its task's restart."""
        executions = await self.port.executions(routine=routine, goal=goal)
        wanted = self.since.get(goal)
        if wanted is not None:
            keep = set(wanted)
            executions = [e for e in executions if e.execution_id in keep]
        return executions

    async def evaluate(self, situation: Situation) -> ActionsEvaluation:
        routine = situation.routine
        executions = await self._executions(situation.goal, routine.name)
        return ActionsEvaluation(situation.goal, routine, executions,
                                 evaluate_routine(routine, executions))

    def identify_need(self, ev: ActionsEvaluation) -> Need | None:
        return identify_routine_need(ev.routine, ev.quality,
                                     self.core.config.routine_min_efficiency)

    def direct_records(self, ev: ActionsEvaluation) -> int:
        return len(ev.executions)

    # --- PlanEvidence ----------------------------------------------------------------------

    def sources(self, need: Need, ev: ActionsEvaluation) -> list[str]:
        return self.core.sources()

    async def screen(self, need: Need, ev: ActionsEvaluation,
                     sources: Sequence[str]) -> dict[str, float]:
        """The evidence at hand: the share of the direct executions that reached the goal
        (successful executions) or did not (failed ones)."""
        if not ev.executions:
            return {}
        reached = float(np.mean([e.goal_reached for e in ev.executions]))
        return {SUCCESSFUL: reached, FAILED: 1.0 - reached}

    async def retrieve(self, need: Need, ev: ActionsEvaluation, source: str,
                       scope: str) -> Retrieval:
        related: list[Execution] = []
        if scope != DIRECT:
            related = await self._related(ev, scope)
            if not related:
                return Retrieval(records=0)
        executions = list(ev.executions) + related
        payload = ActionsRetrieval()
        if source in (SUCCESSFUL, FAILED):
            payload.executions = [e for e in executions
                                  if e.goal_reached == (source == SUCCESSFUL)]
            if not payload.executions:
                return Retrieval(records=0)
            used = {e.execution_id for e in payload.executions}
            return Retrieval(records=len(payload.executions),
                             related=tuple(e.execution_id for e in related
                                           if e.execution_id in used), payload=payload)
        if source == PAST_TASKS:
            context = f'{self.component}/{need.kind}'
            past = [u for u in await self.port.past_updates()
                    if u.context == context and u.goal == ev.goal and u.routine is not None]
            if not past:
                return Retrieval(records=0)
            steps = [s.action for s in past[-1].routine.steps]
            payload.candidate = open_loop(f'{ev.routine.name}_recalled', steps, ORIGIN_SEARCHED,
                                          ev.goal)
            return Retrieval(records=1, payload=payload)
        if source == RANDOM_NOISE:
            acts = [a for a in (self.device_actions or ev.routine.acting_actions)
                    if kind_of(a) == ACT]
            rng = np.random.default_rng([self.core.config.seed, self.count, 0x5EED])
            seq = [acts[int(i)] for i in rng.integers(len(acts), size=int(rng.integers(2, 7)))]
            payload.candidate = open_loop(f'{ev.routine.name}_noise', seq, ORIGIN_SEARCHED,
                                          ev.goal)
            return Retrieval(records=1, payload=payload)
        # observations: nothing a routine is made of, but memory holds them
        return Retrieval(records=await self.port.count_observations(), payload=payload)

    async def _related(self, ev: ActionsEvaluation, relation: str) -> list[Execution]:
        own = {e.execution_id for e in ev.executions}
        if relation == SHARED_GOAL:
            found = await self.port.related_executions(goal=ev.goal)
        elif relation == SHARED_ACTIONS and ev.executions:
            found = await self.port.related_executions(actions=ev.executions[0].acting_actions)
        else:
            return []   # observations: nothing a routine is made of
        return [e for e in found if e.execution_id not in own and e.routine == ev.routine.name]

    def requests(self, plan: Plan, ev: ActionsEvaluation) -> tuple[Request, ...]:
        payload: ActionsRetrieval = plan.retrieval.payload
        runs = Request(EXECUTION, self.core.config.routine_verify_runs, HOLDOUT,
                       'repeated executions of the candidate on the next tasks before it may '
                       'replace A_t')
        if payload.executions:
            what = 'reached' if plan.source == SUCCESSFUL else 'did not reach'
            return (Request(plan.source, len(payload.executions), TRAIN,
                            f'executions of the routine that {what} the goal'), runs)
        if payload.candidate is not None:
            return (runs,)
        return (Request(plan.source, plan.retrieval.records, TRAIN,
                        f'{plan.source} from memory'),)

    # --- Collect / ConstructData / Learn ---------------------------------------------------

    async def collect(self, plan: Plan, ev: ActionsEvaluation) -> Evidence:
        payload: ActionsRetrieval = plan.retrieval.payload
        evidence = Evidence(records=plan.retrieval.records, related=plan.retrieval.related,
                            payload=payload)
        ids = [e.execution_id for e in payload.executions]
        evidence.evidence_ids.append(evidence_record(
            self.core, plan, plan.source or 'memory', plan.source or MEMORY, TRAIN, ids,
            cost=0.1 * len(plan.retrieval.related), records=plan.retrieval.records,
            related=plan.retrieval.related).evidence_id)
        return evidence

    async def construct_data(self, plan: Plan, evidence: Evidence,
                             ev: ActionsEvaluation) -> tuple[ActionsEvaluation, Evidence]:
        return ev, evidence

    async def learn(self, plan: Plan, material) -> Candidate:
        ev, evidence = material
        payload: ActionsRetrieval = evidence.payload
        cid = f'{plan.plan_id}-routine'
        candidate, findings = payload.candidate, ()
        if candidate is None:
            if not payload.executions:
                return Candidate(cid, None, 'no routine executions in this evidence')
            proposal = await self.port.propose_routine(
                ev.routine, payload.executions, self.core.config.routine_min_support)
            for finding in proposal.findings:
                self.port.log('info', f'history of {ev.routine.name!r}: {finding}')
            if proposal.candidate is None:
                short = (proposal.support < self.core.config.routine_min_support
                         and not proposal.contradicting)
                if not short:   # the history speaks against a shorter routine: kept
                    self.rejected_[f'{plan.plan_id}-none'] = (proposal.reason, self.count)
                return Candidate(cid, None, proposal.reason, inconclusive=short)
            candidate, findings = proposal.candidate, proposal.findings
        self.port.publish(candidate_record(plan, Candidate(cid), OP_REPLACE_ROUTINE,
                                           routine=candidate, findings=tuple(findings),
                                           evidence_ids=tuple(evidence.evidence_ids)))
        return Candidate(cid, candidate)

    async def verify(self, plan: Plan, candidate: Candidate, material) -> Verification:
        """Pending: the next tasks of the goal run the candidate (see `verification_run`)."""
        ev, evidence = material
        reaching = [e for e in ev.executions if e.goal_reached] or ev.executions
        length = sum(len(e.steps) for e in reaching) / max(1, len(reaching))
        self.verifying[ev.goal] = Verifying(plan, evidence, candidate, candidate.payload,
                                            length)
        self.port.log('info', f'candidate {candidate.payload.acting_actions}: verifying by '
                              f'{self.core.config.routine_verify_runs} executions')
        return Verification(Verdict(False, f'verifying by '
                                           f'{self.core.config.routine_verify_runs} executions',
                                    pending=True))

    async def verification_run(self, goal: str, execution: Execution) -> tuple | None:
        """One more run of the goal's candidate; once the runs decide, what the loop concludes
        with: (plan, evidence, candidate, material, verdict). None while undecided."""
        state = self.verifying[goal]
        state.runs.append(execution)
        v = routine_verdict(state.routine, state.length, state.runs,
                            self.core.config.routine_verify_runs)
        if v.accepted is None:
            return None
        del self.verifying[goal]
        verdict = Verdict(
            accepted=bool(v.accepted), reason=v.reason,
            criteria=tuple(Criterion(n, float(val), float(th), bool(ok))
                           for n, val, th, ok in v.criteria),
            candidate_scores=tuple(float(e.success) for e in state.runs),
            win_fraction=v.successes / max(1, v.runs))
        state.evidence.evidence_ids.extend(e.execution_id for e in state.runs)
        return state.plan, state.evidence, state.candidate, (goal, v), verdict

    async def update_object(self, plan: Plan, candidate: Candidate, material,
                            verdict: Verdict) -> None:
        goal, v = material
        core = self.core
        core.replace_objects(core.objects.with_routine(
            candidate.payload, goal, v.successes / v.runs, candidate.candidate_id))

    def rejected(self, plan: Plan, candidate: Candidate, material, verdict: Verdict) -> None:
        self.rejected_[candidate.candidate_id] = (verdict.reason, self.count)

    # --- the search baselines --------------------------------------------------------------

    def search_step(self, goal: str, execution: Execution) -> bool:
        """A trial's outcome to the search; True when it ended and A_t adopted its sequence
        (without verification)."""
        search = self.searches[goal]
        agent = search['agent']
        agent.observe(search['last'], execution.success)
        found = agent.found
        if found is None and not agent.exhausted:
            return False
        search['done'] = True
        strategy = search['strategy']
        sequence = found if found is not None else (
            agent.greedy() if strategy == 'rl' else search['last'])
        name = f'{strategy}_routine'
        routine = open_loop(name, sequence, ORIGIN_SEARCHED, goal)
        self.core.replace_objects(self.core.objects.with_routine(
            routine, goal, 1.0 if found is not None else 0.0,
            f'{name}@{execution.execution_id}'))
        self.port.log('info', f'{strategy} search adopted {sequence} after {agent.trials} '
                              f'trials ({agent.failures} failed)')
        return True
