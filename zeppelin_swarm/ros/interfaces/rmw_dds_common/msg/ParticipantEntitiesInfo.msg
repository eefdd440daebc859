# ROS 2 Jazzy rmw_dds_common/msg/ParticipantEntitiesInfo, published on ros_discovery_info.
Gid gid
NodeEntitiesInfo[] node_entities_info_seq
