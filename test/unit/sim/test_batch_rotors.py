"""The batch plant with rotors: each vehicle bit for bit a Simulator in motors mode."""

import numpy as np
import pytest
from quad_attitude_sim.sim import params
from quad_attitude_sim.sim.batch import BatchPlant
from quad_attitude_sim.sim.simulator import Simulator
from test_batch import assert_same

GEOMETRIES = ('quad_x', 'quad_plus', 'general')


def motor_vehicles(n, seed, **shared):
    """Return n motors-mode parameter sets, each its own body, rotors, faults and state."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        inertia = np.array([0.0022, 0.0025, 0.0035]) * rng.uniform(0.9, 1.1)
        angles = np.array([-45.0, 135.0, 45.0, -135.0]) + rng.uniform(-10.0, 10.0, 4)
        out.append(params.validate({
            'actuation': 'motors', 'command_timeout': 0.0,
            'inertia': list(inertia),
            'max_angular_velocity': list(rng.uniform(20.0, 30.0, 3)),
            'initial_angular_velocity': list(rng.uniform(-5.0, 5.0, 3)),
            'initial_orientation': list(rng.normal(size=4)),
            'rotor_geometry': GEOMETRIES[i % 3],
            'rotor_arm_length': float(rng.uniform(0.1, 0.2)),
            'rotor_arm_angles': list(angles),
            'rotor_arm_lengths': list(rng.uniform(0.1, 0.2, 4)),
            'thrust_coefficient': float(rng.uniform(2e-6, 3e-6)),
            'drag_coefficient': float(rng.uniform(3e-8, 5e-8)),
            'rotor_min_speed': float(rng.uniform(0.0, 100.0)),
            'rotor_max_speed': float(rng.uniform(900.0, 1100.0)),
            'rotor_time_constant_up': float(rng.uniform(0.01, 0.03)),
            'rotor_time_constant_down': float(rng.uniform(0.02, 0.05)),
            'rotor_inertia': float(rng.uniform(0.0, 5e-5)),
            'initial_rotor_speeds': list(rng.uniform(0.0, 900.0, 4)),
            'motor_efficiency': list(np.where(rng.uniform(size=4) < 0.3,
                                              rng.uniform(0.0, 1.0, 4), 1.0)),
            **shared}))
    return out


def assert_rotors_same(out, results):
    for i, r in enumerate(results):
        assert tuple(out.rotor_speeds[:, i]) == r.rotor_speeds, i
        assert out.thrust[i] == r.thrust, i


@pytest.mark.parametrize('products', [None, [0.0002, 0.0001, -0.0001]])
def test_each_vehicle_with_rotors_is_a_simulator_in_motors_mode_bit_for_bit(products):
    n, steps = 15, 150
    shared = {} if products is None else {'inertia_products': products}
    sets = motor_vehicles(n, 5, **shared)
    plant = BatchPlant(sets)
    sims = [Simulator(p) for p in sets]
    rng = np.random.default_rng(6)
    saturated = 0
    for k in range(steps):
        command = rng.uniform(-50.0, 1200.0, (4, n)).clip(0.0)
        disturbance = rng.uniform(-0.02, 0.02, (3, n)) if k % 3 else np.zeros((3, n))
        results = []
        for i, sim in enumerate(sims):
            sim.command_motors(command[:, i])
            sim.apply_disturbance(disturbance[:, i])
            results.append(sim.step())
        out = plant.step(command, disturbance)
        assert_same(out, results, plant)
        assert_rotors_same(out, results)
        saturated += out.saturated.sum()
    assert saturated > 0
    plant.reset([1, 4])
    for i in (1, 4):
        sims[i].reset()
    command = rng.uniform(0.0, 1000.0, (4, n))
    results = []
    for i, sim in enumerate(sims):
        sim.command_motors(command[:, i])
        sim.apply_disturbance((0.0, 0.0, 0.0))
        results.append(sim.step())
    out = plant.step(command)
    assert_same(out, results, plant)
    assert_rotors_same(out, results)


def test_a_diverging_vehicle_with_rotors_is_held_as_a_simulator_holds_it():
    sets = motor_vehicles(3, 7)
    sets[1] = sets[1].with_changes(initial_angular_velocity=[1e200, 1e200, 0.0],
                                   max_angular_velocity=[1e300] * 3)
    plant = BatchPlant(sets)
    sims = [Simulator(p) for p in sets]
    command = np.full((4, 3), 600.0)
    for _ in range(4):
        results = []
        for i, sim in enumerate(sims):
            sim.command_motors(command[:, i])
            results.append(sim.step())
        out = plant.step(command)
        assert_same(out, results, plant)
        assert_rotors_same(out, results)
    assert out.diverged.tolist() == [False, True, False]


def test_a_batch_refuses_mixed_actuation_and_torque_rows_for_rotors():
    motors = motor_vehicles(2, 8)
    with pytest.raises(ValueError, match='vehicle 1: actuation'):
        BatchPlant([motors[0], params.defaults()])
    with pytest.raises(ValueError, match=r'shape \(4, 2\)'):
        BatchPlant(motors).step(np.zeros((3, 2)))
    plant = BatchPlant([params.defaults()])
    assert plant.step(np.zeros((3, 1))).rotor_speeds is None


# The fleet with rotors ---------------------------------------------------------------------

def test_each_fleet_vehicle_with_rotors_is_a_simulator_with_the_watchdog_bit_for_bit():
    from quad_attitude_sim.sim import fleet as core_fleet
    fleet_params = core_fleet.validate_fleet({
        'vehicle_count': 3, 'actuation': 'motors', 'rotor_min_speed': 80.0,
        'motor_efficiency': [1.0, 0.7, 1.0, 1.0], 'rotor_inertia': 2e-5,
        'gyro_noise_density': 0.002, 'noise_seed': 3,
        'uav1.inertia': [0.003, 0.0025, 0.005], 'uav2.initial_angular_velocity': [1.0, 0.0, 0.0]})
    fleet = core_fleet.Fleet(fleet_params)
    sims = [Simulator(p.with_changes(noise_seed=p.noise_seed + i))
            for i, p in enumerate(fleet_params.vehicles)]
    rng = np.random.default_rng(9)
    for k in range(100):
        for i in range(3):
            # Vehicle 2 gets no command after step 10: it expires 40 steps later (idle).
            if k % 7 == i and (i != 2 or k <= 10):
                speeds = rng.uniform(0.0, 1100.0, 4)
                fleet.command_motors(i, speeds)
                sims[i].command_motors(speeds)
        got = fleet.step()
        for i, sim in enumerate(sims):
            want = sim.step()
            p = got.plant
            assert tuple(p.angular_velocity[:, i]) == want.angular_velocity, (k, i)
            assert tuple(p.applied_torque[:, i]) == want.applied_torque, (k, i)
            assert tuple(p.rotor_speeds[:, i]) == want.rotor_speeds, (k, i)
            assert p.thrust[i] == want.thrust, (k, i)
            assert bool(got.command_expired[i]) == want.command_expired, (k, i)
            assert tuple(got.measured_angular_velocity[:, i]) == \
                want.measured_angular_velocity, (k, i)
    assert sims[2].command == (80.0,) * 4 and sims[2].command_time_ns is None
    assert tuple(fleet.command[:, 2]) == (80.0,) * 4
    with pytest.raises(ValueError, match='finite'):
        fleet.command_motors(0, [1.0, float('nan'), 1.0, 1.0])
    with pytest.raises(ValueError, match='command_motors'):
        fleet.command_torque(0, (0.0, 0.0, 0.0))


def test_a_fleet_takes_the_sensor_faults_of_attitude_sim_and_refuses_bad_ones():
    # Every vehicle's own (test_fleet_per_vehicle) and the fleet's, by attitude_sim's rules.
    from quad_attitude_sim.sim import fleet as core_fleet
    from quad_attitude_sim.sim.params import ParameterError
    for name, value in (('gyro_stuck_axes', 'x'), ('imu_dropout', 0.1)):
        core_fleet.validate_fleet({name: value})
    for name, value in (('gyro_stuck_axes', 'w'), ('imu_dropout', -0.1)):
        with pytest.raises(ParameterError, match=name):
            core_fleet.validate_fleet({name: value})
