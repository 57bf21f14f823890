"""The rclpy nodes: thin shells over the core."""
