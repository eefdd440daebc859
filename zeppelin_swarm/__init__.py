"""zeppelin_swarm: multi-UAV formation flight on ROS 2 Jazzy (rclpy or bare Cyclone DDS)."""
__version__ = '0.1.0'
