# ROS 2 Jazzy rmw_dds_common/msg/Gid: a 16-byte DDS GUID.
char[16] data
