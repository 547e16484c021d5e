# O_t = {X_t, Y_t, M_t, A_t, R_t}, owned by the thinking node and published latched.

std_msgs/Header header
uint32 revision               # increases with every accepted update
string[] input_features       # X_t: active input features
string[] candidate_features   # features offered by perception but not active
string[] outputs              # Y_t: known output categories
ModelInfo model               # M_t: the model in use (empty model_id before the first one)
ActionRoutine[] routines      # A_t
Relation[] relations          # R_t
string last_candidate_id      # the verified candidate that produced this revision
