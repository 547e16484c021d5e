# P_t: what thinking wants learned, which evidence to collect and how to verify the result.

# Scopes of the selected evidence: direct (the empty string; no constant, as an empty string
# constant does not survive some bag readers' definition parsers), or widened to related history
# by one relation.
string SCOPE_SHARED_INPUTS="shared_inputs"     # observations near the situation's in X_t
string SCOPE_SHARED_OUTPUTS="shared_outputs"   # observations with the situation's labels
string SCOPE_SHARED_GOAL="shared_goal"         # executions for the same goal
string SCOPE_SHARED_ACTIONS="shared_actions"   # executions containing the same acting actions

std_msgs/Header header
string plan_id
string problem_id                 # the learning problem (one instance of a need) the plan serves:
                                  # every plan for the same open need shares it
string strategy                   # thinking strategy that produced the plan
LearningNeed need                 # the identified need I_t
uint8 target                      # LearningNeed.COMPONENT_* the plan will update
string[] candidate_features       # candidate inputs to check, in the order they will be tried
float64[] candidate_scores        # screening score of each candidate (same length)
string evidence_source            # the evidence source thinking selected for this plan: a feature
                                  # perception offers, a kind of history memory holds
                                  # (EvidenceRequest.SOURCE_*) or a control; '' for the plan of a
                                  # need without sources to choose from (e.g. no evidence yet)
string scope                      # '' (direct) or the relation that widens the source to
                                  # related history in memory (SCOPE_*)
string selection                  # how the source and scope were chosen (policy, belief, screening)
EvidenceRequest[] evidence        # evidence to collect
VerificationProtocol verification # how to verify a candidate update
