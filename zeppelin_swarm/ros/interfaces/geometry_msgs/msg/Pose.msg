# ROS 2 Jazzy geometry_msgs/msg/Pose.
Point position
Quaternion orientation
