"""Launch controller_node and sim_node with a params file (default: the installed
config/fish.yaml, the Fig. 6 case), in a namespace and on simulated time if asked, and
robot_state_publisher with the installed urdf/fish.urdf, so RViz or Foxglove shows the fish:

    ros2 launch fish_sim fish.launch.py namespace:=/fish2 use_sim_time:=true params_file:=my.yaml
    ros2 launch fish_sim fish.launch.py robot_state_publisher:=false    # the two nodes only

A params file for a namespace needs wildcard keys (`/**/sim_node:`), as config/fish.yaml has.
robot_state_publisher (a package of its own: exec_depend in package.xml) publishes
`robot_description` and turns sim_node's `joint_states` into TF, in the same namespace and on
the same clock; msg_docs/urdf.md says how to view it.
"""
from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

NODES = ('controller_node', 'sim_node')


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory('fish_sim')
    config = os.path.join(share, 'config', 'fish.yaml')
    with open(os.path.join(share, 'urdf', 'fish.urdf'), encoding='utf-8') as urdf:
        robot_description = urdf.read()
    arguments = [
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of every node (e.g. /fish2); empty: root'),
        DeclareLaunchArgument('use_sim_time', default_value='false', choices=['true', 'false'],
                              description='every node follows /clock instead of the system clock'),
        DeclareLaunchArgument('params_file', default_value=config,
                              description='parameters of both nodes (wildcard keys /**/NODE)'),
        DeclareLaunchArgument('robot_state_publisher', default_value='true',
                              choices=['true', 'false'],
                              description='start robot_state_publisher with urdf/fish.urdf '
                                          '(robot_description, TF from joint_states)'),
    ]
    namespace = LaunchConfiguration('namespace')
    use_sim_time = {'use_sim_time': LaunchConfiguration('use_sim_time')}
    # use_sim_time after the file: the launch argument wins over a value in the file.
    parameters = [LaunchConfiguration('params_file'), use_sim_time]
    nodes = [Node(package='fish_sim', executable=name, name=name, namespace=namespace,
                  parameters=parameters, output='screen') for name in NODES]
    state_publisher = Node(
        package='robot_state_publisher', executable='robot_state_publisher',
        name='robot_state_publisher', namespace=namespace,
        parameters=[{'robot_description': robot_description, **use_sim_time}], output='screen',
        condition=IfCondition(LaunchConfiguration('robot_state_publisher')))
    return LaunchDescription([*arguments, *nodes, state_publisher])
