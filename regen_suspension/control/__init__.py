"""Damping laws and the corner state machine (pure Python/numpy, no rclpy)."""
