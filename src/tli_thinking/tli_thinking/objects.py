"""The learning-object set O_t = {X_t, Y_t, M_t, A_t, R_t} as plain data (no ROS)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from tli_common.routines import Routine


@dataclass(frozen=True)
class ModelRecord:
    """M_t: the model realising the recognition relation."""

    model_id: str = ''
    model_type: str = ''
    input_features: tuple[str, ...] = ()
    classes: tuple[str, ...] = ()
    validation_score: float = float('nan')
    training_samples: int = 0


@dataclass(frozen=True)
class RecognitionRelation:
    """R_t^rec: (X_t, M_t) -> Y_t, with its verified reliability."""

    inputs: tuple[str, ...]
    model_id: str
    outputs: tuple[str, ...]
    reliability: float


@dataclass(frozen=True)
class ActionRelation:
    """R_t^act: routine -> goal, with its verified success rate."""

    routine: str
    goal: str
    reliability: float


@dataclass(frozen=True)
class LearningObjectSet:
    """O_t. Immutable: every change makes a new revision."""

    revision: int = 0
    input_features: tuple[str, ...] = ()
    candidate_features: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    model: ModelRecord = field(default_factory=ModelRecord)
    relations: tuple[RecognitionRelation, ...] = ()
    last_candidate_id: str = ''
    routines: tuple[Routine, ...] = ()                # A_t
    action_relations: tuple[ActionRelation, ...] = ()  # R_t^act

    def routine_for(self, goal: str) -> Routine | None:
        """The routine A_t uses for a goal: the one related to it, else the general one."""
        names = {r.name: r for r in self.routines}
        for relation in self.action_relations:
            if relation.goal == goal and relation.routine in names:
                return names[relation.routine]
        general = [r for r in self.routines if not r.goal]
        return general[0] if general else None

    def with_initial_routine(self, routine: Routine) -> LearningObjectSet:
        """A_0: the general routine for any goal (revision unchanged: it is the start)."""
        return replace(self, routines=(*self.routines, routine))

    def with_routine(self, routine: Routine, goal: str, reliability: float,
                     candidate_id: str = '') -> LearningObjectSet:
        """Adopt a routine for a goal: A_t gains it and R_t^act relates it to the goal."""
        routines = tuple(r for r in self.routines if r.name != routine.name) + (routine,)
        relations = tuple(a for a in self.action_relations if a.goal != goal) + (
            ActionRelation(routine.name, goal, float(reliability)),)
        return replace(self, revision=self.revision + 1, routines=routines,
                       action_relations=relations, last_candidate_id=candidate_id)

    def without_routine_for(self, goal: str) -> LearningObjectSet:
        """Fall back: drop the goal's own routine; the general routine serves it again."""
        dropped = {a.routine for a in self.action_relations if a.goal == goal}
        relations = tuple(a for a in self.action_relations if a.goal != goal)
        keep_names = {a.routine for a in relations}
        routines = tuple(r for r in self.routines
                         if r.name not in dropped or r.name in keep_names or not r.goal)
        return replace(self, revision=self.revision + 1, routines=routines,
                       action_relations=relations)

    def with_offered(self, offered: set[str]) -> LearningObjectSet:
        """Record the features perception offers that are not active (no revision change)."""
        cands = tuple(sorted(set(offered) - set(self.input_features)))
        if cands == self.candidate_features:
            return self
        return replace(self, candidate_features=cands)

    def with_inputs(self, features: tuple[str, ...], candidate_id: str) -> LearningObjectSet:
        cands = tuple(sorted(set(self.candidate_features) - set(features)))
        return replace(self, revision=self.revision + 1, input_features=tuple(features),
                       candidate_features=cands, last_candidate_id=candidate_id)

    def with_model(self, model: ModelRecord, reliability: float,
                   candidate_id: str = '') -> LearningObjectSet:
        """Adopt a model: M_t, Y_t and the recognition relation R_t change together."""
        relation = RecognitionRelation(inputs=model.input_features, model_id=model.model_id,
                                       outputs=model.classes, reliability=reliability)
        return replace(self, revision=self.revision + 1, model=model, outputs=model.classes,
                       relations=(relation,),
                       last_candidate_id=candidate_id or self.last_candidate_id)
