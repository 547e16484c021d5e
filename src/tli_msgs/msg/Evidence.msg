# E_t: a batch of evidence collected for a plan.

std_msgs/Header header
string evidence_id
string plan_id
string source             # EvidenceRequest.SOURCE_* (where it came from: world, memory, ...)
string evidence_source    # the plan's selected evidence source (LearningPlan.evidence_source)
string scope              # the plan's scope (LearningPlan.SCOPE_*)
uint32 records            # records the evidence holds (observations, executions, ...)
string[] related_ids      # the records a widened scope added from related history
uint8 purpose             # EvidenceRequest.PURPOSE_*
string[] episode_ids      # the episodes (observations, with feedback when asked) of this evidence
string[] revisit_of       # other views: per episode, the episode whose object it shows again
                          # (same length as episode_ids, or empty for new episodes only)
float64 cost              # cost of collecting it [episodes; recalled records cost 0.1 each]
