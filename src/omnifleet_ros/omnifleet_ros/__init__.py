"""ROS 2 plumbing of omnifleet: thin rclpy nodes over the pure omnifleet_core, plus the command line."""
