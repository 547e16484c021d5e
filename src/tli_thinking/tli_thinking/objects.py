"""The learning-object set O_t = {X_t, Y_t, M_t, A_t, R_t} as plain data (no ROS)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace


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
class LearningObjectSet:
    """O_t. Immutable: every change makes a new revision."""

    revision: int = 0
    input_features: tuple[str, ...] = ()
    candidate_features: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    model: ModelRecord = field(default_factory=ModelRecord)
    relations: tuple[RecognitionRelation, ...] = ()
    last_candidate_id: str = ''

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
