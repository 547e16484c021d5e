# External feedback on an episode: the category a teacher or the task outcome assigns to it.

std_msgs/Header header
string episode_id       # episode the feedback refers to
string label            # category name given by the feedback source
