"""Physics models as plain numpy/scipy. Nothing in this package imports rclpy."""
