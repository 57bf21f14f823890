"""
Start fleet_sim with config/fleet_sim.yaml, optionally with one attitude_controller per vehicle.

    ros2 launch quad_attitude_sim fleet.launch.py
    ros2 launch quad_attitude_sim fleet.launch.py controllers:=true

fleet_sim steps every vehicle of its parameter file in one process; vehicle uav1's
topics are <namespace>/uav1/torque_cmd, ... With controllers:=true an
attitude_controller runs in each vehicle's namespace, so every vehicle holds its own
attitude_setpoint (level until one is published).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'quad_attitude_sim'


def vehicle_names(params_file):
    """Return the vehicle names fleet_sim takes from params_file, as fleet_sim reads them."""
    import yaml
    from quad_attitude_sim.sim.fleet import vehicle_names as names_of
    from quad_attitude_sim.sim.params import node_section
    with open(params_file) as f:
        section = node_section(yaml.safe_load(f), 'fleet_sim') or {}
    return names_of(section)


def controllers(context):
    """Return one attitude_controller per vehicle, in <namespace>/<vehicle>, if asked."""
    if LaunchConfiguration('controllers').perform(context) != 'true':
        return []
    namespace = LaunchConfiguration('namespace').perform(context).strip('/')
    params = LaunchConfiguration('controller_params_file').perform(context)
    return [
        Node(
            package=PACKAGE,
            executable='attitude_controller',
            name='attitude_controller',
            namespace='/' + '/'.join(filter(None, [namespace, vehicle])),
            parameters=[params],
            output='screen',
            emulate_tty=True,
        )
        for vehicle in vehicle_names(LaunchConfiguration('params_file').perform(context))
    ]


def generate_launch_description():
    config = FindPackageShare(PACKAGE)
    return LaunchDescription([
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='Namespace of the fleet: vehicle uav1 is then /<namespace>/uav1/...'),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([config, 'config', 'fleet_sim.yaml']),
            description='YAML file with the fleet_sim parameters (vehicles, shared values, '
                        'per-vehicle overrides)'),
        DeclareLaunchArgument(
            'controllers', default_value='false', choices=['true', 'false'],
            description='true: also one attitude_controller per vehicle of params_file'),
        DeclareLaunchArgument(
            'controller_params_file',
            default_value=PathJoinSubstitution([config, 'config', 'attitude_controller.yaml']),
            description='YAML file with the attitude_controller parameters of every vehicle'),
        Node(
            package=PACKAGE,
            executable='fleet_sim',
            name='fleet_sim',
            namespace=LaunchConfiguration('namespace'),
            parameters=[LaunchConfiguration('params_file')],
            output='screen',
            emulate_tty=True,
        ),
        OpaqueFunction(function=controllers),
    ])
