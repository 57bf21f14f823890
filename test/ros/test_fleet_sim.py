"""
fleet_sim over real DDS: many vehicles in one node, each with attitude_sim's interface.

The node runs in-process with a probe node (real DDS between them), except for the
start-up checks, which run the installed executable as a subprocess.
"""

import math
import os
import signal
import xml.etree.ElementTree as ElementTree

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped, WrenchStamped
from harness import NodeProcess, spin_for, spin_until, stamp_ns, STEP_NS
import numpy as np
import pytest
from quad_attitude_sim.physics import quaternion
from quad_attitude_sim.ros.attitude_controller import AttitudeControllerNode
from quad_attitude_sim.ros.fleet_sim import choose_dds_profile, DDS_PROFILE, FleetSim
from quad_attitude_sim.ros.qos import QOS
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

J_X = 0.002
# The probe's queues keep every message of a run, whatever its executor's pace.
DEEP = QoSProfile(reliability=QOS.reliability, history=QOS.history, depth=10_000)


class FleetRig:
    """fleet_sim and a probe in one executor, in the test's namespace."""

    def __init__(self, context, namespace, **overrides):
        self.sim = FleetSim(context=context, namespace=namespace, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()])
        self.names = self.sim._params.names
        self.probe = rclpy.create_node('probe', namespace=namespace, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.sim)
        self.executor.add_node(self.probe)
        self.diagnostics = self.record(DiagnosticArray, '/diagnostics')
        self._torque = {}

    def record(self, msg_type, topic):
        received = []
        self.probe.create_subscription(msg_type, topic, received.append, DEEP)
        return received

    def torque_pub(self, name):
        if name not in self._torque:
            self._torque[name] = self.probe.create_publisher(
                Vector3Stamped, f'{name}/torque_cmd', QOS)
        return self._torque[name]

    def send_torque(self, name, torque, frame_id=''):
        msg = Vector3Stamped()
        msg.header.frame_id = frame_id
        msg.vector.x, msg.vector.y, msg.vector.z = torque
        self.torque_pub(name).publish(msg)

    def matched(self, *received_topics):
        return all(pub.get_subscription_count() > 0 for pub in self._torque.values())

    def call(self, service, kind=Trigger, request=None):
        client = self.probe.create_client(kind, service)
        assert spin_until(self.executor, client.service_is_ready)
        future = client.call_async(request or kind.Request())
        assert spin_until(self.executor, future.done)
        return future.result()

    def last_status(self):
        assert spin_until(self.executor, lambda: self.diagnostics, 5.0)
        return {kv.key: kv.value for kv in self.diagnostics[-1].status[0].values}

    def fresh_status(self):
        self.diagnostics.clear()
        return self.last_status()

    def close(self):
        self.executor.shutdown()
        self.sim.destroy_node()
        self.probe.destroy_node()


@pytest.fixture
def fleet(context, namespace):
    made = []

    def make(**overrides):
        made.append(FleetRig(context, namespace, **overrides))
        return made[-1]
    yield make
    for rig in made:
        rig.close()


def test_twenty_vehicles_each_take_their_own_command(fleet):
    rig = fleet(vehicle_count=20)
    names = rig.names
    assert names == tuple(f'uav{i}' for i in range(20))
    acceleration = {name: rig.record(Vector3Stamped, f'{name}/angular_acceleration')
                    for name in names}
    omega = {name: rig.record(Vector3Stamped, f'{name}/angular_velocity') for name in names}
    for name in names[1:]:
        rig.torque_pub(name)
    assert spin_until(rig.executor, lambda: rig.matched() and all(omega.values()), 15.0)
    # Vehicle i gets i mN m on x; uav0 gets none. From rest, omega' = tau / J_x exactly.
    for i, name in enumerate(names[1:], start=1):
        rig.send_torque(name, (0.001 * i, 0.0, 0.0))

    def all_accelerating():
        return all(acceleration[n] and acceleration[n][-1].vector.x != 0.0 for n in names[1:])
    assert spin_until(rig.executor, all_accelerating, 10.0)
    for i, name in enumerate(names[1:], start=1):
        assert acceleration[name][-1].vector.x == pytest.approx(0.001 * i / J_X, rel=1e-12)
        assert acceleration[name][-1].vector.y == 0.0
    # uav0 never moved, and nothing reached it: no command accepted for it.
    assert all(m.vector.x == m.vector.y == m.vector.z == 0.0 for m in omega['uav0'])
    assert not rig.sim.fleet.command[:, 0].any()
    # Every step after the match is there, with consecutive stamps, for every vehicle.
    for name in names:
        steps = [stamp_ns(m) // STEP_NS for m in omega[name]]
        assert steps == list(range(steps[0], steps[0] + len(steps))), name
    status = rig.last_status()
    assert status['vehicles'] == '20'
    assert status['vehicles publishing'].startswith('20: ')
    assert status['accepted torque_cmd'] == '19'


def test_a_bad_message_to_one_vehicle_leaves_every_vehicle_untouched(fleet):
    rig = fleet(vehicle_count=3, command_timeout=0.0)
    for name in rig.names:
        rig.torque_pub(name)
    assert spin_until(rig.executor, rig.matched, 10.0)
    rig.send_torque('uav1', (0.01, 0.02, 0.03))
    assert spin_until(rig.executor, lambda: rig.sim.fleet.command[0, 1] == 0.01)
    fleet_core = rig.sim.fleet
    held = fleet_core.command.copy()
    rig.send_torque('uav1', (float('nan'), 0.0, 0.0))
    rig.send_torque('uav1', (0.05, 0.0, 0.0), frame_id='wrong_frame')
    disturbance_pub = rig.probe.create_publisher(WrenchStamped, 'uav2/disturbance', QOS)
    assert spin_until(rig.executor, lambda: disturbance_pub.get_subscription_count() > 0)
    bad = WrenchStamped()
    bad.wrench.torque.z = float('inf')
    disturbance_pub.publish(bad)
    assert spin_until(rig.executor, lambda: sum(
        sum(r.values()) for r in rig.sim.rejected().values()) == 3, 5.0)
    spin_for(rig.executor, 0.2)
    assert np.array_equal(fleet_core.command, held)
    assert not fleet_core.disturbance.any()
    assert np.all(np.isfinite(fleet_core.plant.omega))
    rejected = rig.sim.rejected()
    assert rejected['uav1'] == {'torque_cmd.non_finite': 1, 'torque_cmd.frame_id': 1,
                                'disturbance.non_finite': 0, 'disturbance.frame_id': 0}
    assert rejected['uav2']['disturbance.non_finite'] == 1
    assert sum(rejected['uav0'].values()) == 0
    status = rig.fresh_status()
    assert status['rejected messages'] == '3'
    assert status['most rejected'] == 'uav1 (2)'


def test_reset_of_one_vehicle_and_of_the_fleet(fleet):
    rig = fleet(vehicles=['red', 'blue'], command_timeout=0.0,
                **{'blue.initial_angular_velocity': [0.0, 0.0, 1.0]})
    for name in rig.names:
        rig.torque_pub(name)
    assert spin_until(rig.executor, rig.matched, 10.0)
    rig.send_torque('red', (0.01, 0.0, 0.0))
    rig.send_torque('blue', (0.0, 0.01, 0.0))
    f = rig.sim.fleet
    assert spin_until(rig.executor, lambda: f.plant.omega[0, 0] > 0.5 and
                      f.plant.omega[1, 1] > 0.5, 10.0)
    response = rig.call('blue/reset')
    assert response.success and 'blue reset' in response.message
    # blue is back at its own initial rate with no command; red flies on; time goes on.
    assert f.plant.omega[:, 1].tolist() == [0.0, 0.0, 1.0]
    assert not f.command[:, 1].any() and f.command[0, 0] == 0.01
    assert f.time_ns > 0
    red = f.plant.omega[0, 0]
    spin_for(rig.executor, 0.2)
    assert f.plant.omega[0, 0] > red
    assert rig.call('fleet_sim/reset').success
    assert f.plant.omega[:, 0].tolist() == [0.0, 0.0, 0.0]
    assert not f.command.any()


def test_runtime_parameters_are_validated_per_vehicle_and_atomic(fleet):
    rig = fleet(vehicle_count=2)
    service = 'fleet_sim/set_parameters_atomically'

    def set_atomically(*pairs):
        request = SetParametersAtomically.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in pairs])
        return rig.call(service, SetParametersAtomically, request).result

    result = set_atomically(('max_torque', [0.2, 0.2, 0.2]),
                            ('uav1.inertia', [0.001, 0.001, 0.004]))
    assert not result.successful
    assert "'uav1.inertia'" in result.reason and 'J_x + J_y >= J_z' in result.reason
    # Nothing half-applied: max_torque is unchanged too.
    assert rig.sim._params.shared.max_torque == (0.1, 0.1, 0.1)
    assert rig.sim.fleet.plant.max_torque[:, 0].tolist() == [0.1, 0.1, 0.1]
    result = set_atomically(('max_torque', [0.2, 0.2, 0.2]),
                            ('uav1.inertia', [0.003, 0.003, 0.005]))
    assert result.successful, result.reason
    assert rig.sim.fleet.plant.inertia.T.tolist() == [[0.002, 0.002, 0.004],
                                                      [0.003, 0.003, 0.005]]
    assert rig.sim.fleet.plant.max_torque[:, 1].tolist() == [0.2, 0.2, 0.2]
    single = rig.call('fleet_sim/set_parameters', SetParameters, SetParameters.Request(
        parameters=[Parameter('vehicle_count', value=5).to_parameter_msg()])).results[0]
    assert not single.successful and 'read-only' in single.reason


def test_outputs_are_lazy_per_vehicle(fleet):
    rig = fleet(vehicle_count=3)
    omega = rig.record(Vector3Stamped, 'uav2/angular_velocity')
    assert spin_until(rig.executor, lambda: omega, 10.0)
    spin_for(rig.executor, 1.2)
    status = rig.fresh_status()
    assert status['vehicles publishing'] == '1: uav2'
    outputs = rig.sim.vehicles[2].outputs
    assert outputs.published() == ['angular_velocity']


def test_a_controller_in_a_vehicle_namespace_flies_that_vehicle(context, namespace):
    # docs/fleet.md's pairing: attitude_controller under <ns>/uav1 answers fleet_sim's uav1.
    sim = FleetSim(context=context, namespace=namespace, parameter_overrides=[
        Parameter('vehicle_count', value=2)])
    target = quaternion.from_euler(math.radians(20.0), 0.0, 0.0)
    controller = AttitudeControllerNode(
        context=context, namespace=f'{namespace}/uav1',
        parameter_overrides=[Parameter('initial_attitude_setpoint', value=list(target))])
    probe = rclpy.create_node('probe', namespace=namespace, context=context)
    imu = {name: [] for name in ('uav0', 'uav1')}
    for name, received in imu.items():
        probe.create_subscription(Imu, f'{name}/imu', received.append, QOS)
    setpoint = probe.create_publisher(QuaternionStamped, 'uav1/attitude_setpoint', QOS)
    executor = SingleThreadedExecutor(context=context)
    for node in (sim, controller, probe):
        executor.add_node(node)
    try:
        assert spin_until(executor, lambda: imu['uav1'] and imu['uav0']
                          and setpoint.get_subscription_count() > 0, 15.0)
        spin_for(executor, 2.5)
    finally:
        executor.shutdown()
        for node in (sim, controller, probe):
            node.destroy_node()

    def attitude(msg):
        o = msg.orientation
        return (o.x, o.y, o.z, o.w)
    error = math.degrees(quaternion.rotation_angle(attitude(imu['uav1'][-1]), target))
    assert error < 1.0, error
    assert attitude(imu['uav0'][-1]) == (0.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize('args, expected', [
    (['-p', 'vehicles:=[a, a]'], "parameter 'vehicles' = ['a', 'a'] is invalid: names repeat"),
    (['-p', 'vehicle_count:=3', '-p', 'uav2.inertia:=[0.001, 0.001, 0.004]'],
     "parameter 'uav2.inertia' = [0.001, 0.001, 0.004] is invalid"),
    (['-p', 'lockstep_handshake:=true'], "fleet_sim's lockstep always has the handshake"),
    (['-p', 'lockstep:=true', '-p', 'lockstep_timeout:=0.0'],
     "parameter 'lockstep_timeout' = 0.0 is invalid: must be a number, finite and > 0"),
    (['-p', 'lockstep:=true', '-p', 'publish_decimation:=2'],
     "parameter 'publish_decimation' = 2 is invalid: must be 1 with lockstep"),
    (['-p', 'uav1.disturbance.profile:=gust', '-p', 'uav1.disturbance.strat:=1.0'],
     "parameter 'uav1.disturbance.strat' = 1.0 is invalid: not a value of profile 'gust'"),
    (['-p', 'uav7.inertia:=[0.003, 0.003, 0.005]'], "parameter 'uav7.inertia' = "),
    (['-p', 'uav1.inertia:=[1, 2, 3]'], "parameter 'uav1.inertia' must be a list of 3"),
])
def test_startup_errors_are_one_line_naming_the_vehicle(args, expected):
    code, output, _ = NodeProcess(*args, name='fleet_sim').finish(timeout=60.0)
    assert code == 1, output
    lines = [line for line in output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith('fleet_sim: cannot start: '), output
    assert expected in lines[0], output


def test_installed_fleet_sim_runs_its_config_and_ends_cleanly_on_sigint(context, namespace):
    from harness import installed_config
    config = installed_config().replace('params.yaml', 'fleet_sim.yaml')
    process = NodeProcess('--params-file', config, namespace=namespace, name='fleet_sim')
    probe = rclpy.create_node('probe', namespace=namespace, context=context)
    omega = []
    probe.create_subscription(Vector3Stamped, 'uav2/angular_velocity', omega.append, QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    try:
        assert spin_until(executor, lambda: len(omega) > 5, 60.0), process.output()
    finally:
        code, output, _ = process.finish(signal.SIGINT)
        executor.shutdown()
        probe.destroy_node()
    assert code == 0 and 'Traceback' not in output, output
    assert '4 vehicles (uav0, uav1, uav2, uav3)' in output
    # No profile of the test's own: the installed one is loaded (and the fleet flies).
    assert f'Fast DDS profile: {installed_config().replace("params.yaml", DDS_PROFILE)}' in (
        output)
    # uav2 starts rolling at 0.5 rad/s (its override in the shipped config).
    assert omega[0].vector.x == 0.5


def test_publish_clock_stamps_and_pause(fleet):
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import SetBool
    rig = fleet(vehicle_count=2, publish_clock=True, real_time_factor=4.0)
    clock = rig.record(Clock, '/clock')
    omega = rig.record(Vector3Stamped, 'uav1/angular_velocity')
    assert spin_until(rig.executor, lambda: len(omega) > 20, 10.0)
    # Stamps are the simulated time from zero on the step grid, as /clock says.
    for msg in omega:
        assert stamp_ns(msg) % STEP_NS == 0
    ticks = {c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in clock}
    assert {stamp_ns(m) for m in omega} <= ticks
    assert rig.call('fleet_sim/pause', SetBool, SetBool.Request(data=True)).success
    spin_for(rig.executor, 0.1)
    paused_at = rig.sim.fleet.step_count
    spin_for(rig.executor, 0.5)
    assert rig.sim.fleet.step_count == paused_at
    assert rig.call('fleet_sim/pause', SetBool, SetBool.Request(data=False)).success
    assert spin_until(rig.executor, lambda: rig.sim.fleet.step_count > paused_at + 10, 5.0)

    def ns(c):
        return c.clock.sec * 1_000_000_000 + c.clock.nanosec
    before, last = len(clock), ns(clock[-1])
    assert last > 10 * STEP_NS
    assert rig.call('fleet_sim/reset').success
    assert rig.sim.fleet.time_ns < 10 * STEP_NS
    # /clock restarted from zero with the reset: a later tick is before the last one.
    assert spin_until(rig.executor, lambda: any(ns(c) < last for c in clock[before:]))
    assert min(ns(c) for c in clock[before:]) == 0


def test_the_fast_dds_profile_is_chosen_only_when_the_user_has_none(tmp_path):
    share = str(tmp_path / 'share')
    ours = os.path.join(share, 'config', DDS_PROFILE)
    cwd = tmp_path / 'cwd'
    cwd.mkdir()
    assert choose_dds_profile({}, share, cwd) == ours
    assert choose_dds_profile({'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}, share, cwd) == ours
    assert choose_dds_profile({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}, share, cwd) is None
    assert choose_dds_profile({'FASTRTPS_DEFAULT_PROFILES_FILE': ''}, share, cwd) is None
    assert choose_dds_profile({'FASTRTPS_DEFAULT_PROFILES_FILE': '/x.xml'}, share, cwd) is None
    (cwd / 'DEFAULT_FASTRTPS_PROFILES.xml').write_text('<profiles/>')
    assert choose_dds_profile({}, share, cwd) is None


def test_the_installed_fast_dds_profile_sets_only_the_initial_history_allocation():
    from harness import installed_config
    root = ElementTree.parse(installed_config().replace('params.yaml', DDS_PROFILE)).getroot()
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    for kind in ('data_writer', 'data_reader'):
        (profile,) = root.findall(f'p:{kind}', ns)
        assert profile.get('is_default_profile') == 'true'
        # One setting, nothing else: the ROS QoS applies over it unchanged.
        assert [e.tag.split('}')[1] for e in profile.iter()] == [
            kind, 'topic', 'resourceLimitsQos', 'allocated_samples']
        assert profile.find('p:topic/p:resourceLimitsQos/p:allocated_samples', ns).text == '1'


def test_a_vehicle_fault_set_at_runtime_changes_its_imu_only(fleet):
    # As the scenario node sets attitude_sim's faults: ros2 param set <name>.<fault>.
    rig = fleet(vehicle_count=2, command_timeout=0.0)
    imu = {name: rig.record(Imu, f'{name}/imu') for name in rig.names}
    for name in rig.names:
        rig.torque_pub(name)
    assert spin_until(rig.executor, lambda: rig.matched() and all(imu.values()), 10.0)

    def set_parameter(name, value):
        result = rig.call('fleet_sim/set_parameters', SetParameters, SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()])).results[0]
        return result

    refused = set_parameter('uav1.gyro_stuck_axes', 'w')
    assert not refused.successful
    assert "'uav1.gyro_stuck_axes'" in refused.reason and 'vehicle uav1' in refused.reason
    assert set_parameter('uav1.gyro_stuck_axes', 'x').successful
    for name in rig.names:
        rig.send_torque(name, (0.01, 0.0, 0.0))
    f = rig.sim.fleet
    assert spin_until(rig.executor, lambda: f.plant.omega[0, 1] > 0.5, 10.0)
    spin_for(rig.executor, 0.3)
    # Both spin up alike; uav1's gyro x holds the reading of when it stuck (zero).
    assert f.plant.omega[0, 0] == f.plant.omega[0, 1]
    assert {m.angular_velocity.x for m in imu['uav1']} == {0.0}
    assert imu['uav0'][-1].angular_velocity.x > 0.5
    assert 'uav1: gyro stuck on x' in rig.fresh_status()['faults']
    for received in imu.values():
        received.clear()
    assert set_parameter('uav1.imu_dropout', 1.0).successful
    spin_for(rig.executor, 1.5)
    stamps = {name: [stamp_ns(m) for m in imu[name]] for name in rig.names}
    gaps = {name: set(np.diff(s).tolist()) for name, s in stamps.items()}
    # uav1 is silent for the dropout's 1.0 s of simulated time; uav0 misses no step.
    assert max(gaps['uav1']) == 1_000_000_000 + STEP_NS, gaps['uav1']
    assert gaps['uav0'] == {STEP_NS}
    response = rig.call('uav1/reset')
    assert 'faults cleared: uav1.gyro_stuck_axes, uav1.imu_dropout' in response.message
    assert rig.sim._params.vehicles[1].gyro_stuck_axes == ''


def test_in_lockstep_a_vehicle_in_an_imu_dropout_is_not_waited_for(fleet):
    # The fleet's dropout (0.05 s) silences both, uav1's own (0.1 s) uav1 longer: while
    # every vehicle is silent the fleet steps on by itself, then waits for uav0 alone.
    rig = fleet(vehicle_count=2, lockstep=True, publish_clock=True, imu_dropout=0.05,
                **{'uav1.imu_dropout': 0.1})
    imu = {name: rig.record(Imu, f'{name}/imu') for name in rig.names}
    raw = rig.record(Imu, 'uav0/imu/data_raw')

    def answer(name):
        def on_imu(msg):
            command = Vector3Stamped()
            command.header.stamp = msg.header.stamp
            rig.torque_pub(name).publish(command)
        return on_imu

    for name in rig.names:
        rig.torque_pub(name)
        rig.probe.create_subscription(Imu, f'{name}/imu', answer(name), DEEP)
    f = rig.sim.fleet
    assert spin_until(rig.executor, lambda: f.time_ns >= 0.3e9, 20.0)
    # A state is offered again on each new match while unanswered: each step once here.
    steps = {name: sorted({stamp_ns(m) // STEP_NS for m in imu[name]}) for name in rig.names}
    # Offered at start, silent on the steps that end within the dropout, then each step.
    assert steps['uav0'][:3] == [0, 5, 6], steps['uav0']
    assert steps['uav1'][:3] == [0, 9, 10], steps['uav1']
    for name, first in (('uav0', 5), ('uav1', 9)):
        assert steps[name][1:] == list(range(first, first + len(steps[name]) - 1))
    assert not any(rig.sim._lockstep.timed_out)
    # imu/data_raw goes with each offer (the initial one too) and is silent with imu.
    raw_steps = sorted({stamp_ns(m) // STEP_NS for m in raw})
    assert raw_steps[:3] == [0, 5, 6], raw_steps
    assert raw[0].linear_acceleration.z == 9.80665
