# One entry of A_t: a routine of robot actions that serves a goal.

string ORIGIN_INITIAL="initial"              # given with the robot (A_0)
string ORIGIN_RECONSTRUCTED="reconstructed"  # inferred from the execution history, verified
string ORIGIN_SEARCHED="searched"            # found by a search strategy (random / trial and error)

string name
string goal           # the goal it serves (see RoutineExecution.goal)
RoutineStep[] steps   # loop blocks are written once
bool reactive         # true when the routine observes and decides between actions
string origin         # one of ORIGIN_*
