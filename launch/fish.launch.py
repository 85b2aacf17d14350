"""Launch controller_node and sim_node with the installed config/fish.yaml (the Fig. 6 case)."""
from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory('fish_sim'), 'config', 'fish.yaml')
    return LaunchDescription([
        Node(package='fish_sim', executable='controller_node', name='controller_node',
             parameters=[config], output='screen'),
        Node(package='fish_sim', executable='sim_node', name='sim_node',
             parameters=[config], output='screen'),
    ])
