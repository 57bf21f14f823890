"""
The demo scenario with ros2 launch: attitude_sim driven by scenario, optionally recorded.

    ros2 launch quad_attitude_sim demo.launch.py
    ros2 launch quad_attitude_sim demo.launch.py closed_loop:=true record:=true

Open loop (the default), as `make demo` runs it: attitude_sim from omega0 = [0, 0, 0.5]
rad/s, scenario with config/scenario.yaml (the phase-shifted sinusoid on torque_cmd,
10 s). closed_loop:=true: attitude_sim from rest, attitude_controller, and scenario
with config/scenario_closed_loop.yaml (30 degree attitude steps, 5 s). record:=true
also records the demo's topics into bag (MCAP). When scenario ends, so does the launch.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.conditions import IfCondition, UnlessCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import IfElseSubstitution, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'quad_attitude_sim'
# The time series' initial rates, rad/s (the demo's omega0).
TIMESERIES_OMEGA0 = [0.0, 0.0, 0.5]
# Both modes' topics; record waits for those no node of the chosen mode publishes.
TOPICS = ['angular_velocity', 'kinetic_energy', 'applied_torque', 'angular_acceleration',
          'torque_cmd', 'disturbance', 'attitude_setpoint', 'imu', 'pose']


def generate_launch_description():
    config = FindPackageShare(PACKAGE)
    namespace = LaunchConfiguration('namespace')
    closed_loop = LaunchConfiguration('closed_loop')
    record = LaunchConfiguration('record')
    sim_params = PathJoinSubstitution([config, 'config', 'params.yaml'])
    scenario_params = IfElseSubstitution(
        closed_loop,
        PathJoinSubstitution([config, 'config', 'scenario_closed_loop.yaml']),
        PathJoinSubstitution([config, 'config', 'scenario.yaml']))
    scenario = Node(
        package=PACKAGE,
        executable='scenario',
        name='scenario',
        namespace=namespace,
        # t = 0 waits for the simulator (or controller) and, when recording, the recorder.
        parameters=[scenario_params, {'wait_for_subscribers': ParameterValue(
            IfElseSubstitution(record, '2', '1'), value_type=int)}],
        output='screen',
        emulate_tty=True,
    )
    return LaunchDescription([
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='Namespace of every node and topic, e.g. uav1'),
        DeclareLaunchArgument(
            'closed_loop', default_value='false', choices=['true', 'false'],
            description='true: attitude_controller follows attitude steps; false: the '
                        "study's time series (torque sinusoid)"),
        DeclareLaunchArgument(
            'record', default_value='false', choices=['true', 'false'],
            description="true: also record the demo's topics with the record executable"),
        DeclareLaunchArgument(
            'bag', default_value='demo.mcap',
            description='The MCAP file record writes (with record:=true)'),
        Node(
            package=PACKAGE,
            executable='attitude_sim',
            name='attitude_sim',
            namespace=namespace,
            parameters=[sim_params, {'initial_angular_velocity': TIMESERIES_OMEGA0}],
            condition=UnlessCondition(closed_loop),
            output='screen',
            emulate_tty=True,
        ),
        Node(
            package=PACKAGE,
            executable='attitude_sim',
            name='attitude_sim',
            namespace=namespace,
            parameters=[sim_params],
            condition=IfCondition(closed_loop),
            output='screen',
            emulate_tty=True,
        ),
        Node(
            package=PACKAGE,
            executable='attitude_controller',
            name='attitude_controller',
            namespace=namespace,
            parameters=[PathJoinSubstitution([config, 'config', 'attitude_controller.yaml'])],
            condition=IfCondition(closed_loop),
            output='screen',
            emulate_tty=True,
        ),
        Node(
            package=PACKAGE,
            executable='record',
            name='record',
            namespace=namespace,
            arguments=['-o', LaunchConfiguration('bag'), *TOPICS],
            condition=IfCondition(record),
            output='screen',
        ),
        scenario,
        # scenario publishes zeros and exits at its end; the others are stopped then.
        RegisterEventHandler(OnProcessExit(
            target_action=scenario,
            on_exit=[EmitEvent(event=Shutdown(reason='the scenario ended'))])),
    ])
