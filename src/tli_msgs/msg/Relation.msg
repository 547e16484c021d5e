# One entry of R_t: a recognition relation (X, M) -> Y or an action relation A -> G.

uint8 KIND_RECOGNITION=0
uint8 KIND_ACTION=1

uint8 kind
string[] inputs         # KIND_RECOGNITION: input features
string model_id         # KIND_RECOGNITION: model realising the relation
string[] outputs        # KIND_RECOGNITION: output categories
string routine          # KIND_ACTION: routine name
string goal             # KIND_ACTION: goal reached by the routine
float64 reliability     # verified accuracy or success rate [0..1]
