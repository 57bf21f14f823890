"""The rotor studies: the polytope against the box, saturation in the loop, the faults."""

import math

import numpy as np
import pytest
from quad_attitude_sim.cli import study
from quad_attitude_sim.control.allocation import Allocator
from quad_attitude_sim.sim import params

SEED = params.defaults()
HOVER = 0.5 * 9.80665            # N: the seed body's derived rotors, 0.5 kg
KAPPA = SEED.drag_coefficient / SEED.thrust_coefficient


def setup(tmp_path, **changes):
    return study.Setup(out=str(tmp_path), **changes)


def test_authority_of_the_seeds_rotors_is_the_closed_form_of_a_quad_x(tmp_path):
    r = study.authority(setup(tmp_path))
    # Quad X with thrust-to-weight 2: at hover each rotor can go from 0 to twice T_h / 4,
    # so roll and pitch reach 4 (L / sqrt 2) (T_h / 4) and yaw 4 kappa (T_h / 4).
    arm = SEED.rotor_arm_length / math.sqrt(2.0)
    roll, yaw = r.numbers['single_axis']['x'], r.numbers['single_axis']['z']
    assert roll == pytest.approx((arm * HOVER,) * 2, rel=1e-12)
    assert yaw == pytest.approx((KAPPA * HOVER,) * 2, rel=1e-12)
    assert r.numbers['box_corners_inside'] == 0
    assert any('beyond the rotors' in line and 'tau_z' in line for line in r.summary)
    names = {p.rsplit('/', 1)[-1] for p in r.figures}
    assert names == {'rotors_numbering.png', 'authority_polytope.png'}


def test_every_point_of_the_drawn_polytope_is_on_its_boundary(tmp_path):
    study.authority(setup(tmp_path))
    data = np.genfromtxt(tmp_path / 'authority_polytope.csv', delimiter=',', names=True,
                         dtype=None, encoding=None)
    a = Allocator.of(SEED)
    for plane, thrust, x, y in data[::37]:
        axes = ['xyz'.index(c) for c in plane]
        point = [0.0, 0.0, 0.0]
        point[axes[0]], point[axes[1]] = x, y
        u = np.linalg.solve(np.array(a.rows), [thrust, *point])
        # On the boundary: inside the box of w^2, with some rotor at a limit.
        assert np.all(u >= a.low - 1e-6 * a.high) and np.all(u <= a.high * (1 + 1e-9))
        assert np.isclose(u, a.low, atol=1e-6 * a.high).any() or np.isclose(
            u, a.high, rtol=1e-9).any()


def test_motor_saturation_steps_reach_30_degrees_and_yaw_is_what_the_rotors_give(tmp_path):
    r = study.motor_saturation(setup(tmp_path))
    for row in r.numbers['rotors']:
        assert row['reached'] and abs(row['steady_state_error']) < math.radians(2.0)
    line = [s for s in r.summary if 'largest yaw demand' in s][0]
    given = float(line.split('given ')[1].split(' N m')[0])
    assert given <= KAPPA * HOVER * (1.0 + 1e-9) < 0.1


def test_faults_weak_motor_is_held_and_a_lost_motor_leaves_the_closed_form_yaw(tmp_path):
    r = study.faults(setup(tmp_path))
    assert r.numbers['healthy']['peak_tilt_deg'] < 1e-9
    assert r.numbers['motor 3 at 50 %']['final_tilt_deg'] < 10.0
    # Rotor 3 (a CW rotor) lost: holding roll and pitch stops its diagonal partner 4, and
    # the CCW pair carries all the thrust: tau_z = -kappa T_hover, nothing cancels it.
    assert r.numbers['lost_motor_yaw_torque'] == pytest.approx(-KAPPA * HOVER, rel=1e-12)
    assert any('cannot hold yaw' in line for line in r.summary)


def test_rotor_studies_run_on_a_preset_from_its_params_files(tmp_path):
    import os
    vehicles = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'config', 'vehicles')
    path = os.path.join(vehicles, 'frame_450.yaml')
    assert study.main(['authority', '--params', path, '--controller', path, '--out',
                       str(tmp_path), '--quiet']) == 0
    assert (tmp_path / 'authority_polytope.png').exists()
