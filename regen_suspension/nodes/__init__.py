"""Thin rclpy adapters over the physics and control modules: one node class per file."""
