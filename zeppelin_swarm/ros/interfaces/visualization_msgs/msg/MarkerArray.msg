# ROS 2 Jazzy visualization_msgs/msg/MarkerArray.
Marker[] markers
