# One entry of A_t: a named sequence of robot actions that serves a goal.

string name
string goal
string[] actions      # action names executed in order
bool reactive         # true when the routine observes and decides between actions
