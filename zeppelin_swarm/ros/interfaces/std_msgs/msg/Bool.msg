# std_msgs/msg/Bool of ROS 2 Jazzy (common_interfaces), shipped for the DDS backend.
bool data
