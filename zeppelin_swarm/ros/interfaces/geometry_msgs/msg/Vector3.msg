# ROS 2 Jazzy geometry_msgs/msg/Vector3.
float64 x
float64 y
float64 z
