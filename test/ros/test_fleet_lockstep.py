"""fleet_sim in lockstep over real DDS: one installed attitude_controller per vehicle."""

import signal

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from harness import NodeProcess, spin_for, spin_until, stamp_ns
import pytest
from quad_attitude_sim.control import params as control_params
from quad_attitude_sim.control.closed_loop import run_closed_loop
from quad_attitude_sim.ros.qos import QOS
from quad_attitude_sim.sim import fleet as core_fleet, inputs as sim_inputs
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu
from std_srvs.srv import SetBool, Trigger

STEP_NS = 12_500_000
DEEP = QoSProfile(reliability=QOS.reliability, history=QOS.history, depth=10_000)
NAMES = ('uav0', 'uav1', 'uav2')
# Each vehicle its own start, setpoint step and gust (uav0 the fleet's shared profiles).
FLEET = {
    'vehicles': list(NAMES), 'publish_clock': True,
    'uav1.initial_angular_velocity': [1.0, -2.0, 0.5],
    'uav2.initial_angular_velocity': [-0.5, 0.0, 1.5],
    'uav2.inertia': [0.0025, 0.0025, 0.0045],
}
PROFILES = {
    'attitude_setpoint.profile': 'attitude_steps', 'attitude_setpoint.times': [0.0, 1.5],
    'attitude_setpoint.roll': [0.3, -0.2], 'attitude_setpoint.pitch': [0.0, 0.1],
    'attitude_setpoint.yaw': [0.0, 0.0],
    'uav1.attitude_setpoint.profile': 'attitude_steps', 'uav1.attitude_setpoint.times': [0.5],
    'uav1.attitude_setpoint.roll': [-0.4], 'uav1.attitude_setpoint.pitch': [0.2],
    'uav1.attitude_setpoint.yaw': [0.3],
    'uav2.disturbance.profile': 'gust', 'uav2.disturbance.torque': [0.03, -0.05, 0.0],
    'uav2.disturbance.start': 2.0, 'uav2.disturbance.end': 2.25,
}


def arg(name, value):
    if isinstance(value, list):
        text = '[' + ','.join(repr(v) if isinstance(v, float) else f"'{v}'" if isinstance(
            v, str) else str(v) for v in value) + ']'
    elif isinstance(value, bool):
        text = str(value).lower()
    else:
        text = repr(value) if isinstance(value, float) else str(value)
    return ['-p', f'{name}:={text}']


def fleet_args(timeout, **more):
    out = arg('lockstep', True) + arg('lockstep_timeout', timeout)
    for name, value in {**FLEET, **PROFILES, **more}.items():
        out += arg(name, value)
    return out


def offline(index, steps):
    """Return vehicle index's run as the offline loop gives it."""
    vehicle = core_fleet.validate_fleet(FLEET).vehicles[index]
    name = NAMES[index]
    own = sim_inputs.configure(PROFILES, f'{name}.')
    shared = sim_inputs.configure(PROFILES)
    setpoint = own.attitude_setpoint or shared.attitude_setpoint
    disturbance = own.disturbance or shared.disturbance
    return run_closed_loop(vehicle, control_params.controller_defaults(), steps,
                           attitude_setpoint=setpoint, disturbance=disturbance)


class Observer:
    """imu and torque_cmd of every vehicle as raw bytes, and /diagnostics."""

    def __init__(self, context, namespace, names=NAMES):
        self.node = rclpy.create_node('observer', namespace=namespace, context=context)
        self.imu = {n: [] for n in names}
        self.torque = {n: [] for n in names}
        self.diagnostics = []
        for n in names:
            self.node.create_subscription(Imu, f'{n}/imu', self.imu[n].append, DEEP, raw=True)
            self.node.create_subscription(Vector3Stamped, f'{n}/torque_cmd',
                                          self.torque[n].append, DEEP, raw=True)
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      self.diagnostics.append, QOS)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def rows(self, name):
        """Return {step: (orientation, omega)} and {step: torque} of vehicle name."""
        states, torques = {}, {}
        for raw in self.imu[name]:
            msg = deserialize_message(raw, Imu)
            o, w = msg.orientation, msg.angular_velocity
            states.setdefault(stamp_ns(msg) // STEP_NS, ((o.x, o.y, o.z, o.w), (w.x, w.y, w.z)))
        for raw in self.torque[name]:
            msg = deserialize_message(raw, Vector3Stamped)
            v = msg.vector
            torques.setdefault(stamp_ns(msg) // STEP_NS, (v.x, v.y, v.z))
        return states, torques

    def statuses(self, name):
        """Return the diagnostics statuses named after vehicle name."""
        return [s for array in self.diagnostics for s in array.status
                if s.name.endswith(f': {name}')]

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


def controllers(namespace, names):
    return [NodeProcess('-p', 'setpoint_stamped:=true', namespace=f'{namespace}/{n}',
                        name='attitude_controller') for n in names]


def finish(processes):
    codes = [p.finish(signal.SIGINT) for p in processes]
    for code, output, _ in codes:
        assert code == 0 and 'Traceback' not in output, output


def check_equal(observer, name, index, least):
    states, torques = observer.rows(name)
    assert len(states) >= least and len(torques) >= least, (name, len(states))
    expected = offline(index, max(states))
    for k, (q, w) in states.items():
        assert q == tuple(expected.orientation[k]), (name, k)
        assert w == tuple(expected.angular_velocity[k]), (name, k)
    for k, torque in torques.items():
        assert torque == tuple(expected.torque_cmd[k]), (name, k)
    return states


def test_a_fleet_of_3_in_lockstep_with_3_controller_nodes_equals_3_offline_runs(
        context, namespace):
    observer = Observer(context, namespace)
    fleet = NodeProcess(*fleet_args(30.0), namespace=namespace, name='fleet_sim')
    nodes = controllers(namespace, NAMES)
    try:
        assert spin_until(observer.executor, lambda: all(
            len(observer.imu[n]) >= 240 and len(observer.torque[n]) >= 240 for n in NAMES),
            120), (fleet.output(), [len(observer.imu[n]) for n in NAMES])
    finally:
        finish(nodes + [fleet])
        try:
            rows = {n: check_equal(observer, n, i, 200) for i, n in enumerate(NAMES)}
        finally:
            observer.close()
    # Past every vehicle's setpoint step and uav2's gust (2 s to 2.25 s, steps 160..179).
    assert all(max(states) >= 185 for states in rows.values())
    print('[fleet lockstep] ' + ', '.join(f'{n}: {len(s)} rows' for n, s in rows.items())
          + ', each equal to its offline run')


@pytest.mark.flaky(reruns=2)
def test_a_vehicle_with_no_controller_times_out_and_the_other_two_complete(
        context, namespace):
    observer = Observer(context, namespace)
    fleet = NodeProcess(*fleet_args(2.0), namespace=namespace, name='fleet_sim')
    nodes = []
    try:
        # In lockstep the fleet holds state 0 until a command answers it: the observer has
        # every vehicle's before the controllers start, so the fast loop cannot outrun its
        # discovery; and it waits for the commands it checks, however late its torque
        # readers matched.
        assert spin_until(observer.executor, lambda: all(observer.imu[n] for n in NAMES),
                          60), fleet.output()
        nodes = controllers(namespace, NAMES[:2])    # none for uav2
        assert spin_until(observer.executor, lambda: observer.statuses('uav2'), 60), \
            fleet.output()
        assert spin_until(observer.executor, lambda: all(
            len(observer.imu[n]) >= 200 and len(observer.torque[n]) >= 150
            for n in NAMES[:2]), 60), fleet.output()
        output = fleet.output()
    finally:
        finish(nodes + [fleet])
        try:
            for i, n in enumerate(NAMES[:2]):
                check_equal(observer, n, i, 150)
            status = observer.statuses('uav2')[-1]
        finally:
            observer.close()
    assert status.message.startswith('controller_timeout')
    assert status.level == DiagnosticStatus.ERROR
    assert 'uav2: controller_timeout' in output
    # uav2 was offered its state (it matched the observer's reader), never a later one.
    assert {stamp_ns(deserialize_message(m, Imu)) for m in observer.imu['uav2']} <= {0}


def test_reset_and_pause_in_lockstep_one_vehicle_and_the_fleet(context, namespace):
    observer = Observer(context, namespace)
    fleet = NodeProcess(*fleet_args(30.0), namespace=namespace, name='fleet_sim')
    nodes = controllers(namespace, NAMES)
    node = observer.node
    pause_name = 'fleet_sim/pause'
    clients = {name: node.create_client(kind, name) for kind, name in (
        (Trigger, 'uav1/reset'), (SetBool, pause_name), (SetBool, 'uav2/pause'),
        (Trigger, 'uav1/attitude_controller/reset'))}

    def call(name, request):
        client = clients[name]
        assert spin_until(observer.executor, client.service_is_ready, 30)
        future = client.call_async(request)
        assert spin_until(observer.executor, future.done, 30)
        return future.result()

    try:
        assert spin_until(observer.executor, lambda: len(observer.imu['uav1']) >= 100, 120), \
            fleet.output()
        assert call(pause_name, SetBool.Request(data=True)).success
        spin_for(observer.executor, 0.5)
        held = {n: len(observer.imu[n]) for n in NAMES}
        spin_for(observer.executor, 0.5)
        assert {n: len(observer.imu[n]) for n in NAMES} == held      # paused: no step
        # Its controller first, then the vehicle: a run of its own from t = 0.
        assert call('uav1/attitude_controller/reset', Trigger.Request()).success
        answer = call('uav1/reset', Trigger.Request())
        assert answer.success and 'fleet time goes on' in answer.message
        assert call(pause_name, SetBool.Request(data=False)).success
        assert spin_until(observer.executor, lambda: len(observer.imu['uav1'])
                          >= held['uav1'] + 50, 60), fleet.output()
        # uav2 alone held: the others fly on, it is neither stepped nor published.
        assert call('uav2/pause', SetBool.Request(data=True)).success
        spin_for(observer.executor, 0.3)
        before = (len(observer.imu['uav2']), len(observer.imu['uav0']))
        spin_for(observer.executor, 0.5)
        assert len(observer.imu['uav2']) == before[0]
        assert len(observer.imu['uav0']) >= before[1] + 10
        last = deserialize_message(observer.imu['uav2'][-1], Imu)
        assert call('uav2/pause', SetBool.Request(data=False)).success
        assert spin_until(observer.executor, lambda: len(observer.imu['uav2'])
                          >= before[0] + 20, 60), fleet.output()
        resumed = deserialize_message(observer.imu['uav2'][before[0]], Imu)
    finally:
        finish(nodes + [fleet])
        try:
            offered = [deserialize_message(m, Imu) for m in observer.imu['uav1']]
            others = {n: observer.rows(n)[0] for n in ('uav0', 'uav2')}
        finally:
            observer.close()
    # After its reset uav1 started from its initial state at the fleet's stamp, while the
    # others flew on: their rows go on past it unbroken.
    restart = [stamp_ns(m) // STEP_NS for m in offered if stamp_ns(m) > 0 and (
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z) == (1.0, -2.0, 0.5)]
    assert restart, 'uav1 was never offered its initial state after the reset'
    assert all(max(s) > restart[0] + 40 for s in others.values())
    # And it flew on from there, a step per fleet step, its offline run from t = 0 again.
    assert max(stamp_ns(m) for m in offered) // STEP_NS > restart[0] + 40
    first = next(j for j, m in enumerate(offered) if stamp_ns(m) // STEP_NS == restart[0]
                 and m.angular_velocity.x == 1.0)
    again = {}
    for m in offered[first:]:
        o, w = m.orientation, m.angular_velocity
        again.setdefault(stamp_ns(m) // STEP_NS - restart[0],
                         ((o.x, o.y, o.z, o.w), (w.x, w.y, w.z)))
    expected = offline(1, max(again))
    assert len(again) > 40
    for k, (q, w) in again.items():
        assert q == tuple(expected.orientation[k]), k
        assert w == tuple(expected.angular_velocity[k]), k
    # uav2 went on from the very state it was held at, offered under the fleet's stamp.
    assert stamp_ns(resumed) > stamp_ns(last)
    assert (resumed.orientation, resumed.angular_velocity) == (last.orientation,
                                                               last.angular_velocity)
