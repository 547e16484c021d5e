# What the active model M_t makes of one observation: published for every observation perception
# makes (tli_learning/recognition_node), so that another robot's stack can follow what this one
# recognises without calling the Recognize service itself.

std_msgs/Header header        # the observation's header (its stamp and frame)
string episode_id
string label                  # the known class M_t gives it (closed set: always one of Y_t)
float64 confidence            # that class's probability [0..1]
bool explained                # false: unknown, outside what the known classes explain
float64 novelty_score         # the open-set score (higher: more novel)
float64 novelty_threshold     # scores above it are unexplained
string model_id               # the model that answered
uint32 revision               # the O_t revision whose model it is
