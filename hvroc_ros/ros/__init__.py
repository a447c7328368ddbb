"""rclpy plumbing shared by every node."""
