# Open-set evaluation: which observations the current outputs Y_t explain, and how novel each is.

std_msgs/Header header
string model_id             # the model (and its novelty detector) that judged
string[] outputs            # Y_t at the time of the check
string[] episode_ids
float64[] novelty_scores    # one per episode
bool[] explained            # one per episode: novelty score <= threshold
float64 threshold
