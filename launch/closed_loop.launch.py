"""
Close the loop: attitude_sim and attitude_controller, in real time or in lockstep.

    ros2 launch quad_attitude_sim closed_loop.launch.py
    ros2 launch quad_attitude_sim closed_loop.launch.py lockstep:=true namespace:=uav1

In real time (the default) attitude_sim steps on its timer and attitude_controller
answers every imu with one torque_cmd. With lockstep:=true attitude_sim runs with
lockstep and lockstep_handshake: it offers each state on imu and steps on the
torque_cmd that answers it, so the two alternate with no timer and every run is the
same bit for bit. Both nodes run in one namespace, where their relative topics meet.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'quad_attitude_sim'


def generate_launch_description():
    config = FindPackageShare(PACKAGE)
    namespace = LaunchConfiguration('namespace')
    lockstep = ParameterValue(LaunchConfiguration('lockstep'), value_type=bool)
    return LaunchDescription([
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='Namespace of the vehicle, e.g. uav1: topics become /uav1/...'),
        DeclareLaunchArgument(
            'lockstep', default_value='false', choices=['true', 'false'],
            description='true: lockstep with the handshake (deterministic, as fast as the '
                        'pair can alternate); false: real time on the simulator timer'),
        DeclareLaunchArgument(
            'sim_params_file',
            default_value=PathJoinSubstitution([config, 'config', 'params.yaml']),
            description='YAML file with the attitude_sim parameters'),
        DeclareLaunchArgument(
            'controller_params_file',
            default_value=PathJoinSubstitution([config, 'config', 'attitude_controller.yaml']),
            description='YAML file with the attitude_controller parameters (gains, limits)'),
        DeclareLaunchArgument(
            'rviz', default_value='false', choices=['true', 'false'],
            description='Also start RViz with config/attitude_sim.rviz (pose, TF, imu)'),
        Node(
            package=PACKAGE,
            executable='attitude_sim',
            name='attitude_sim',
            namespace=namespace,
            # The handshake is what lets a lockstep loop start by itself.
            parameters=[LaunchConfiguration('sim_params_file'),
                        {'lockstep': lockstep, 'lockstep_handshake': lockstep}],
            output='screen',
            emulate_tty=True,
        ),
        Node(
            package=PACKAGE,
            executable='attitude_controller',
            name='attitude_controller',
            namespace=namespace,
            parameters=[LaunchConfiguration('controller_params_file')],
            output='screen',
            emulate_tty=True,
        ),
        Node(
            package='rviz2',
            executable='rviz2',
            name='rviz2',
            # The config names /pose and /imu; in a namespace they are that vehicle's.
            namespace=namespace,
            remappings=[('/pose', 'pose'), ('/imu', 'imu')],
            arguments=['-d', PathJoinSubstitution([config, 'config', 'attitude_sim.rviz'])],
            condition=IfCondition(LaunchConfiguration('rviz')),
            output='screen',
        ),
    ])
