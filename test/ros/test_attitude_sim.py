"""The attitude_sim node in-process: a real node and a probe over real DDS."""

import math

from harness import spin_until, stamp_ns, STEP_NS
import pytest
from quad_attitude_sim.physics import limits, rigid_body
from quad_attitude_sim.ros.attitude_sim import AttitudeSim
from quad_attitude_sim.sim import params
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

J = (0.002, 0.002, 0.004)


def core_trajectory(omega0, schedule, steps, limit=(30.0, 30.0, 30.0)):
    """Return omega after each step k = 1..steps; schedule(k) is the torque over step k."""
    omega, out = tuple(omega0), {}
    for k in range(1, steps + 1):
        omega = limits.clamp(rigid_body.rk4_step(omega, J, schedule(k), 0.0125), limit)
        out[k] = omega
    return out


def test_published_torque_gives_the_core_trajectory_step_for_step(rig):
    r = rig(initial_angular_velocity=[1.0, -2.0, 0.5], command_timeout=0.0)
    tau = (0.05, -0.02, 0.01)
    k0 = r.send_and_wait(*tau)
    r.spin_until_step(k0 + 30)
    expected = core_trajectory((1.0, -2.0, 0.5),
                               lambda k: tau if k > k0 else (0.0, 0.0, 0.0), k0 + 30)
    got = r.received()
    assert len(got) >= 30
    for k, omega in got.items():
        assert omega == expected[k], f'step {k}'
    # Kinetic energy comes from the same step result as omega.
    for msg, energy in zip(r.probe.omega, r.probe.energy):
        assert energy.data == rigid_body.kinetic_energy(received_one(msg), J)


def received_one(msg):
    return (msg.vector.x, msg.vector.y, msg.vector.z)


def test_stamps_are_exactly_step_size_apart_and_frame_is_set(rig):
    r = rig()
    spin_until(r.executor, lambda: len(r.probe.omega) >= 20)
    stamps = [stamp_ns(m) for m in r.probe.omega]
    assert all(b - a == STEP_NS for a, b in zip(stamps, stamps[1:]))
    assert {m.header.frame_id for m in r.probe.omega} == {'base_link'}
    assert r.step_of(r.probe.omega[0]) >= 1


def test_saturation_and_rate_clamp_act(rig):
    r = rig(max_angular_velocity=[2.0, 30.0, 30.0], command_timeout=0.0)
    k0 = r.send_and_wait(1.0, 0.0, 0.0)   # ten times max_torque
    r.spin_until_step(k0 + 8)
    omega_x = [w[0] for k, w in sorted(r.received().items()) if k > k0]
    # Saturated to 0.1 N m: 50 rad/s^2, 0.625 rad/s per step, clamped at 2 rad/s.
    assert omega_x[:5] == [0.625, 1.25, 1.875, 2.0, 2.0]


def test_bad_messages_are_rejected_and_leave_the_trajectory_unchanged(rig):
    r = rig(initial_angular_velocity=[0.0, 0.0, 1.0], command_timeout=0.0)
    good = (0.02, 0.0, -0.01)
    k0 = r.send_and_wait(*good)
    held_since = r.sim.simulator.command_time_ns
    r.probe.send_torque(math.nan, 0.0, 0.0)
    r.probe.send_torque(0.0, math.inf, 0.0)
    r.probe.send_torque(0.0, 0.0, -math.inf)
    r.probe.send_torque(0.05, 0.0, 0.0, frame_id='odom')
    r.probe.send_disturbance((math.nan, 0.0, 0.0))
    r.probe.send_disturbance((0.0, 0.0, 0.0), force=(math.inf, 0.0, 0.0))
    r.probe.send_disturbance((0.05, 0.0, 0.0), frame_id='map')
    expected_counts = {'torque_cmd.non_finite': 3, 'torque_cmd.frame_id': 1,
                       'disturbance.non_finite': 2, 'disturbance.frame_id': 1}
    assert spin_until(r.executor, lambda: r.sim.rejected == expected_counts), r.sim.rejected
    assert r.sim.simulator.command == good
    assert r.sim.simulator.command_time_ns == held_since
    assert r.sim.simulator.disturbance == (0.0, 0.0, 0.0)
    r.spin_until_step(k0 + 20)
    expected = core_trajectory((0.0, 0.0, 1.0), lambda k: good if k > k0 else (0.0,) * 3,
                               k0 + 20)
    for k, omega in r.received().items():
        assert omega == expected[k], f'step {k}'


def test_body_frame_id_is_accepted_like_an_empty_one(rig):
    r = rig(command_timeout=0.0)
    r.probe.send_torque(0.01, 0.0, 0.0, frame_id='base_link')
    assert spin_until(r.executor, lambda: r.sim.simulator.command == (0.01, 0.0, 0.0))
    assert sum(r.sim.rejected.values()) == 0


def test_disturbance_is_added_unsaturated_and_its_force_ignored(rig):
    r = rig(command_timeout=0.0)
    r.probe.send_disturbance((0.5, 0.0, 0.0), force=(3.0, 0.0, 0.0))
    assert spin_until(r.executor, lambda: r.sim.simulator.disturbance == (0.5, 0.0, 0.0))
    k0 = r.sim.simulator.step_count
    assert r.sim._force_warned
    r.spin_until_step(k0 + 3)
    got = r.received()
    # 0.5 N m, five times max_torque, acts in full: 250 rad/s^2, 3.125 rad/s per step.
    assert got[k0 + 1][0] - got[k0][0] == pytest.approx(3.125, rel=1e-12)
    r.probe.send_disturbance((0.0, 0.0, 0.0))
    assert spin_until(r.executor, lambda: r.sim.simulator.disturbance == (0.0, 0.0, 0.0))


def test_command_times_out_in_simulated_time(rig):
    r = rig(command_timeout=0.1)  # 8 steps
    k0 = r.send_and_wait(0.01, 0.0, 0.0)
    r.spin_until_step(k0 + 12)
    expected = core_trajectory((0.0,) * 3,
                               lambda k: (0.01, 0.0, 0.0) if k0 < k <= k0 + 8 else (0.0,) * 3,
                               k0 + 12)
    got = r.received()
    for k in range(k0 + 1, k0 + 13):
        assert got[k] == expected[k], f'step {k}'
    assert got[k0 + 12] == got[k0 + 9]   # coasting: torque back to zero
    assert r.sim.simulator.command == (0.0, 0.0, 0.0)


def call(rig, future):
    assert spin_until(rig.executor, future.done)
    response = future.result()
    return response.results if hasattr(response, 'results') else response.result


def test_runtime_parameter_change_is_applied_or_refused_over_the_parameter_service(rig):
    r = rig(command_timeout=0.0)
    client = AsyncParameterClient(r.probe.node, 'attitude_sim')
    assert spin_until(r.executor, client.services_are_ready)

    [ok] = call(r, client.set_parameters([Parameter('max_torque', value=[0.05, 0.05, 0.05])]))
    assert ok.successful
    assert r.sim.simulator.params.max_torque == (0.05, 0.05, 0.05)
    k0 = r.send_and_wait(1.0, 0.0, 0.0)
    r.spin_until_step(k0 + 1)
    assert r.received()[k0 + 1][0] == pytest.approx(0.05 * 0.0125 / 0.002, rel=1e-12)

    before = r.sim.simulator.params
    [refused] = call(r, client.set_parameters([Parameter('inertia', value=[1.0, 1.0, 3.0])]))
    assert not refused.successful and 'triangle inequality' in refused.reason
    [read_only] = call(r, client.set_parameters([Parameter('step_size', value=0.01)]))
    assert not read_only.successful
    [typed] = call(r, client.set_parameters([Parameter('command_timeout', value=1)]))
    assert not typed.successful
    # An atomic set with one bad value changes none of them.
    atomic = call(r, client.set_parameters_atomically([
        Parameter('max_torque', value=[0.01, 0.01, 0.01]),
        Parameter('max_angular_velocity', value=[0.0, 30.0, 30.0])]))
    assert not atomic.successful and 'max_angular_velocity' in atomic.reason
    assert r.sim.simulator.params == before
    assert list(r.sim.get_parameter('max_torque').value) == [0.05, 0.05, 0.05]
    assert list(r.sim.get_parameter('inertia').value) == [0.002, 0.002, 0.004]


def test_declared_parameters_carry_descriptions_with_units(rig):
    r = rig()
    for spec in params.PARAMETERS:
        descriptor = r.sim.describe_parameter(spec.name)
        assert descriptor.description == spec.description
        assert descriptor.read_only == spec.read_only
    assert r.sim.describe_parameter('step_size').floating_point_range[0].to_value == 0.1


def test_invalid_start_up_parameter_is_a_clear_error(context, namespace):
    from quad_attitude_sim.ros.attitude_sim import StartupError
    with pytest.raises(StartupError, match="'inertia'.*triangle inequality"):
        AttitudeSim(context=context, namespace=namespace,
                    parameter_overrides=[Parameter('inertia', value=[1.0, 1.0, 3.0])])
