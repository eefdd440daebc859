# ROS 2 Jazzy builtin_interfaces/msg/Duration.
int32 sec
uint32 nanosec
