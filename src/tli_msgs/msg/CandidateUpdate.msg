# Delta O_t: a candidate change of the learning objects, produced by learning, not yet verified.

uint8 OP_ADD_INPUT_FEATURES=0
uint8 OP_REMOVE_INPUT_FEATURES=1
uint8 OP_ADD_OUTPUTS=2
uint8 OP_REPLACE_MODEL=3
uint8 OP_REPLACE_ROUTINE=4

std_msgs/Header header
string candidate_id
string plan_id
uint8 operation           # one of OP_*
string[] features         # features added or removed (OP_*_INPUT_FEATURES)
string[] outputs          # categories added (OP_ADD_OUTPUTS)
string[] episode_ids      # OP_ADD_OUTPUTS: the episodes the new category is formed from
ModelInfo model           # the model trained for the candidate objects
ActionRoutine routine     # OP_REPLACE_ROUTINE: the candidate routine
string[] findings         # what learning found in the evidence (e.g. constant loop counts)
string[] evidence_ids     # evidence the candidate was learned from
