# Announces that a new scene was set up and its sensor data will carry this stamp.

std_msgs/Header header  # stamp shared by every sensor message of this episode
string episode_id       # identifier, unique within a world session
bool labelled           # true when a LabelFeedback will follow for this episode
