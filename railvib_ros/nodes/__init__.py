"""rclpy adapters: the only part of railvib_ros that imports ROS."""
