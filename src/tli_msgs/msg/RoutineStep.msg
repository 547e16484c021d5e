# One step of an action routine (an entry of A_t).

uint8 KIND_ACT=0        # acts on the world; run by an ExecuteActions server (e.g. a button press)
uint8 KIND_SENSE=1      # senses; run by an ExecuteActions server ('wait', 'observe')
uint8 KIND_DECIDE=2     # decides; run by thinking on the latest reading ('judge')

string action           # action name, as the ExecuteActions server knows it, or 'judge'
uint8 kind              # one of KIND_*
int32 loop              # -1: not in a loop; k >= 0: the step belongs to loop block k, which
                        # repeats until its judge step sees the task's target
uint32 loop_max         # most repetitions of the step's loop block (0 when not in a loop)
