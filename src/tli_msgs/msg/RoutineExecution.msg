# Event: one execution of a routine for a task, as thinking saw it (memory keeps the history).

string PURPOSE_TASK="task"                  # a task executed with the routine of A_t
string PURPOSE_VERIFICATION="verification"  # a repeated execution verifying a candidate routine
string PURPOSE_TRIAL="trial"                # an attempt of a search strategy

std_msgs/Header header
string execution_id
string routine              # ActionRoutine.name
string origin               # ActionRoutine.origin
uint32 revision             # LearningObjects.revision when it started
string purpose              # one of PURPOSE_*
string goal                 # the goal: target and done labels, e.g. 'target=a;done=a,b'
string target               # display label the routine selects
string[] done_labels        # display labels lit once the task is done
ExecutedStep[] steps        # every executed step, loops unrolled
bool goal_reached           # the final reading showed every done label
bool in_time                # duration <= time_limit (or no limit)
bool success                # goal_reached and in_time
float64 duration            # [s] sim time from the first step's start until the last acting step
                            # took effect (ExecuteActions effect_stamps)
float64 time_limit          # [s] of the task (0: none)
string message
