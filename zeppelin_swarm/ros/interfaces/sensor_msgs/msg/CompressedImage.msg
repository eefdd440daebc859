# ROS 2 Jazzy sensor_msgs/msg/CompressedImage (nested in visualization_msgs/Marker).
std_msgs/Header header
string format
uint8[] data
