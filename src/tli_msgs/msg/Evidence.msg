# E_t: a batch of evidence collected for a plan.

std_msgs/Header header
string evidence_id
string plan_id
string source             # EvidenceRequest.SOURCE_*
uint8 purpose             # EvidenceRequest.PURPOSE_*
string[] episode_ids      # the episodes (observations with feedback) this evidence consists of
float64 cost              # cost of collecting it [episodes; recalled records cost 0.1 each]
