# The thinking node's state: where it is in the loop and what its strategy has learned (Phi_t).

uint8 PHASE_IDLE=0
uint8 PHASE_EVALUATE=1
uint8 PHASE_IDENTIFY_NEED=2
uint8 PHASE_PLAN_EVIDENCE=3
uint8 PHASE_COLLECT=4
uint8 PHASE_LEARN=5
uint8 PHASE_VERIFY=6
uint8 PHASE_UPDATE=7

std_msgs/Header header
uint8 phase                   # one of PHASE_*
string strategy               # the active thinking strategy
string active_plan_id
LearningNeed need             # the most recent need (COMPONENT_NONE when objects are sufficient)
float64 evaluated_score       # last evaluated quality of the current objects [0..1]
uint32 cycles                 # adaptation cycles run
uint32 accepted_updates
uint32 rejected_updates
float64 evidence_cost         # total evidence cost spent
string[] pending_candidates   # candidates not yet verified
string[] rejected_candidates  # rejected candidates kept for further evidence
uint32[] rejected_at_evidence # labelled-evidence count at each rejection (same length)
string[] preference_keys      # Phi_t: learned preferences (e.g. per candidate), keys
float64[] preference_values   # Phi_t: learned preferences, values (same length)
