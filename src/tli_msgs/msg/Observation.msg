# Every candidate feature perception computed for one episode (one presented scene).

std_msgs/Header header  # stamp of the sensor data the features come from; frame of the camera
string episode_id       # episode the sensor data belongs to (see Episode.msg)
Feature[] features      # all candidate features, active or not; names are unique
