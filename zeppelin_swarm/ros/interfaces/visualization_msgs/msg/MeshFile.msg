# ROS 2 Jazzy visualization_msgs/msg/MeshFile.
string filename
uint8[] data
