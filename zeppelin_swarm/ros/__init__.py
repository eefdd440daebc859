"""Node API with two backends (rclpy, bare Cyclone DDS with ROS 2 wire conventions)."""
