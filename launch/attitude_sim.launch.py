"""
Start attitude_sim with config/params.yaml, and RViz with config/attitude_sim.rviz on request.

    ros2 launch quad_attitude_sim attitude_sim.launch.py namespace:=uav1
    ros2 launch quad_attitude_sim attitude_sim.launch.py rviz:=true
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='Namespace of the vehicle, e.g. uav1: topics become /uav1/...'),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution(
                [FindPackageShare('quad_attitude_sim'), 'config', 'params.yaml']),
            description='YAML file with the attitude_sim parameters'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false',
            description='Use /clock for the node clock (true when another simulator owns it)'),
        DeclareLaunchArgument(
            'rviz', default_value='false',
            description='Also start RViz with config/attitude_sim.rviz (pose, TF, imu)'),
        Node(
            package='quad_attitude_sim',
            executable='attitude_sim',
            name='attitude_sim',
            namespace=LaunchConfiguration('namespace'),
            parameters=[
                LaunchConfiguration('params_file'),
                {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                                value_type=bool)},
            ],
            output='screen',
            emulate_tty=True,
        ),
        Node(
            package='rviz2',
            executable='rviz2',
            name='rviz2',
            # The config names /pose and /imu; in a namespace they are that vehicle's.
            namespace=LaunchConfiguration('namespace'),
            remappings=[('/pose', 'pose'), ('/imu', 'imu')],
            arguments=['-d', PathJoinSubstitution(
                [FindPackageShare('quad_attitude_sim'), 'config', 'attitude_sim.rviz'])],
            condition=IfCondition(LaunchConfiguration('rviz')),
            output='screen',
        ),
    ])
