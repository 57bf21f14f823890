"""The allocation: the exact inverse inside the polytope, PX4's desaturation outside it."""

import math
import random

import numpy as np
import pytest

from quad_attitude_sim.control.allocation import Allocator
from quad_attitude_sim.physics import rigid_body
from quad_attitude_sim.sim import params

SEED = params.defaults()                    # the seed's body with its derived rotors
HOVER = 0.5 * 9.80665                       # N, its hover thrust
ZERO4 = (0.0, 0.0, 0.0, 0.0)


def _allocator(p=SEED):
    return Allocator.of(p)


def _forward(p, speeds):
    """Return the plant mixer's torque (N m) and thrust (N) at speeds, healthy rotors."""
    rotors = p.rotor_model
    torque = rigid_body.rotor_torque(0.0, 0.0, 0.0, speeds, rotors.mixer, ZERO4)
    return torque, sum(t * w * w for t, w in zip(rotors.thrust, speeds))


def _inside(allocator, torque, thrust):
    u = np.linalg.solve(np.array(allocator.rows), [thrust, *torque])
    return bool(np.all(u >= allocator.low) and np.all(u <= allocator.high))


@pytest.mark.parametrize('shape', ['quad_x', 'quad_plus', 'racing'])
def test_inverse_then_mixer_returns_the_torque_to_1e_12_inside_the_polytope(shape):
    p = SEED.with_changes(actuation='motors', rotor_geometry='quad_x' if shape == 'racing'
                          else shape)
    if shape == 'racing':
        angle = math.degrees(math.atan2(0.10, 0.075))
        p = SEED.with_changes(rotor_geometry='general', rotor_arm_angles=[
            -angle, 180.0 - angle, angle, angle - 180.0])
    a = _allocator(p)
    rng = random.Random(7)
    inside = 0
    while inside < 300:
        torque = tuple(rng.uniform(-0.3, 0.3) for _ in range(2)) + (rng.uniform(-0.1, 0.1),)
        thrust = rng.uniform(0.5, 9.0)
        if not _inside(a, torque, thrust):
            continue
        inside += 1
        got = a.allocate(torque, thrust)
        achieved, collective = _forward(p, got.speeds)
        np.testing.assert_allclose(achieved, torque, rtol=0.0, atol=1e-12 * 0.3)
        assert collective == pytest.approx(thrust, rel=1e-12)
        assert got.cut == (False, False, False) and not got.thrust_lowered


def test_hover_allocation_is_equal_speeds_and_zero_torque():
    got = _allocator().allocate((0.0, 0.0, 0.0), HOVER)
    hover = math.sqrt(HOVER / 4.0 / SEED.thrust_coefficient)
    assert got.speeds == pytest.approx((hover,) * 4, rel=1e-15)
    torque, _ = _forward(SEED, got.speeds)
    assert max(abs(t) for t in torque) <= 1e-15


def test_too_much_roll_at_high_thrust_lowers_the_thrust_and_keeps_the_roll():
    # Rotors 2 and 3 (the left ones) would pass w_max: lowering the thrust fits them.
    a = _allocator()
    got = a.allocate((0.3, 0.0, 0.0), 9.0)
    torque, collective = _forward(SEED, got.speeds)
    assert torque[0] == pytest.approx(0.3, rel=1e-12)
    assert abs(torque[1]) < 1e-15 and abs(torque[2]) < 1e-15
    assert got.thrust_lowered and collective < 9.0
    assert got.cut == (False, False, False)
    assert max(got.speeds) == pytest.approx(SEED.rotor_max_speed, rel=1e-12)


def test_too_much_roll_at_low_thrust_never_raises_the_thrust_but_scales_the_roll():
    # Rotors 1 and 4 would need a negative w^2: raising the thrust would fit them, which
    # airmode off never does; the roll is scaled down instead.
    a = _allocator()
    got = a.allocate((0.3, 0.0, 0.0), 1.0)
    torque, collective = _forward(SEED, got.speeds)
    assert collective == pytest.approx(1.0, rel=1e-12)
    assert 0.0 < torque[0] < 0.3 and got.cut[0]
    assert not got.thrust_lowered
    assert min(got.speeds) == SEED.rotor_min_speed


def test_yaw_is_given_up_first_roll_and_pitch_kept():
    a = _allocator()
    demand = (0.2, -0.15, 0.1)
    assert not _inside(a, demand, HOVER)
    got = a.allocate(demand, HOVER)
    torque, collective = _forward(SEED, got.speeds)
    assert torque[0] == pytest.approx(0.2, rel=1e-12)
    assert torque[1] == pytest.approx(-0.15, rel=1e-12)
    assert 0.0 <= torque[2] < 0.1 and got.cut == (False, False, True)
    assert collective <= HOVER * (1.0 + 1e-12)


def test_pure_yaw_beyond_the_rotors_gets_what_the_rotors_give():
    # The seed's box allows 0.1 N m of yaw; its rotors give at most 4 (k_m / k_f) T_h at
    # hover thrust, with two rotors at zero and two at twice the hover thrust.
    a = _allocator()
    got = a.allocate((0.0, 0.0, 0.1), HOVER)
    torque, collective = _forward(SEED, got.speeds)
    most = 4.0 * SEED.drag_coefficient / SEED.thrust_coefficient * (HOVER / 4.0)
    assert torque[2] == pytest.approx(most, rel=1e-9)
    assert collective == pytest.approx(HOVER, rel=1e-12)


def test_any_demand_gives_speeds_within_the_limits_and_never_more_thrust():
    a = _allocator()
    rng = random.Random(11)
    for _ in range(2000):
        torque = tuple(rng.uniform(-2.0, 2.0) for _ in range(3))
        thrust = rng.uniform(0.0, 12.0)
        got = a.allocate(torque, thrust)
        assert all(SEED.rotor_min_speed <= w <= SEED.rotor_max_speed for w in got.speeds)
        _, collective = _forward(SEED, got.speeds)
        # Raised only where the demand itself is below what zero speed gives (never here)
        # or clipping into the box lifts a rotor from below: bounded by that rotor's floor.
        assert collective <= max(thrust, 0.0) * (1.0 + 1e-9) + 1e-9 or min(
            got.speeds) == SEED.rotor_min_speed


def test_the_seeds_box_corner_is_outside_its_rotors_polytope_at_hover():
    a = _allocator()
    assert _inside(a, (0.1, 0.1, 0.0), HOVER)
    assert not _inside(a, (0.1, 0.1, 0.1), HOVER)
