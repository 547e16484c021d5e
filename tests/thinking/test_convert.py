"""The thinking core's records and constants against the interfaces (tli_msgs)."""

import math

from tli_common.routines import open_loop
from tli_msgs.msg import (CandidateUpdate, EvidenceRequest, LearningNeed, LearningPlan,
                          ThinkingState, VerificationResult)
from tli_thinking import convert, loop, port, vocabulary
from tli_thinking.reasoning import Need


def test_core_constants_mirror_the_interfaces():
    assert port.OP_ADD_INPUT_FEATURES == CandidateUpdate.OP_ADD_INPUT_FEATURES
    assert port.OP_ADD_OUTPUTS == CandidateUpdate.OP_ADD_OUTPUTS
    assert port.OP_REPLACE_MODEL == CandidateUpdate.OP_REPLACE_MODEL
    assert port.OP_REPLACE_ROUTINE == CandidateUpdate.OP_REPLACE_ROUTINE
    assert (port.WORLD, port.MEMORY, port.EXECUTION) == (
        EvidenceRequest.SOURCE_WORLD, EvidenceRequest.SOURCE_MEMORY,
        EvidenceRequest.SOURCE_EXECUTION)
    assert (port.TRAIN, port.HOLDOUT) == (EvidenceRequest.PURPOSE_TRAIN,
                                          EvidenceRequest.PURPOSE_HOLDOUT)
    assert set(port.HISTORY_SOURCES + port.CONTROL_SOURCES) == {
        EvidenceRequest.SOURCE_UNKNOWN_CLUSTERS, EvidenceRequest.SOURCE_PARTIAL_MATCHES,
        EvidenceRequest.SOURCE_PAST_TASKS, EvidenceRequest.SOURCE_SUCCESSFUL_EXECUTIONS,
        EvidenceRequest.SOURCE_FAILED_EXECUTIONS, EvidenceRequest.SOURCE_RANDOM_NOISE}
    assert port.DIRECT == ''
    assert port.RELATIONS == (
        LearningPlan.SCOPE_SHARED_INPUTS,
        LearningPlan.SCOPE_SHARED_OUTPUTS, LearningPlan.SCOPE_SHARED_GOAL,
        LearningPlan.SCOPE_SHARED_ACTIONS)
    assert (vocabulary.IDLE, vocabulary.EVALUATE, vocabulary.UPDATE) == (
        ThinkingState.PHASE_IDLE, ThinkingState.PHASE_EVALUATE, ThinkingState.PHASE_UPDATE)
    assert loop.COMPONENT_MODEL == LearningNeed.COMPONENT_MODEL
    assert vocabulary.COMPONENT_NAMES == {
        LearningNeed.COMPONENT_INPUTS: 'inputs', LearningNeed.COMPONENT_OUTPUTS: 'outputs',
        LearningNeed.COMPONENT_MODEL: 'model', LearningNeed.COMPONENT_ACTIONS: 'actions'}


def _plan(plan_id, kind, component, source='colour', scope=''):
    record = port.PlanRecord(plan_id=plan_id, problem_id='p1', strategy='proposed',
                             need=Need(component, kind, 'why', 0.5, 0.9), target=component,
                             evidence_source=source, scope=scope, selection='draw',
                             requests=(port.Request(port.WORLD, 3, port.HOLDOUT, 'x', True),))
    return convert.plan_to_msg(record)


def test_plan_and_verdict_messages_carry_what_the_core_decided():
    msg = _plan('a', 'insufficient_accuracy', 1, scope=port.SHARED_INPUTS)
    assert (msg.problem_id, msg.evidence_source, msg.scope) == ('p1', 'colour', 'shared_inputs')
    assert msg.evidence[0].purpose == EvidenceRequest.PURPOSE_HOLDOUT and msg.evidence[0].labelled
    assert convert.plan_context(msg) == 'inputs/insufficient_accuracy'
    verdict = port.Verdict(False, 'too few', inconclusive=True,
                           criteria=(port.Criterion('instances', 3, 6, False),))
    v = convert.verification_to_msg(port.VerdictRecord('c', 'a', verdict, ('e1',)))
    assert isinstance(v, VerificationResult) and v.inconclusive and not v.accepted
    assert v.criteria == ['instances'] and v.criterion_passed == [False]
    assert math.isnan(v.lower_bound)


def test_past_updates_join_verdicts_candidates_and_plans():
    plans = [_plan('a', 'insufficient_accuracy', 1), _plan('b', 'unexplained_observations', 2),
             _plan('c', 'inefficient_routine', 4)]
    routine = open_loop('short', ['x', 'y'], 'reconstructed', 'goal-1')
    candidates = [
        convert.candidate_to_msg(port.CandidateRecord('a-add', 'a', port.OP_ADD_INPUT_FEATURES,
                                                      features=('colour',))),
        convert.candidate_to_msg(port.CandidateRecord('b-g', 'b', port.OP_ADD_OUTPUTS,
                                                      outputs=('category_4',),
                                                      episode_ids=('e1', 'e2'))),
        convert.candidate_to_msg(port.CandidateRecord('c-r', 'c', port.OP_REPLACE_ROUTINE,
                                                      routine=routine)),
        convert.candidate_to_msg(port.CandidateRecord('b-bad', 'b', port.OP_ADD_OUTPUTS,
                                                      episode_ids=('e9',)))]
    verdicts = [VerificationResult(candidate_id=c, plan_id=p, accepted=ok)
                for c, p, ok in (('a-add', 'a', True), ('b-g', 'b', True), ('c-r', 'c', True),
                                 ('b-bad', 'b', False))]
    past = convert.past_updates_from(plans, candidates, verdicts)
    assert [(u.candidate_id, u.context) for u in past] == [
        ('a-add', 'inputs/insufficient_accuracy'), ('b-g', 'outputs/unexplained_observations'),
        ('c-r', 'actions/inefficient_routine')]
    assert past[0].features == ('colour',) and past[1].episode_ids == ('e1', 'e2')
    assert past[2].routine.acting_actions == ('x', 'y') and past[2].goal == 'goal-1'
