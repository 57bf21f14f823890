"""Simulated time, lockstep, reset and pause, attitude and IMU, diagnostics, namespaces."""

import ast
import math
import os
import time

from ament_index_python.packages import get_package_share_directory
from harness import Probe, spin_for, spin_until, stamp_ns, STEP_NS
import pytest
from quad_attitude_sim.physics import limits, rigid_body
from quad_attitude_sim.ros.attitude_sim import AttitudeSim
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool, Trigger

J = (0.002, 0.002, 0.004)
H = 0.0125


def time_ns(t):
    return t.sec * 1_000_000_000 + t.nanosec


def call_service(rig, srv_type, name, **fields):
    client = rig.probe.node.create_client(srv_type, f'{rig.sim.get_fully_qualified_name()}/{name}')
    assert spin_until(rig.executor, client.service_is_ready)
    future = client.call_async(srv_type.Request(**fields))
    assert spin_until(rig.executor, future.done)
    return future.result()


def core_states(omega0, steps, torque=(0.0, 0.0, 0.0), q0=(0.0, 0.0, 0.0, 1.0)):
    """Return [(omega, q)] after each step 1..steps of the core with a constant torque."""
    omega, q, out = tuple(omega0), q0, []
    for _ in range(steps):
        free, q = rigid_body.rk4_step_attitude(omega, q, J, torque, H)
        omega = limits.clamp(free, (30.0, 30.0, 30.0))
        out.append((omega, q))
    return out


# Time -----------------------------------------------------------------------

def test_free_run_outpaces_real_time_with_stamps_on_the_step_grid(rig):
    r = rig(real_time_factor=0.0, probe_kwargs={'depth': 10_000})
    first_step, first_wall = r.sim.simulator.step_count, time.monotonic()
    spin_for(r.executor, 1.0)
    steps = r.sim.simulator.step_count - first_step
    achieved = steps * H / (time.monotonic() - first_wall)
    # A paced node at real_time_factor 1.0 takes 80 steps a second; free run takes many more.
    assert achieved > 5.0, f'free run reached only {achieved:.2f} x real time'
    stamps = [stamp_ns(m) for m in r.probe.omega]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert all(g > 0 and g % STEP_NS == 0 for g in gaps)
    assert gaps.count(STEP_NS) > 10
    assert all(r.step_of(m) >= 1 for m in r.probe.omega)


def test_real_time_factor_sets_the_step_rate_and_changes_at_runtime(rig):
    r = rig(real_time_factor=4.0)
    spin_for(r.executor, 0.2)
    for factor in (4.0, 0.5):
        r.sim.set_parameters([Parameter('real_time_factor', value=factor)])
        start_step, start = r.sim.simulator.step_count, time.monotonic()
        spin_for(r.executor, 1.0)
        rate = (r.sim.simulator.step_count - start_step) / (time.monotonic() - start)
        # Pacing counts steps from wall time, so the rate is the target up to the
        # one step in flight at each end of the window.
        assert rate == pytest.approx(factor / H, abs=2.5 / 1.0), factor


def test_clock_is_published_from_zero_and_stamps_equal_it(rig):
    r = rig(publish_clock=True, probe_kwargs={
        'parameter_overrides': [Parameter('use_sim_time', value=True)]})
    assert spin_until(r.executor, lambda: len(r.probe.clock) >= 20 and len(r.probe.omega) >= 10)
    clocks = [time_ns(c.clock) for c in r.probe.clock]
    assert all(c % STEP_NS == 0 for c in clocks)
    assert all(b - a == STEP_NS for a, b in zip(clocks, clocks[1:]))
    assert {stamp_ns(m) for m in r.probe.omega} <= set(clocks)
    # With publish_clock, simulated time zero is ROS time zero.
    assert r.sim._anchor_ns == 0
    assert stamp_ns(r.probe.omega[-1]) == r.step_of(r.probe.omega[-1]) * STEP_NS
    # A node with use_sim_time follows the published clock.
    now = r.probe.node.get_clock().now().nanoseconds
    assert now in clocks[-3:] or now == clocks[-1] + STEP_NS


def test_lockstep_takes_one_step_per_command_and_repeats_exactly(rig):
    commands = [(0.01 * (k % 5), -0.004 * k, 0.02) for k in range(25)]
    trajectories = []
    for suffix in ('_a', '_b'):
        r = rig(suffix, lockstep=True, initial_angular_velocity=[1.0, -2.0, 0.5])
        spin_for(r.executor, 0.2)
        assert r.probe.omega == [] and r.sim.simulator.step_count == 0
        for i, c in enumerate(commands):
            r.probe.send_torque(*c)
            assert spin_until(r.executor, lambda: len(r.probe.omega) == i + 1)
        spin_for(r.executor, 0.2)
        assert len(r.probe.omega) == len(commands) == r.sim.simulator.step_count
        trajectories.append([(m.vector.x, m.vector.y, m.vector.z) for m in r.probe.omega])
    assert trajectories[0] == trajectories[1]
    omega, expected = (1.0, -2.0, 0.5), []
    for c in commands:
        omega = limits.clamp(rigid_body.rk4_step(omega, J, limits.clamp(c, (0.1,) * 3), H),
                             (30.0,) * 3)
        expected.append(omega)
    assert trajectories[0] == expected


# Services -------------------------------------------------------------------

def test_reset_restores_the_initial_state_and_keeps_stamps_monotonic(rig):
    r = rig(initial_angular_velocity=[0.5, 0.0, 1.0], command_timeout=0.0)
    k0 = r.send_and_wait(0.05, 0.0, 0.0)
    r.spin_until_step(k0 + 5)
    last_before = stamp_ns(r.probe.omega[-1])
    count_before = len(r.probe.omega)
    response = call_service(r, Trigger, 'reset')
    assert response.success
    assert r.sim.simulator.command == (0.0, 0.0, 0.0)
    assert r.sim._anchor_ns >= last_before
    assert spin_until(r.executor, lambda: len(r.probe.omega) >= count_before + 10)
    after = [m for m in r.probe.omega if stamp_ns(m) > r.sim._anchor_ns]
    expected = core_states((0.5, 0.0, 1.0), 12)
    for m in after:
        k = r.step_of(m)
        assert (m.vector.x, m.vector.y, m.vector.z) == expected[k - 1][0], f'step {k}'
    assert r.step_of(after[0]) <= 3
    stamps = [stamp_ns(m) for m in r.probe.omega]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))


def test_reset_with_publish_clock_restarts_the_clock_from_zero(rig):
    r = rig(publish_clock=True)
    assert spin_until(r.executor, lambda: len(r.probe.clock) >= 20)
    call_service(r, Trigger, 'reset')
    count = len(r.probe.clock)
    assert spin_until(r.executor, lambda: len(r.probe.clock) >= count + 5)
    clocks = [time_ns(c.clock) for c in r.probe.clock]
    drops = [i for i, (a, b) in enumerate(zip(clocks, clocks[1:])) if b < a]
    assert len(drops) == 1
    assert clocks[drops[0] + 1] <= STEP_NS


def test_pause_freezes_and_resume_continues_where_it_stopped(rig):
    r = rig(command_timeout=0.0, initial_angular_velocity=[0.5, -0.5, 2.0])
    assert spin_until(r.executor, lambda: len(r.probe.omega) >= 5)
    assert call_service(r, SetBool, 'pause', data=True).success
    spin_for(r.executor, 0.1)   # let messages already in flight arrive
    count, frozen = len(r.probe.omega), r.sim.simulator.time_ns
    last = r.probe.omega[-1]
    spin_for(r.executor, 0.4)
    assert len(r.probe.omega) == count and r.sim.simulator.time_ns == frozen
    assert stamp_ns(last) - r.sim._anchor_ns == frozen
    assert call_service(r, SetBool, 'pause', data=False).success
    assert spin_until(r.executor, lambda: len(r.probe.omega) > count)
    resumed = r.probe.omega[count]
    assert stamp_ns(resumed) == stamp_ns(last) + STEP_NS
    expected = core_states((0.5, -0.5, 2.0), r.step_of(resumed))
    assert (resumed.vector.x, resumed.vector.y, resumed.vector.z) == expected[-1][0]


# Attitude and richer outputs --------------------------------------------------

def test_imu_carries_the_simulated_attitude_and_rate_with_rep145_covariances(rig):
    r = rig(initial_angular_velocity=[0.3, -0.2, 1.0])
    assert spin_until(r.executor, lambda: len(r.probe.imu) >= 5 and len(r.probe.omega) >= 5)
    omega_by_stamp = {stamp_ns(m): m.vector for m in r.probe.omega}
    expected = core_states((0.3, -0.2, 1.0), r.step_of(r.probe.imu[-1]))
    for imu in r.probe.imu:
        k = r.step_of(imu)
        omega, q = expected[k - 1]
        assert (imu.orientation.x, imu.orientation.y, imu.orientation.z,
                imu.orientation.w) == q
        assert (imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z) == omega
        v = omega_by_stamp.get(stamp_ns(imu))
        assert v is None or (v.x, v.y, v.z) == omega
        assert abs(math.hypot(*q) - 1.0) < 1e-15
        assert imu.header.frame_id == 'base_link'
        assert imu.linear_acceleration_covariance[0] == -1.0
        assert not any(imu.orientation_covariance) and not any(imu.angular_velocity_covariance)


def test_applied_torque_and_angular_acceleration_topics(rig):
    r = rig(initial_angular_velocity=[1.0, -2.0, 0.5], command_timeout=0.0)
    k0 = r.send_and_wait(0.5, -0.02, 0.01)
    r.spin_until_step(k0 + 6)
    spin_until(r.executor, lambda: r.probe.applied and r.step_of(r.probe.applied[-1]) >= k0 + 6)
    omega = r.received()
    applied = {r.step_of(m): (m.vector.x, m.vector.y, m.vector.z) for m in r.probe.applied}
    acceleration = {r.step_of(m): (m.vector.x, m.vector.y, m.vector.z)
                    for m in r.probe.acceleration}
    checked = 0
    for k in range(k0 + 1, k0 + 7):
        if k in applied:
            assert applied[k] == (0.1, -0.02, 0.01)   # saturated on x
        if k in acceleration and k in omega:
            assert acceleration[k] == rigid_body.angular_acceleration(
                omega[k], J, (0.1, -0.02, 0.01))
            checked += 1
    assert checked >= 3


def test_publish_decimation_publishes_every_nth_step(rig):
    r = rig(publish_decimation=4)
    assert spin_until(r.executor, lambda: len(r.probe.omega) >= 6)
    steps = [r.step_of(m) for m in r.probe.omega]
    assert all(k % 4 == 0 for k in steps)
    assert all(b - a == 4 for a, b in zip(steps, steps[1:]))


# Diagnostics -----------------------------------------------------------------

def statuses(rig):
    name = rig.sim.get_fully_qualified_name()
    return [s for array in rig.probe.diagnostics for s in array.status if s.name.startswith(name)]


def values(status):
    return {kv.key: kv.value for kv in status.values}


def test_diagnostics_count_saturation_clamping_and_rejections(rig):
    r = rig(max_angular_velocity=[1.0, 30.0, 30.0], command_timeout=0.0)
    assert spin_until(r.executor, lambda: statuses(r), timeout_s=3)
    quiet = statuses(r)[-1]
    assert quiet.level == quiet.OK and values(quiet)['saturated steps'] == '0'
    r.send_and_wait(1.0, 0.0, 0.0)
    r.probe.send_torque(math.nan, 0.0, 0.0)
    r.probe.send_disturbance((0.0, 0.0, 0.0), frame_id='elsewhere')
    seen = len(statuses(r))
    assert spin_until(r.executor, lambda: len(statuses(r)) > seen, timeout_s=3)
    busy = statuses(r)[-1]
    v = values(busy)
    assert busy.level == busy.WARN
    assert 'saturating torque' in busy.message and 'clamping rates' in busy.message
    assert int(v['saturated steps']) > 0 and int(v['clamped steps']) > 0
    assert v['rejected torque_cmd.non_finite'] == '1'
    assert v['rejected disturbance.frame_id'] == '1'
    assert int(v['steps']) == pytest.approx(float(v['simulated time (s)']) / H, abs=1e-6)
    assert float(v['command age (s)']) > 0.0


def test_diagnostics_report_torque_free_invariant_drift_and_real_time(rig):
    r = rig(initial_angular_velocity=[1.0, -2.0, 0.5], inertia=[0.002, 0.003, 0.004])
    assert spin_until(r.executor, lambda: len(statuses(r)) >= 2, timeout_s=4)
    v = values(statuses(r)[-1])
    assert 0.0 < float(v['kinetic energy drift (relative)']) < 1e-9
    assert float(v['momentum drift (relative)']) < 1e-9
    assert float(v['real-time factor (achieved)']) == pytest.approx(1.0, abs=0.1)
    assert statuses(r)[-1].level == statuses(r)[-1].OK


def test_divergence_never_publishes_non_finite_values_and_reports_error(rig):
    r = rig(max_torque=[1e300] * 3, max_angular_velocity=[1e300] * 3, command_timeout=0.0,
            inertia=[0.002, 0.003, 0.004], initial_angular_velocity=[1.0, 2.0, 3.0])
    r.send_and_wait(1e3, 1e3, 1e3)
    assert spin_until(r.executor, lambda: r.sim.simulator.diverged)
    seen = len(statuses(r))
    assert spin_until(r.executor, lambda: len(statuses(r)) > seen, timeout_s=3)
    assert statuses(r)[-1].level == statuses(r)[-1].ERROR
    for m in r.probe.omega + r.probe.acceleration:
        assert all(math.isfinite(c) for c in (m.vector.x, m.vector.y, m.vector.z))
    assert all(math.isfinite(e.data) for e in r.probe.energy)
    assert call_service(r, Trigger, 'reset').success
    assert not r.sim.simulator.diverged


# Namespaces and launch ---------------------------------------------------------

def test_two_namespaced_instances_do_not_cross_talk(context, namespace):
    executor = SingleThreadedExecutor(context=context)
    rigs = []
    for suffix, inertia in (('/uav1', [0.002, 0.002, 0.004]), ('/uav2', [0.004, 0.004, 0.008])):
        sim = AttitudeSim(context=context, namespace=namespace + suffix, parameter_overrides=[
            Parameter('inertia', value=inertia), Parameter('command_timeout', value=0.0)])
        probe = Probe(context, namespace + suffix)
        executor.add_node(sim)
        executor.add_node(probe.node)
        rigs.append((sim, probe))
    try:
        assert spin_until(executor, lambda: all(p.connected() for _, p in rigs))
        (sim1, probe1), (sim2, probe2) = rigs
        probe1.send_torque(0.05, 0.0, 0.0)
        probe2.send_torque(0.0, 0.0, -0.05)
        assert spin_until(executor, lambda: sim1.simulator.command != (0.0,) * 3
                          and sim2.simulator.command != (0.0,) * 3)
        spin_for(executor, 0.3)
        assert sim1.simulator.command == (0.05, 0.0, 0.0)
        assert sim2.simulator.command == (0.0, 0.0, -0.05)
        assert probe1.omega[-1].vector.x > 0 and probe1.omega[-1].vector.z == 0.0
        assert probe2.omega[-1].vector.z < 0 and probe2.omega[-1].vector.x == 0.0
    finally:
        executor.shutdown()
        for sim, probe in rigs:
            sim.destroy_node()
            probe.node.destroy_node()


def test_launch_file_is_installed_and_uses_only_launch_and_launch_ros():
    path = os.path.join(get_package_share_directory('quad_attitude_sim'), 'launch',
                        'attitude_sim.launch.py')
    with open(path) as f:
        tree = ast.parse(f.read())
    modules = {n.module.split('.')[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    modules |= {a.name.split('.')[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
                for a in n.names}
    assert modules == {'launch', 'launch_ros'}
    assert 'generate_launch_description' in {
        n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
    assert {'namespace', 'params_file', 'use_sim_time', 'attitude_sim', 'params.yaml'} <= strings
    # rviz:=true starts rviz2 with the installed RViz config.
    assert {'rviz', 'rviz2', 'attitude_sim.rviz'} <= strings
    assert os.path.isfile(os.path.join(os.path.dirname(os.path.dirname(path)), 'config',
                                       'attitude_sim.rviz'))
