"""
A fleet vehicle's own sensor figures and faults (quad_attitude_sim.sim.fleet), free of ROS.

Vehicle i with ``<name>.`` overrides of the IMU's sensors (each sensor's own parameter
section) and of the faults must be, bit for bit, a Simulator of those parameters and its
seed: every reading and variance at every step, through runtime changes, a vehicle's
reset and a FaultSchedule applied to one vehicle as the closed loop applies it.
"""

import numpy as np
import pytest
from quad_attitude_sim.sim import fleet as core_fleet
from quad_attitude_sim.sim import profiles
from quad_attitude_sim.sim.params import ParameterError
from quad_attitude_sim.sim.sensors import SENSORS
from quad_attitude_sim.sim.simulator import Simulator

SEED = 11
H_NS = 12_500_000


def _simulators(params):
    return [Simulator(p.with_changes(noise_seed=SEED + i)) for i, p in
            enumerate(params.vehicles)]


def _compare(got, i, want, k):
    assert tuple(got.plant.angular_velocity[:, i]) == want.angular_velocity, (k, i)
    assert tuple(got.measured_angular_velocity[:, i]) == want.measured_angular_velocity, (k, i)
    gyro, accelerometer, magnetometer = got.variances(i)
    assert gyro == want.gyro_variance, (k, i)
    assert bool(got.imu_dropped[i]) == want.imu_dropped, (k, i)
    if want.measured_specific_force is None:
        return False
    assert tuple(got.measured_specific_force[:, i]) == want.measured_specific_force, (k, i)
    assert tuple(got.measured_magnetic_field[:, i]) == want.measured_magnetic_field, (k, i)
    assert accelerometer == want.accelerometer_variance, (k, i)
    assert magnetometer == want.magnetometer_variance, (k, i)
    return True


def test_every_imu_sensor_parameter_is_a_vehicle_override():
    for sensor in SENSORS:
        if getattr(sensor, 'IMU', False):
            for spec in sensor.Params.SPECS:
                assert spec.name in core_fleet.OVERRIDES
    for fault in profiles.FAULTS:
        assert fault in core_fleet.OVERRIDES


def test_each_vehicle_its_own_sensor_figures_is_bit_for_bit_a_simulator():
    params = core_fleet.validate_fleet({
        'vehicle_count': 3, 'noise_seed': SEED, 'publish_decimation': 2,
        'uav1.initial_angular_velocity': [1.0, -2.0, 0.5],
        'uav0.gyro_noise_density': 0.003, 'uav0.gyro_bias_random_walk': 0.0005,
        'uav0.gyro_bias': [0.01, 0.0, -0.02],
        'uav1.gyro_bias': [0.0, 0.02, 0.0],
        'uav1.accelerometer_noise_density': 4e-3, 'uav1.accelerometer_bias_random_walk': 6e-3,
        'uav1.accelerometer_bias': [0.1, 0.0, 0.0], 'uav1.imu_offset': [0.02, 0.0, -0.01],
        'uav1.gravity': 9.81, 'uav1.magnetometer_noise_density': 4e-8,
        'uav1.magnetometer_bias': [1e-6, 0.0, 0.0], 'uav1.magnetic_field': [2e-5, 0.0, -4e-5]})
    fleet = core_fleet.Fleet(params)
    sims = _simulators(params)
    sampled = [0, 0, 0]
    for k in range(60):
        if k == 3:
            for i, torque in ((0, (0.01, -0.02, 0.003)), (1, (0.02, 0.0, -0.01))):
                fleet.command_torque(i, torque)
                sims[i].command_torque(torque)
        if k == 21:
            # At runtime: uav2's gyro comes on, uav0's accelerometer too, uav1's gyro
            # walks; each at once for its own vehicle only.
            changes = {'gyro_noise_density': 0.002}, {'accelerometer_noise_density': 1e-3}, {
                'gyro_bias_random_walk': 0.001}
            fleet.params = fleet.params.with_changes(**{
                f'uav{i}.{key}': value for i, (key, value) in
                zip((2, 0, 1), (next(iter(c.items())) for c in changes))})
            for i, change in zip((2, 0, 1), changes):
                sims[i].params = sims[i].params.with_changes(**change)
        if k == 40:
            fleet.reset(1)
            sims[1].reset()
        got = fleet.step()
        for i, sim in enumerate(sims):
            sampled[i] += _compare(got, i, sim.step(), k)
    # The figures did what they are there for: noisy readings, uav2's only after k = 21.
    assert sampled[1] > 20 and sampled[0] > 10
    assert sims[2].measured_angular_velocity != sims[2].angular_velocity
    assert fleet.params.vehicles[2].gyro_noise_density == 0.002
    assert fleet.params.shared.gyro_noise_density == 0.0
    assert core_fleet.validate_fleet(fleet.params.as_dict()) == fleet.params


def _run_schedule(params, schedule, vehicle, steps, command):
    """Fly a FaultSchedule on one vehicle of the fleet and on its Simulator; compare."""
    fleet = core_fleet.Fleet(params)
    sims = _simulators(params)
    name = params.names[vehicle]
    state = {}
    dropped = stuck = 0
    for k in range(steps):
        if k == 0:
            for i, sim in enumerate(sims):
                command(fleet, sim, i)
        # As the closed loop: the faults at t_k, set before the step when they change.
        now = schedule(k * H_NS / 1e9)
        changes = {key: value for key, value in now.items() if state.get(key) != value}
        state = now
        if changes:
            fleet.params = fleet.params.with_changes(**{f'{name}.{key}': value
                                                        for key, value in changes.items()})
            sims[vehicle].params = sims[vehicle].params.with_changes(**changes)
        got = fleet.step()
        for i, sim in enumerate(sims):
            want = sim.step()
            _compare(got, i, want, k)
        dropped += bool(got.imu_dropped[vehicle])
        stuck += bool(fleet.params.vehicles[vehicle].gyro_stuck_axes)
        assert not got.imu_dropped[[i for i in range(fleet.n) if i != vehicle]].any()
    return fleet, sims, dropped, stuck


def test_a_fault_schedule_on_one_vehicle_is_bit_for_bit_a_simulator():
    schedule = profiles.FaultSchedule.from_dict({
        'gyro_stuck_axes': {'times': [0.1, 0.25, 0.4], 'values': ['y', 'xy', '']},
        'imu_dropout': {'times': [0.2, 0.5], 'values': [0.1, 0.05]}})
    params = core_fleet.validate_fleet({
        'vehicle_count': 3, 'noise_seed': SEED, 'gyro_noise_density': 0.003,
        'uav1.initial_angular_velocity': [0.5, -1.0, 0.2]})
    fleet, sims, dropped, stuck = _run_schedule(
        params, schedule, 1, 60,
        lambda fleet, sim, i: (fleet.command_torque(i, (0.01 * i, 0.02, -0.01)),
                               sim.command_torque((0.01 * i, 0.02, -0.01))))
    # The dropouts (0.1 s and 0.05 s at 80 Hz) and the stuck stretch were flown.
    assert dropped == 8 + 4 and stuck == 24


def test_a_motor_efficiency_on_one_vehicle_is_bit_for_bit_a_simulator():
    schedule = profiles.FaultSchedule.from_dict({
        'motor_efficiency': {'times': [0.1], 'motors': [2], 'values': [0.4]},
        'gyro_stuck_axes': {'times': [0.2], 'values': ['z']}})
    params = core_fleet.validate_fleet({'vehicle_count': 2, 'actuation': 'motors',
                                        'noise_seed': SEED})

    def command(fleet, sim, i):
        speeds = (620.0, 600.0, 610.0, 590.0)
        fleet.command_motors(i, speeds)
        sim.command_motors(speeds)

    fleet, sims, _, stuck = _run_schedule(params, schedule, 0, 30, command)
    assert fleet.params.vehicles[0].motor_efficiency == (1.0, 0.4, 1.0, 1.0)
    assert fleet.params.vehicles[1].motor_efficiency == (1.0,) * 4
    # The lost thrust turned uav0 away from uav1 (same commands, same start).
    assert not np.array_equal(fleet.plant.omega[:, 0], fleet.plant.omega[:, 1])
    assert stuck == 14


@pytest.mark.parametrize('values, name, rule', [
    ({'uav1.gyro_stuck_axes': 'w'}, 'uav1.gyro_stuck_axes', 'vehicle uav1'),
    ({'uav0.imu_dropout': -1.0}, 'uav0.imu_dropout', 'vehicle uav0'),
    ({'uav1.gyro_noise_density': float('nan')}, 'uav1.gyro_noise_density', 'vehicle uav1'),
    ({'uav0.gravity': 0.0}, 'uav0.gravity', 'vehicle uav0'),
    ({'uav1.motor_efficiency': [1.0, 0.5, 1.0, 1.0]}, 'uav1.motor_efficiency', 'vehicle uav1'),
])
def test_a_broken_vehicle_rule_is_refused_naming_the_vehicle(values, name, rule):
    with pytest.raises(ParameterError) as error:
        core_fleet.validate_fleet(values)
    assert error.value.name == name
    assert rule in str(error.value)


def test_a_refused_runtime_change_changes_nothing():
    params = core_fleet.validate_fleet({'vehicle_count': 2, 'uav1.gyro_stuck_axes': 'x'})
    fleet = core_fleet.Fleet(params)
    with pytest.raises(ParameterError, match='uav0.imu_dropout'):
        fleet.params.with_changes(**{'uav1.gyro_stuck_axes': 'y', 'uav0.imu_dropout': -1.0})
    assert fleet.params is params
    assert fleet.params.vehicles[1].gyro_stuck_axes == 'x'
