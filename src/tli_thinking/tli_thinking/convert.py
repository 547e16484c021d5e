"""Message <-> core conversion for the thinking node (the one place that touches both)."""

from __future__ import annotations

from tli_msgs.msg import (LearningNeed, LearningObjects, ModelInfo, Relation,
                          VerificationProtocol, VerificationResult)

from tli_common.conversions import routine_from_msg, routine_to_msg
from tli_thinking.objects import (ActionRelation, LearningObjectSet, ModelRecord,
                                  RecognitionRelation)
from tli_thinking import reasoning
from tli_thinking.reasoning import Need, Verdict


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


def protocol_to_msg(p: reasoning.VerificationProtocol) -> VerificationProtocol:
    return VerificationProtocol(repeats=p.repeats, holdout_fraction=p.holdout_fraction,
                                min_improvement=p.min_improvement,
                                min_win_fraction=p.min_win_fraction, confidence=p.confidence,
                                use_fresh_holdout=p.use_fresh_holdout,
                                holdout_confidence=p.holdout_confidence,
                                holdout_extensions=p.holdout_extensions)


def verdict_to_msg(v: Verdict, candidate_id: str, plan_id: str,
                   evidence_ids: list[str]) -> VerificationResult:
    return VerificationResult(
        candidate_id=candidate_id, plan_id=plan_id, accepted=v.accepted,
        baseline_scores=list(v.baseline_scores), candidate_scores=list(v.candidate_scores),
        mean_improvement=v.mean_improvement, lower_bound=v.lower_bound,
        win_fraction=v.win_fraction, holdout_baseline=v.holdout_baseline,
        holdout_candidate=v.holdout_candidate, reason=v.reason, evidence_ids=evidence_ids)


# --- the core's records and requests (tli_thinking.port) <-> messages ----------------------------

def request_to_msg(r):
    from tli_msgs.msg import EvidenceRequest

    return EvidenceRequest(source=r.source, count=int(r.count), purpose=int(r.purpose),
                           description=r.description, labelled=bool(r.labelled),
                           episode_ids=list(r.episode_ids))


def plan_to_msg(record):
    from tli_msgs.msg import LearningPlan

    msg = LearningPlan(plan_id=record.plan_id, problem_id=record.problem_id,
                       strategy=record.strategy, need=need_to_msg(record.need),
                       target=int(record.target), evidence_source=record.evidence_source,
                       scope=record.scope, selection=record.selection,
                       candidate_features=list(record.candidate_features),
                       candidate_scores=[float(s) for s in record.candidate_scores],
                       evidence=[request_to_msg(r) for r in record.requests])
    if record.protocol is not None:
        msg.verification = protocol_to_msg(record.protocol)
    return msg


def evidence_to_msg(record):
    from tli_msgs.msg import Evidence

    return Evidence(evidence_id=record.evidence_id, plan_id=record.plan_id,
                    source=record.source, evidence_source=record.evidence_source,
                    scope=record.scope, records=int(record.records),
                    related_ids=list(record.related_ids), purpose=int(record.purpose),
                    episode_ids=list(record.episode_ids), revisit_of=list(record.revisit_of),
                    cost=float(record.cost))


def candidate_to_msg(record):
    from tli_msgs.msg import CandidateUpdate

    msg = CandidateUpdate(candidate_id=record.candidate_id, plan_id=record.plan_id,
                          operation=int(record.operation), outputs=list(record.outputs),
                          features=list(record.features), episode_ids=list(record.episode_ids),
                          evidence_ids=list(record.evidence_ids), findings=list(record.findings))
    if record.routine is not None:
        msg.routine = routine_to_msg(record.routine)
    return msg


def verification_to_msg(record) -> VerificationResult:
    v = record.verdict
    return VerificationResult(
        candidate_id=record.candidate_id, plan_id=record.plan_id, accepted=bool(v.accepted),
        inconclusive=bool(v.inconclusive), baseline_scores=list(v.baseline_scores),
        candidate_scores=list(v.candidate_scores), mean_improvement=float(v.mean_improvement),
        lower_bound=float(v.lower_bound), win_fraction=float(v.win_fraction),
        holdout_baseline=float(v.holdout_baseline),
        holdout_candidate=float(v.holdout_candidate), reason=v.reason,
        evidence_ids=list(record.evidence_ids), criteria=[c.name for c in v.criteria],
        criterion_values=[float(c.value) for c in v.criteria],
        criterion_thresholds=[float(c.threshold) for c in v.criteria],
        criterion_passed=[bool(c.passed) for c in v.criteria])


def open_set_to_msg(record):
    from tli_msgs.msg import OpenSetCheck

    a = record.answer
    return OpenSetCheck(model_id=a.model_id, outputs=list(record.outputs),
                        episode_ids=list(a.episode_ids), novelty_scores=list(a.scores),
                        explained=list(a.explained), threshold=float(a.threshold))


def learn_request(spec, default_model_type: str):
    from tli_msgs.srv import Learn

    return Learn.Request(
        plan_id=spec.plan_id, candidate_id=spec.candidate_id, operation=int(spec.operation),
        features=list(spec.features), changed_features=list(spec.changed),
        train_episode_ids=list(spec.train_ids), check_episode_ids=list(spec.check_ids),
        evidence_ids=list(spec.evidence_ids), cv_folds=int(spec.cv_folds), seed=int(spec.seed),
        publish_candidate=bool(spec.publish), predictions_only=bool(spec.predictions_only),
        model_type=spec.model_type if spec.model_type or spec.select_model_type
        else default_model_type, select_model_type=bool(spec.select_model_type),
        assigned_episode_ids=list(spec.assigned),
        assigned_labels=list(spec.assigned.values()),
        view_first_ids=[a for a, _ in spec.view_pairs],
        view_second_ids=[b for _, b in spec.view_pairs])


def learn_answer(response):
    import numpy as np

    from tli_thinking.port import LearnAnswer

    classes = tuple(response.classes)
    n = len(classes)
    confusion = (np.asarray(response.confusion, dtype=float).reshape(n, n)
                 if n and len(response.confusion) == n * n else np.zeros((n, n)))
    return LearnAnswer(model=model_from_msg(response.candidate.model),
                       check_ids=tuple(response.check_episode_ids),
                       predictions=tuple(response.check_predictions),
                       cv_accuracy=float(response.cv_accuracy), classes=classes,
                       confusion=confusion,
                       model_types=dict(zip(response.model_types_tried,
                                            response.model_type_scores)),
                       explained=tuple(bool(v) for v in response.check_explained))


def component_name(component: int) -> str:
    return {LearningNeed.COMPONENT_INPUTS: 'inputs', LearningNeed.COMPONENT_OUTPUTS: 'outputs',
            LearningNeed.COMPONENT_MODEL: 'model',
            LearningNeed.COMPONENT_ACTIONS: 'actions'}.get(component, 'relations')


def plan_context(plan) -> str:
    """The need context (component/kind) of a LearningPlan message."""
    return f'{component_name(plan.need.component)}/{plan.need.kind}'


def past_updates_from(plans, candidates, verifications):
    """The verified updates K_t holds: each accepted verification with its candidate's content
    (the last candidate record of that id) and its plan's need context."""
    from tli_thinking.port import PastUpdate

    context_of = {p.plan_id: plan_context(p) for p in plans}
    content = {}
    for c in candidates:
        previous = content.get(c.candidate_id)
        # thinking's own record of a category names its members; learning's repeats them
        if previous is None or c.episode_ids or c.features or c.routine.steps:
            content[c.candidate_id] = c
    out = []
    for v in verifications:
        if not v.accepted or v.candidate_id not in content:
            continue
        c = content[v.candidate_id]
        routine = routine_from_msg(c.routine) if c.routine.steps else None
        out.append(PastUpdate(candidate_id=v.candidate_id,
                              context=context_of.get(v.plan_id, ''),
                              features=tuple(c.features), episode_ids=tuple(c.episode_ids),
                              routine=routine, goal=routine.goal if routine else ''))
    return out
