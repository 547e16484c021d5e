# The outcome of IdentifyNeed: which learning object looks insufficient, and why.

# Learning object components (O_t = {X, Y, M, A, R}).
uint8 COMPONENT_NONE=0
uint8 COMPONENT_INPUTS=1      # X_t: input features
uint8 COMPONENT_OUTPUTS=2     # Y_t: output categories
uint8 COMPONENT_MODEL=3       # M_t: learning model
uint8 COMPONENT_ACTIONS=4     # A_t: action routines
uint8 COMPONENT_RELATIONS=5   # R_t: relations among the others

uint8 component         # one of COMPONENT_*
string kind             # short machine-readable reason, e.g. 'insufficient_accuracy'
string description      # human-readable explanation
float64 score           # the evaluated quality that triggered the need (e.g. accuracy) [0..1]
float64 threshold       # the level the score was compared against [0..1]
