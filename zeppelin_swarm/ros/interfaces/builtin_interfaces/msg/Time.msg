# ROS 2 Jazzy builtin_interfaces/msg/Time (field list as in ros2/rcl_interfaces).
int32 sec
uint32 nanosec
