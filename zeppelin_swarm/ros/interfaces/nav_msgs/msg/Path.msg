# ROS 2 Jazzy nav_msgs/msg/Path.
std_msgs/Header header
geometry_msgs/PoseStamped[] poses
