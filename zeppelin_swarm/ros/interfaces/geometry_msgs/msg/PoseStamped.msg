# ROS 2 Jazzy geometry_msgs/msg/PoseStamped.
std_msgs/Header header
Pose pose
