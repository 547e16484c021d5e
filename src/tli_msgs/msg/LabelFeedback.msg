# Feedback on an episode: the category a teacher, the task outcome or the thinking module assigns.

string SOURCE_TEACHER="teacher"     # an external teacher (the world's feedback)
string SOURCE_THINKING="thinking"   # thinking, for the members of a verified new category

std_msgs/Header header
string episode_id       # episode the feedback refers to
string label            # category name given by the feedback source
string source           # one of SOURCE_* (empty: teacher)
