"""The ROS 2 nodes and their helpers: thin rclpy shells over sim/ and control/."""
