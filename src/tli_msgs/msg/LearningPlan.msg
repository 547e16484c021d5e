# P_t: what thinking wants learned, which evidence to collect and how to verify the result.

std_msgs/Header header
string plan_id
string strategy                   # thinking strategy that produced the plan
LearningNeed need                 # the identified need I_t
uint8 target                      # LearningNeed.COMPONENT_* the plan will update
string[] candidate_features       # candidate inputs to check, in the order they will be tried
float64[] candidate_scores        # screening score of each candidate (same length)
EvidenceRequest[] evidence        # evidence to collect
VerificationProtocol verification # how to verify a candidate update
