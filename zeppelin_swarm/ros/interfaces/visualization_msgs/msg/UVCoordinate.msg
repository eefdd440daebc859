# ROS 2 Jazzy visualization_msgs/msg/UVCoordinate.
float64 u
float64 v
