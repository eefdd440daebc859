# ROS 2 Jazzy std_msgs/msg/Header.
builtin_interfaces/Time stamp
string frame_id
