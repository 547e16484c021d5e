# Event: one step an ExecuteActions server executed (published for every step, recorded).

std_msgs/Header header      # stamp: sim time at the end of the step
string execution_id         # ExecuteActions goal's execution_id
string routine              # ExecuteActions goal's routine_name
uint32 index                # index of the step in the goal
string action
bool success
string outcome
uint32 attempts
float64 duration            # [s] sim time the step took
