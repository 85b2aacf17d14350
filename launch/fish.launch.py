"""Launch controller_node and sim_node with a params file (default: the installed
config/fish.yaml, the Fig. 6 case), in a namespace and on simulated time if asked:

    ros2 launch fish_sim fish.launch.py namespace:=/fish2 use_sim_time:=true params_file:=my.yaml

A params file for a namespace needs wildcard keys (`/**/sim_node:`), as config/fish.yaml has.
"""
from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

NODES = ('controller_node', 'sim_node')


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory('fish_sim'), 'config', 'fish.yaml')
    arguments = [
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of both nodes (e.g. /fish2); empty: root'),
        DeclareLaunchArgument('use_sim_time', default_value='false', choices=['true', 'false'],
                              description='both nodes follow /clock instead of the system clock'),
        DeclareLaunchArgument('params_file', default_value=config,
                              description='parameters of both nodes (wildcard keys /**/NODE)'),
    ]
    # use_sim_time after the file: the launch argument wins over a value in the file.
    parameters = [LaunchConfiguration('params_file'),
                  {'use_sim_time': LaunchConfiguration('use_sim_time')}]
    nodes = [Node(package='fish_sim', executable=name, name=name,
                  namespace=LaunchConfiguration('namespace'), parameters=parameters,
                  output='screen') for name in NODES]
    return LaunchDescription([*arguments, *nodes])
