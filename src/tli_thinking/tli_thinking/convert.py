"""Message <-> core conversion for the thinking node (the one place that touches both)."""

from __future__ import annotations

from tli_msgs.msg import (LearningNeed, LearningObjects, ModelInfo, Relation,
                          VerificationProtocol, VerificationResult)

from tli_common.conversions import routine_from_msg, routine_to_msg
from tli_thinking.objects import (ActionRelation, LearningObjectSet, ModelRecord,
                                  RecognitionRelation)
from tli_thinking.reasoning import Need, Protocol, Verdict


def model_from_msg(msg: ModelInfo) -> ModelRecord:
    return ModelRecord(model_id=msg.model_id, model_type=msg.model_type,
                       input_features=tuple(msg.input_features), classes=tuple(msg.classes),
                       validation_score=float(msg.validation_score),
                       training_samples=int(msg.training_samples))


def model_to_msg(model: ModelRecord) -> ModelInfo:
    return ModelInfo(model_id=model.model_id, model_type=model.model_type,
                     input_features=list(model.input_features), classes=list(model.classes),
                     validation_score=float(model.validation_score),
                     training_samples=int(model.training_samples))


def objects_to_msg(objects: LearningObjectSet) -> LearningObjects:
    msg = LearningObjects()
    msg.revision = objects.revision
    msg.input_features = list(objects.input_features)
    msg.candidate_features = list(objects.candidate_features)
    msg.outputs = list(objects.outputs)
    msg.model = model_to_msg(objects.model)
    msg.relations = [Relation(kind=Relation.KIND_RECOGNITION, inputs=list(r.inputs),
                              model_id=r.model_id, outputs=list(r.outputs),
                              reliability=float(r.reliability)) for r in objects.relations]
    msg.relations += [Relation(kind=Relation.KIND_ACTION, routine=a.routine, goal=a.goal,
                               reliability=float(a.reliability))
                      for a in objects.action_relations]
    msg.routines = [routine_to_msg(r) for r in objects.routines]
    msg.last_candidate_id = objects.last_candidate_id
    return msg


def objects_from_msg(msg: LearningObjects) -> LearningObjectSet:
    """O_t back from its message (a restart restores what thinking last published)."""
    recognition = tuple(RecognitionRelation(inputs=tuple(r.inputs), model_id=r.model_id,
                                            outputs=tuple(r.outputs),
                                            reliability=float(r.reliability))
                        for r in msg.relations if r.kind == Relation.KIND_RECOGNITION)
    actions = tuple(ActionRelation(routine=r.routine, goal=r.goal,
                                   reliability=float(r.reliability))
                    for r in msg.relations if r.kind == Relation.KIND_ACTION)
    return LearningObjectSet(
        revision=int(msg.revision), input_features=tuple(msg.input_features),
        candidate_features=tuple(msg.candidate_features), outputs=tuple(msg.outputs),
        model=model_from_msg(msg.model), relations=recognition,
        last_candidate_id=msg.last_candidate_id,
        routines=tuple(routine_from_msg(r) for r in msg.routines), action_relations=actions)


def need_to_msg(need: Need | None) -> LearningNeed:
    if need is None:
        return LearningNeed(component=LearningNeed.COMPONENT_NONE, kind='sufficient')
    return LearningNeed(component=need.component, kind=need.kind, description=need.description,
                        score=float(need.score), threshold=float(need.threshold))


def protocol_to_msg(p: Protocol) -> VerificationProtocol:
    return VerificationProtocol(repeats=p.repeats, holdout_fraction=p.holdout_fraction,
                                min_improvement=p.min_improvement,
                                min_win_fraction=p.min_win_fraction, confidence=p.confidence,
                                use_fresh_holdout=p.use_fresh_holdout)


def verdict_to_msg(v: Verdict, candidate_id: str, plan_id: str,
                   evidence_ids: list[str]) -> VerificationResult:
    return VerificationResult(
        candidate_id=candidate_id, plan_id=plan_id, accepted=v.accepted,
        baseline_scores=list(v.baseline_scores), candidate_scores=list(v.candidate_scores),
        mean_improvement=v.mean_improvement, lower_bound=v.lower_bound,
        win_fraction=v.win_fraction, holdout_baseline=v.holdout_baseline,
        holdout_candidate=v.holdout_candidate, reason=v.reason, evidence_ids=evidence_ids)
