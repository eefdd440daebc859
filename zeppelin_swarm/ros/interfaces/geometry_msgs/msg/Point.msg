# ROS 2 Jazzy geometry_msgs/msg/Point.
float64 x
float64 y
float64 z
