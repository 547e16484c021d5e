# One item of a learning plan's evidence: where to get it, how much, and what it is for.

string SOURCE_WORLD="world"     # new episodes requested from the world
string SOURCE_MEMORY="memory"   # records recalled from the knowledge K_t
string SOURCE_SUCCESSFUL_EXECUTIONS="successful_executions"  # executions that reached the goal
string SOURCE_FAILED_EXECUTIONS="failed_executions"          # executions that did not
string SOURCE_EXECUTION="execution"  # new executions on the world (e.g. repeated verification)
# Kinds of history memory holds, selectable as evidence sources (besides the features perception
# offers): which of them helps which kind of need is what thinking learns.
string SOURCE_UNKNOWN_CLUSTERS="unknown_clusters"      # groups of observations M_t does not explain
string SOURCE_PARTIAL_MATCHES="partial_input_matches"  # observations partly matching the situation
string SOURCE_PAST_TASKS="past_similar_tasks"          # verified updates of past problems of the kind
string SOURCE_RANDOM_NOISE="random_noise"              # a control: random material

uint8 PURPOSE_TRAIN=0           # learning material D_t
uint8 PURPOSE_HOLDOUT=1         # held out for verification only

string source           # one of SOURCE_* (other sources may be added by later strategies)
uint32 count            # number of episodes / records wanted
uint8 purpose           # one of PURPOSE_*
string description      # why this evidence is wanted
string[] episode_ids     # SOURCE_WORLD: present the objects of these episodes again (other views);
                         # empty: new episodes
bool labelled           # SOURCE_WORLD: ask the teacher for labels
