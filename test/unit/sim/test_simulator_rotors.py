"""Simulator with actuation motors: the rotor lag, the mixer, bad commands and the faults."""

import math

import numpy as np
import pytest

from quad_attitude_sim.physics import quaternion, rigid_body
from quad_attitude_sim.sim import params, plant
from quad_attitude_sim.sim.simulator import Simulator

H = 0.0125
MOTORS = params.defaults().with_changes(actuation='motors', command_timeout=0.0)
HOVER = math.sqrt(0.5 * 9.80665 / 4.0 / MOTORS.thrust_coefficient)   # rad/s
ZERO4 = (0.0, 0.0, 0.0, 0.0)


def _r(z):
    return 1.0 + z + z * z / 2.0 + z ** 3 / 6.0 + z ** 4 / 24.0


def test_torque_mode_results_carry_no_rotors():
    r = Simulator(params.defaults()).step()
    assert (r.rotor_speeds, r.thrust, r.imu_dropped) == ((), 0.0, False)


def test_each_rotor_follows_rk4_on_its_lag_with_the_constant_of_its_direction():
    # Rotors 1 and 2 spin up (T_up), 3 and 4 spin down (T_down); RK4 on the linear lag
    # never overshoots for h / T <= 2, so each keeps its constant: the closed form
    # w_n = w_c + (w_0 - w_c) R(-h/T)^n holds to rounding.
    start = (100.0, 300.0, 900.0, 800.0)
    target = (700.0, 650.0, 200.0, 0.0)
    sim = Simulator(MOTORS.with_changes(initial_rotor_speeds=list(start)))
    sim.command_motors(target)
    up, down = MOTORS.rotor_time_constant_up, MOTORS.rotor_time_constant_down
    for n in range(1, 41):
        speeds = sim.step().rotor_speeds
        for w, w0, wc, tc in zip(speeds, start, target, (up, up, down, down)):
            closed = wc + (w0 - wc) * _r(-H / tc) ** n
            assert math.isclose(w, closed, rel_tol=1e-12, abs_tol=1e-12 * abs(w0 - wc)), n


def test_the_time_constant_is_picked_once_per_step_from_the_sign_of_the_gap():
    assert plant.rotor_time_constants((1.0, 2.0, 3.0, 3.0), (2.0, 1.0, 3.0, 4.0), 0.01,
                                      0.02) == (0.01, 0.02, 0.02, 0.01)


def test_hover_commands_from_hover_speeds_keep_the_body_at_rest_exactly():
    sim = Simulator(MOTORS.with_changes(initial_rotor_speeds=[HOVER] * 4))
    sim.command_motors([HOVER] * 4)
    for _ in range(200):
        r = sim.step()
    assert r.angular_velocity == (0.0, 0.0, 0.0)
    assert r.orientation == (0.0, 0.0, 0.0, 1.0)
    assert r.applied_torque == (0.0, 0.0, 0.0)
    assert r.thrust == pytest.approx(0.5 * 9.80665, rel=1e-15)


def test_applied_torque_is_the_mixer_at_the_new_speeds():
    sim = Simulator(MOTORS.with_changes(initial_rotor_speeds=[HOVER] * 4))
    sim.command_motors([HOVER * 1.1, HOVER, HOVER * 0.9, HOVER])
    r = sim.step()
    expected = rigid_body.rotor_torque(*r.angular_velocity, r.rotor_speeds,
                                       MOTORS.rotor_model.mixer, ZERO4)
    assert r.applied_torque == expected
    # The body turns the way the mixer says: rotor 1 up gives negative roll, pitch, yaw.
    assert r.applied_torque[0] < 0.0 and r.applied_torque[1] < 0.0


def test_bad_motor_commands_are_refused_and_the_held_ones_stay():
    sim = Simulator(MOTORS)
    sim.command_motors([400.0, 410.0, 420.0, 430.0])
    for bad, why in (([1.0, 2.0, 3.0], '4 rotor speeds'), ([1.0, math.nan, 3.0, 4.0], 'finite'),
                     ([1.0, -2.0, 3.0, 4.0], '>= 0'), (['a', 1, 2, 3], '4 numbers')):
        with pytest.raises(ValueError, match=why):
            sim.command_motors(bad)
        assert sim.command == (400.0, 410.0, 420.0, 430.0)
    with pytest.raises(ValueError, match='command_motors'):
        sim.command_torque((0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match="need actuation 'motors'"):
        Simulator(params.defaults()).command_motors([1.0] * 4)


def test_commands_are_clamped_to_the_speed_range_and_flagged_saturated():
    sim = Simulator(MOTORS.with_changes(rotor_min_speed=100.0))
    sim.command_motors([50.0, 500.0, 5000.0, 100.0])
    r = sim.step()
    assert r.saturated
    assert sim._motor_commands == (100.0, 500.0, 1000.0, 100.0)
    sim.command_motors([150.0, 500.0, 999.0, 100.0])
    assert not sim.step().saturated


def test_an_expired_command_idles_the_motors():
    sim = Simulator(MOTORS.with_changes(command_timeout=0.05, rotor_min_speed=50.0))
    sim.command_motors([600.0] * 4)
    expired = [sim.step().command_expired for _ in range(6)]
    assert expired == [False, False, False, False, True, False]
    assert sim._motor_commands == (50.0,) * 4


def test_the_gyroscopic_torque_is_minus_omega_cross_the_rotors_momentum():
    p = MOTORS.with_changes(rotor_inertia=3e-5, initial_rotor_speeds=[HOVER, HOVER, 0.0, 0.0],
                            initial_angular_velocity=[1.0, -0.5, 0.0])
    sim = Simulator(p)
    sim.command_motors([HOVER, HOVER, 0.0, 0.0])
    r = sim.current_result()
    spin = 3e-5 * (r.rotor_speeds[0] + r.rotor_speeds[1])    # rotors 1, 2: CCW
    mixer_part = rigid_body.rotor_torque(0.0, 0.0, 0.0, r.rotor_speeds, p.rotor_model.mixer,
                                         ZERO4)
    expected = np.array(mixer_part) - np.cross([1.0, -0.5, 0.0], [0.0, 0.0, spin])
    np.testing.assert_allclose(r.applied_torque, expected, rtol=1e-14, atol=1e-18)


def test_motor_efficiency_scales_its_rotor_in_the_mixer_at_runtime():
    sim = Simulator(MOTORS.with_changes(initial_rotor_speeds=[HOVER] * 4))
    sim.command_motors([HOVER] * 4)
    sim.params = sim.params.with_changes(motor_efficiency=[1.0, 1.0, 0.5, 1.0])
    r = sim.step()
    rows = sim.params.rotor_model.mixer
    assert rows[0][2] == 0.5 * MOTORS.rotor_model.mixer[0][2]
    assert r.applied_torque == rigid_body.rotor_torque(*r.angular_velocity, r.rotor_speeds,
                                                       rows, ZERO4)
    # Rotor 3 (front left, CW) weak: the body rolls left side down, noses down, and yaws
    # clockwise (the CCW rotors' drag wins).
    assert r.applied_torque[0] < 0.0 and r.applied_torque[1] > 0.0 and r.applied_torque[2] < 0.0
    assert r.thrust == pytest.approx(0.5 * 9.80665 * 0.875, rel=1e-14)


def test_a_stuck_gyro_axis_holds_its_reading_from_when_it_stuck():
    sim = Simulator(MOTORS)
    sim.command_motors([HOVER * 1.05, HOVER, HOVER, HOVER])
    for _ in range(20):
        sim.step()
    stuck_at = sim.measured_angular_velocity
    sim.params = sim.params.with_changes(gyro_stuck_axes='y')
    for _ in range(20):
        r = sim.step()
        assert r.measured_angular_velocity[1] == stuck_at[1]
        assert r.measured_angular_velocity[0] == r.angular_velocity[0]
        assert r.measured_angular_velocity[2] == r.angular_velocity[2]
    assert r.angular_velocity[1] != stuck_at[1]
    assert sim.current_result().measured_angular_velocity[1] == stuck_at[1]
    sim.params = sim.params.with_changes(gyro_stuck_axes='')
    r = sim.step()
    assert r.measured_angular_velocity == r.angular_velocity


def test_an_imu_dropout_marks_its_steps_and_ends_by_itself_or_when_set_to_zero():
    sim = Simulator(params.defaults())
    for _ in range(3):
        assert not sim.step().imu_dropped
    sim.params = sim.params.with_changes(imu_dropout=0.1)     # 8 steps of 12.5 ms
    dropped = [sim.step().imu_dropped for _ in range(10)]
    assert dropped == [True] * 8 + [False] * 2
    sim.params = sim.params.with_changes(imu_dropout=0.0)
    sim.params = sim.params.with_changes(imu_dropout=1.0)
    assert sim.step().imu_dropped
    sim.params = sim.params.with_changes(imu_dropout=0.0)
    assert not sim.step().imu_dropped


def test_reset_starts_the_rotors_and_the_faults_again_from_the_parameters():
    p = MOTORS.with_changes(initial_rotor_speeds=[10.0, 20.0, 30.0, 40.0], imu_dropout=0.025,
                            gyro_stuck_axes='x', initial_angular_velocity=[0.5, 0.0, 0.0])
    sim = Simulator(p)
    sim.command_motors([HOVER] * 4)
    first = [sim.step() for _ in range(5)]
    sim.reset()
    assert sim.rotor_speeds == (10.0, 20.0, 30.0, 40.0)
    assert sim.command == (0.0,) * 4
    sim.command_motors([HOVER] * 4)
    again = [sim.step() for _ in range(5)]
    assert first == again
    assert [r.imu_dropped for r in first] == [True, True, False, False, False]
    assert all(r.measured_angular_velocity[0] == 0.5 for r in first)


def test_a_motors_run_is_deterministic_and_its_attitude_stays_unit():
    def run():
        sim = Simulator(MOTORS.with_changes(rotor_inertia=1e-5))
        out = []
        for k in range(300):
            sim.command_motors([HOVER + 30.0 * math.sin(0.1 * k + i) for i in range(4)])
            out.append(sim.step())
        return out
    a, b = run(), run()
    assert a == b
    assert abs(math.hypot(*a[-1].orientation) - 1.0) < 1e-15
    assert quaternion.rotation_angle(a[-1].orientation, (0.0, 0.0, 0.0, 1.0)) > 0.01
