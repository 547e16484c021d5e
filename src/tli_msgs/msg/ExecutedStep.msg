# One executed step of a routine execution, with what came of it.

string action
uint8 kind                  # RoutineStep.KIND_*
int32 loop                  # RoutineStep.loop of the step
uint32 iteration            # repetition of its loop block (0 outside loops)
bool success                # the step itself worked (a press registered, a reading was made)
string outcome              # KIND_SENSE 'observe': the lit display labels, comma separated
                            # (sorted); KIND_DECIDE: 'continue' | 'exit' | 'pass' | 'fail';
                            # otherwise a short description
uint32 attempts             # KIND_ACT: tries the step needed (a missed press is tried again)
builtin_interfaces/Time stamp   # sim time at the end of the step
