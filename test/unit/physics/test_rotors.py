"""The rotors inside the one RK4 step: their torque, their speed lag, their gyroscopic torque."""

import math
import random

import numpy as np
from quad_attitude_sim.physics import rigid_body

H = 0.0125
J = rigid_body.principal((0.002, 0.002, 0.004))
ZERO4 = (0.0, 0.0, 0.0, 0.0)


def _mixer(rng):
    return tuple(tuple(rng.uniform(-1e-6, 1e-6) for _ in range(4)) for _ in range(3))


def test_rotor_torque_is_the_mixer_times_the_squared_speeds():
    rng = random.Random(4)
    for _ in range(1000):
        mixer = _mixer(rng)
        speeds = tuple(rng.uniform(0.0, 2500.0) for _ in range(4))
        got = rigid_body.rotor_torque(0.0, 0.0, 0.0, speeds, mixer, ZERO4)
        expected = np.array(mixer) @ (np.array(speeds) ** 2)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.abs(
            np.array(mixer)).sum() * max(speeds) ** 2)


def test_gyroscopic_torque_is_minus_omega_cross_the_rotors_momentum():
    rng = random.Random(5)
    for _ in range(200):
        omega = tuple(rng.uniform(-5.0, 5.0) for _ in range(3))
        speeds = tuple(rng.uniform(0.0, 2500.0) for _ in range(4))
        spin = tuple(rng.choice((-1.0, 1.0)) * 3e-6 for _ in range(4))
        got = rigid_body.rotor_torque(*omega, speeds, ((0.0,) * 4,) * 3, spin)
        momentum = np.array([0.0, 0.0, np.dot(spin, speeds)])
        np.testing.assert_allclose(got, -np.cross(omega, momentum), rtol=1e-12, atol=1e-15)


def _rotor_step(speeds, commands, time_constants, steps, omega=(0.0, 0.0, 0.0)):
    rotors = (speeds, commands, time_constants, ((0.0,) * 4,) * 3, ZERO4, (0.0, 0.0, 0.0))
    for _ in range(steps):
        omega, _, _, rotors = rigid_body.step_body(omega, None, ((0.0,) * 3,) * 3, H, J,
                                                   None, None, rotors)
    return rotors[0], omega


def test_rotor_speeds_follow_rk4_on_the_linear_lag_in_closed_form():
    # RK4 on w' = (w_c - w) / T is w_n = w_c + (w_0 - w_c) R(-h/T)^n, R(z) = 1 + z + z^2/2 +
    # z^3/6 + z^4/24, to rounding.
    start, target = (300.0, 1200.0, 50.0, 2000.0), (1500.0, 400.0, 50.0, 0.0)
    constants = (0.02, 0.072, 0.15, 0.01)
    for n in (1, 10, 80):
        speeds, _ = _rotor_step(start, target, constants, n)
        for w, w0, wc, tc in zip(speeds, start, target, constants):
            z = -H / tc
            r = 1 + z + z * z / 2 + z ** 3 / 6 + z ** 4 / 24
            closed = wc + (w0 - wc) * r ** n
            assert math.isclose(w, closed, rel_tol=1e-12, abs_tol=1e-12 * abs(w0 - wc)), n


def test_rk4_on_the_lag_stays_within_its_gap_to_the_exponential():
    # One step's gap to exp(-h/T) is about (h/T)^5 / 120 of the distance to go.
    tc = 0.072
    speeds, _ = _rotor_step((0.0,) * 4, (1000.0,) * 4, (tc,) * 4, 1)
    exact = 1000.0 * (1.0 - math.exp(-H / tc))
    gap = abs(speeds[0] - exact) / 1000.0
    assert gap <= 1.2 * (H / tc) ** 5 / 120 and gap >= 0.8 * (H / tc) ** 5 / 120


def test_balanced_rotors_give_no_torque_and_the_body_stays_at_rest():
    # A symmetric quad: thrusts cancel in roll and pitch, drag torques in yaw.
    kf, km, arm = 1e-6, 1e-8, 0.1
    positions = ((arm, -arm), (-arm, arm), (arm, arm), (-arm, -arm))
    spins = (1.0, 1.0, -1.0, -1.0)
    mixer = (tuple(y * kf for _, y in positions), tuple(-x * kf for x, _ in positions),
             tuple(-s * km for s in spins))
    hover = (800.0,) * 4
    assert rigid_body.rotor_torque(0.0, 0.0, 0.0, hover, mixer, ZERO4) == (0.0, 0.0, 0.0)
    rotors = (hover, hover, (0.05,) * 4, mixer, ZERO4, (0.0, 0.0, 0.0))
    omega, _, _, rotors = rigid_body.step_body((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (
        (0.0,) * 3,) * 3, H, J, None, None, rotors)
    assert omega == (0.0, 0.0, 0.0) and rotors[0] == hover
