"""Two search baselines for a shorter routine (no ROS): random actions and tabular Q-learning.

Both propose open-loop action sequences as trials; the caller executes each one (with its own
final check of the goal) and reports the outcome with `observe(sequence, success)`. Both are
deterministic given their numpy Generator. Actions are opaque names.

RandomActionSearch draws sequences blindly from the device's actions and keeps the first one
that worked (no verification beyond that single trial).

QLearningSearch is a tabular Q-learning agent over the ACT skeleton of the initial routine:
the routine's ACT steps outside loops are executed as they come, and at every loop block the
agent decides whether to repeat the block's ACT actions once more or to leave. A state is the
position in that skeleton: the repetitions (r_0, ..., r_j) of loops 0..j so far, j being the loop
deciding now and each r in 0..loop_max (with one loop simply (r,)); at r_j == loop_max only
'leave' is possible. Earlier loops' counts are part of the state because the outcome depends on
all of them (without them two loops would not be a Markov decision process). An episode is one
trial: an epsilon-greedy rollout gives the open-loop sequence; the rewards are -step_cost per
executed action and success_reward / failure_reward at the end. After the outcome is observed,
the episode's transitions are backed up with the
Q-learning rule Q(s,a) += alpha * (r + gamma * max_a' Q(s',a') - Q(s,a)), from the last
transition to the first (reverse replay of the episode, so the end reward reaches the first
decision in one episode; the rule and its off-policy max backup are unchanged). Q starts at 0,
which with negative step costs makes untried actions look better than tried ones that failed:
exploration is systematic rather than purely random.

Expected cost: the agent cannot know that leaving a loop after r < k repetitions fails until it
has tried it, and the optimistic start prefers an untried (shorter) exit over a tried repeat, so
it typically fails about once per repetition count below the needed one before it succeeds, and
then needs confirm_runs greedy successes: about k + confirm_runs trials, failure fraction near
k / (k + confirm_runs). epsilon defaults to 0.1: the zero start already explores, and every
epsilon deviation after the first success costs confirmation trials (docs/measurements.md).

Tie rules: the epsilon-greedy rollout breaks ties between equally valued actions at random
(with the rng); `greedy()` is deterministic and prefers 'leave' on ties (the shorter sequence).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tli_common.routines import ACT, Routine

REPEAT = 'repeat'
LEAVE = 'leave'

State = tuple[int, ...]       # repetitions of loop 0, 1, ..., j so far (j: the current loop)


class _TrialSearch:
    """The bookkeeping of a search by trials: budget, counts and the (sequence, success) log."""

    name = 'search'

    def __init__(self, budget: int) -> None:
        if budget < 1:
            raise ValueError(f'budget must be >= 1, got {budget}')
        self.budget = budget
        self.trials = 0
        self.failures = 0
        self.history: list[tuple[tuple[str, ...], bool]] = []

    @property
    def exhausted(self) -> bool:
        return self.trials >= self.budget

    def _check_budget(self) -> None:
        if self.exhausted:
            raise RuntimeError(f'{self.name} used its budget of {self.budget} trials')

    def _count(self, sequence: tuple[str, ...], success: bool) -> None:
        self.trials += 1
        self.history.append((sequence, bool(success)))
        if not success:
            self.failures += 1


class RandomActionSearch(_TrialSearch):
    """Random open-loop sequences: length uniform in [min_length, max_length], actions iid."""

    name = 'random search'

    def __init__(self, actions: Sequence[str], rng: np.random.Generator, min_length: int = 2,
                 max_length: int = 6, budget: int = 10) -> None:
        if not actions:
            raise ValueError('random search needs at least one action')
        if not 1 <= min_length <= max_length:
            raise ValueError(f'need 1 <= min_length <= max_length, got {min_length}, '
                             f'{max_length}')
        super().__init__(budget)
        self.actions = tuple(actions)
        self.rng = rng
        self.min_length, self.max_length = min_length, max_length
        self.found: tuple[str, ...] | None = None

    def propose(self) -> tuple[str, ...]:
        self._check_budget()
        length = int(self.rng.integers(self.min_length, self.max_length + 1))
        picks = self.rng.integers(0, len(self.actions), size=length)
        return tuple(self.actions[int(i)] for i in picks)

    def observe(self, sequence: Sequence[str], success: bool) -> None:
        sequence = tuple(sequence)
        self._count(sequence, success)
        if success and self.found is None:
            self.found = sequence


@dataclass(frozen=True)
class _Loop:
    actions: tuple[str, ...]     # the block's ACT actions (one repetition)
    most: int                    # loop_max
    after: tuple[str, ...]       # ACT actions outside loops up to the next loop (or the end)


@dataclass(frozen=True)
class _Transition:
    state: State
    action: str
    reward: float
    next_state: State | None     # None: the episode ends


def _skeleton(routine: Routine) -> tuple[tuple[str, ...], tuple[_Loop, ...]]:
    """The routine's ACT actions before the first loop, and its loops with what follows them.

    Loop blocks without ACT steps add no actions and are left out.
    """
    prefix: list[str] = []
    loops: list[tuple[tuple[str, ...], int, list[str]]] = []
    for loop, block in routine.loop_blocks():
        acts = tuple(s.action for s in block if s.kind == ACT)
        if loop >= 0 and acts:
            loops.append((acts, block[0].loop_max, []))
        elif loop < 0:
            (loops[-1][2] if loops else prefix).extend(acts)
    return tuple(prefix), tuple(_Loop(a, m, tuple(after)) for a, m, after in loops)


class QLearningSearch(_TrialSearch):
    """Tabular Q-learning over the repetitions of the initial routine's loops (module docs)."""

    name = 'Q-learning search'

    def __init__(self, routine: Routine, rng: np.random.Generator, alpha: float = 0.5,
                 gamma: float = 1.0, epsilon: float = 0.1, step_cost: float = 0.05,
                 success_reward: float = 1.0, failure_reward: float = -1.0,
                 confirm_runs: int = 2, budget: int = 30) -> None:
        if not 0.0 < alpha <= 1.0:
            raise ValueError(f'alpha must be in (0, 1], got {alpha}')
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f'gamma must be in [0, 1], got {gamma}')
        if not 0.0 <= epsilon <= 1.0:
            raise ValueError(f'epsilon must be in [0, 1], got {epsilon}')
        if confirm_runs < 1:
            raise ValueError('confirm_runs must be >= 1')
        super().__init__(budget)
        self.routine = routine
        self.rng = rng
        self.alpha, self.gamma, self.epsilon = alpha, gamma, epsilon
        self.step_cost = step_cost
        self.success_reward, self.failure_reward = success_reward, failure_reward
        self.confirm_runs = confirm_runs
        self.prefix, self.loops = _skeleton(routine)
        if not self.prefix and not self.loops:
            raise ValueError(f'routine {routine.name!r} has no ACT steps to search over')
        self._q: dict[State, dict[str, float]] = {}     # filled with zeros when visited
        self._proposed: dict[tuple[str, ...], list[_Transition]] = {}

    # -- the MDP -------------------------------------------------------------------------------

    def _choices(self, state: State) -> tuple[str, ...]:
        j, r = len(state) - 1, state[-1]
        return (REPEAT, LEAVE) if r < self.loops[j].most else (LEAVE,)

    def _step(self, state: State, action: str) -> tuple[tuple[str, ...], _Transition]:
        """The actions an MDP action executes and its transition (end reward not included)."""
        j = len(state) - 1
        loop = self.loops[j]
        if action == REPEAT:
            acts, nxt = loop.actions, state[:-1] + (state[-1] + 1,)
        else:
            acts = loop.after
            nxt = state + (0,) if j + 1 < len(self.loops) else None
        return acts, _Transition(state, action, -self.step_cost * len(acts), nxt)

    def _rollout(self, explore: bool) -> tuple[tuple[str, ...], list[_Transition]]:
        sequence = list(self.prefix)
        path: list[_Transition] = []
        state: State | None = (0,) if self.loops else None
        while state is not None:
            action = self._pick(state, explore)
            acts, transition = self._step(state, action)
            sequence.extend(acts)
            path.append(transition)
            state = transition.next_state
        return tuple(sequence), path

    def _pick(self, state: State, explore: bool) -> str:
        values = self._values(state)
        choices = self._choices(state)
        if len(choices) == 1:
            return choices[0]
        if explore:
            if self.rng.random() < self.epsilon:
                return choices[int(self.rng.integers(len(choices)))]
            best = max(values[a] for a in choices)
            tied = [a for a in choices if values[a] == best]
            return tied[int(self.rng.integers(len(tied)))] if len(tied) > 1 else tied[0]
        best = max(values[a] for a in choices)
        return LEAVE if values[LEAVE] == best else REPEAT

    # -- the search ----------------------------------------------------------------------------

    def propose(self) -> tuple[str, ...]:
        """The next trial: an epsilon-greedy rollout."""
        self._check_budget()
        sequence, path = self._rollout(explore=True)
        self._proposed[sequence] = path
        return sequence

    def greedy(self) -> tuple[str, ...]:
        """The greedy sequence (ties: 'leave')."""
        return self._rollout(explore=False)[0]

    def repetitions(self, sequence: Sequence[str]) -> tuple[int, ...] | None:
        """How often each loop's actions repeat in `sequence` (None: not of the skeleton)."""
        path = self._parse(tuple(sequence))
        if path is None:
            return None
        counts = [0] * len(self.loops)
        for t in path:
            if t.action == REPEAT:
                counts[len(t.state) - 1] += 1
        return tuple(counts)

    def observe(self, sequence: Sequence[str], success: bool) -> None:
        """Learn from a trial's outcome (the sequence must be one of the skeleton's)."""
        sequence = tuple(sequence)
        path = self._proposed.pop(sequence, None) or self._parse(sequence)
        if path is None:
            raise ValueError(f'{sequence} is not a sequence of the ACT skeleton of '
                             f'{self.routine.name!r}')
        self._proposed.clear()
        self._count(sequence, success)
        end = self.success_reward if success else self.failure_reward
        for index in range(len(path) - 1, -1, -1):
            t = path[index]
            reward = t.reward + (end if index == len(path) - 1 else 0.0)
            future = 0.0 if t.next_state is None else max(self._values(t.next_state).values())
            q = self._values(t.state)
            q[t.action] += self.alpha * (reward + self.gamma * future - q[t.action])

    @property
    def converged(self) -> bool:
        """The last confirm_runs trials were all the (current) greedy sequence and succeeded."""
        if len(self.history) < self.confirm_runs:
            return False
        greedy = self.greedy()
        return all(seq == greedy and ok for seq, ok in self.history[-self.confirm_runs:])

    @property
    def found(self) -> tuple[str, ...] | None:
        return self.greedy() if self.converged else None

    def _values(self, state: State) -> dict[str, float]:
        if state not in self._q:
            self._q[state] = {a: 0.0 for a in self._choices(state)}
        return self._q[state]

    def q_table(self) -> dict[State, dict[str, float]]:
        """A copy of Q for the visited states: {(r_0, ..., r_j): {'repeat'|'leave': value}}.

        A state is the repetitions of loops 0..j so far, j being the loop deciding now.
        """
        return {state: dict(values) for state, values in self._q.items()}

    def _parse(self, sequence: tuple[str, ...]) -> list[_Transition] | None:
        """The transitions that produce `sequence` (fewest repetitions first on ambiguity)."""
        n = len(self.prefix)
        if sequence[:n] != self.prefix:
            return None
        if not self.loops:
            return [] if len(sequence) == n else None

        def walk(state: State | None, at: int) -> list[_Transition] | None:
            if state is None:
                return [] if at == len(sequence) else None
            for action in reversed(self._choices(state)):      # leave first
                acts, t = self._step(state, action)
                if sequence[at:at + len(acts)] == acts:
                    rest = walk(t.next_state, at + len(acts))
                    if rest is not None:
                        return [t] + rest
            return None

        return walk((0,), n)
