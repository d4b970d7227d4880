"""Bring up the regen_suspension vehicle on a ROS 2 install with launch_ros.

Generated from regen_suspension/bringup.py NODE_TABLE (regen-suspension up uses the same
table; test/unit/test_bringup.py checks this file). Arguments: params_file (ros__parameters
YAML, default the installed config/nodes.yaml), bag (true starts the bag logger).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = "regen_suspension"


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory(PACKAGE), "config", "nodes.yaml")
    params = LaunchConfiguration("params_file")
    return LaunchDescription(
        [
            DeclareLaunchArgument("params_file", default_value=default_params),
            DeclareLaunchArgument("bag", default_value="false"),
            Node(
                package=PACKAGE,
                executable="corner_controller",
                name="corner_controller",
                namespace="fl",
                parameters=[params],
                output="screen",
            ),
            Node(
                package=PACKAGE,
                executable="corner_controller",
                name="corner_controller",
                namespace="fr",
                parameters=[params],
                output="screen",
            ),
            Node(
                package=PACKAGE,
                executable="corner_controller",
                name="corner_controller",
                namespace="rl",
                parameters=[params],
                output="screen",
            ),
            Node(
                package=PACKAGE,
                executable="corner_controller",
                name="corner_controller",
                namespace="rr",
                parameters=[params],
                output="screen",
            ),
            Node(
                package=PACKAGE,
                executable="axle_ecu",
                name="axle_ecu",
                namespace="front",
                parameters=[params],
                output="screen",
            ),
            Node(
                package=PACKAGE,
                executable="axle_ecu",
                name="axle_ecu",
                namespace="rear",
                parameters=[params],
                output="screen",
            ),
            Node(
                package=PACKAGE,
                executable="road_vehicle",
                name="road_vehicle",
                namespace="",
                parameters=[params],
                output="screen",
            ),
            Node(
                package=PACKAGE,
                executable="bag_logger",
                name="bag_logger",
                namespace="",
                parameters=[params],
                output="screen",
                condition=IfCondition(LaunchConfiguration("bag")),
            ),
        ]
    )
