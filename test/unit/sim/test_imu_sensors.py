"""
The accelerometer and the magnetometer: truths, signs, noise, streams, banks, parameters.

The truths are checked against R built here from the quaternion by the textbook
formula (not the package's rotate_inverse), to the rounding of a few products (1e-12
m/s^2 on g, 1e-15 T on a 5e-5 T field). Noise statistics: 200,000 samples give a
sample standard deviation within 0.16 % (one sigma) of its value, so the 10 % and 5 %
bounds are far outside chance; the seeds are fixed.
"""

import math

import numpy as np
import pytest

from quad_attitude_sim.physics import quaternion
from quad_attitude_sim.sim import params, sensors, streams
from quad_attitude_sim.sim.simulator import Simulator
from reference import allan_deviation

H = 0.0125
G = 9.80665
FIELD = params.MAGNETIC_FIELD
RECORD = 200_000


def matrix(q):
    """R(q), body to world, from [x, y, z, w] by the textbook formula."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def sampling(**changes):
    sim = Simulator(params.defaults().with_changes(**changes))
    sim.sample_imu = True
    return sim


def test_level_at_rest_the_accelerometer_reads_plus_g_on_z():
    sim = sampling()
    readings = np.array([sim.step().measured_specific_force for _ in range(100)])
    np.testing.assert_allclose(readings.mean(axis=0), (0.0, 0.0, G), rtol=0, atol=1e-12)
    assert sim.current_result().measured_specific_force == (0.0, 0.0, G)


def test_the_stated_signs_roll_90_reads_plus_g_on_y_and_nose_down_pitch_reads_minus_g_on_x():
    roll = quaternion.from_euler(math.pi / 2, 0.0, 0.0)
    pitch = quaternion.from_euler(0.0, math.pi / 2, 0.0)
    for q, expected in ((roll, (0.0, G, 0.0)), (pitch, (-G, 0.0, 0.0))):
        sim = sampling(initial_orientation=list(q))
        for r in (sim.current_result(), sim.step()):
            np.testing.assert_allclose(r.measured_specific_force, expected, rtol=0, atol=1e-12)
    # Nose down: the body x axis, forward, points at the ground (world -z).
    assert matrix(pitch)[:, 0] == pytest.approx((0.0, 0.0, -1.0), abs=1e-15)


@pytest.mark.parametrize('euler', [(0.3, -0.4, 1.2), (-2.5, 1.1, -0.7), (1.0, 0.0, 3.0)])
def test_tilted_the_readings_are_r_transpose_gravity_and_the_field(euler):
    sim = sampling(initial_orientation=list(quaternion.from_euler(*euler)),
                   initial_angular_velocity=[0.4, -0.3, 0.2])
    sim.command_torque((0.01, -0.02, 0.005))
    for _ in range(40):
        r = sim.step()
        rt = matrix(r.orientation).T
        np.testing.assert_allclose(r.measured_specific_force, rt @ (0.0, 0.0, G), rtol=0,
                                   atol=1e-12)
        np.testing.assert_allclose(r.measured_magnetic_field, rt @ np.array(FIELD), rtol=0,
                                   atol=1e-15)
        assert r.accelerometer_variance == r.magnetometer_variance == 0.0


def test_an_imu_off_the_pivot_adds_the_tangential_and_centripetal_terms():
    # omega = (0, 0, w) about the symmetric axis stays constant without torque, and at
    # r = (a, 0, 0) the centripetal term is -w^2 r; level, so gravity stays on z.
    w, a = 3.0, 0.1
    sim = sampling(initial_angular_velocity=[0.0, 0.0, w], imu_offset=[a, 0.0, 0.0])
    r = sim.step()
    assert r.measured_specific_force == pytest.approx((-w * w * a, 0.0, G), abs=1e-12)
    # A torque on z from rest: omega_dot = tau / J_z, tangential omega_dot x r on y.
    sim = sampling(imu_offset=[a, 0.0, 0.0], max_torque=[1.0, 1.0, 1.0])
    sim.command_torque((0.0, 0.0, 0.004))
    r = sim.step()
    wz = r.angular_velocity[2]
    expected = (-wz * wz * a, r.angular_acceleration[2] * a, G)
    assert r.angular_acceleration[2] == pytest.approx(1.0, rel=1e-12)   # 0.004 / 0.004
    assert r.measured_specific_force == pytest.approx(expected, abs=1e-12)


def test_noise_on_the_standard_deviation_is_n_over_sqrt_dt_and_the_bias_walks():
    n_a, b_a, n_m = 4e-3, 6e-3, 4e-8
    acc = sensors.Accelerometer(n_a, 0.0, seed=3)
    record = np.array([acc.measure(quaternion.IDENTITY, (0, 0, 0), (0, 0, 0), H)
                       for _ in range(RECORD)])
    np.testing.assert_allclose(record.mean(axis=0), (0.0, 0.0, G), atol=5 * n_a / math.sqrt(
        H * RECORD))
    np.testing.assert_allclose(record.std(axis=0), n_a / math.sqrt(H), rtol=0.10)
    mag = sensors.Magnetometer(n_m, seed=3, field=FIELD)
    record = np.array([mag.measure(quaternion.IDENTITY, H) for _ in range(RECORD)])
    np.testing.assert_allclose(record.std(axis=0), n_m / math.sqrt(H), rtol=0.10)
    walking = sensors.Accelerometer(0.0, b_a, seed=4)
    biases = []
    for _ in range(20_000):
        walking.measure(quaternion.IDENTITY, (0, 0, 0), (0, 0, 0), H)
        biases.append(walking.bias)
    np.testing.assert_allclose(np.diff(biases, axis=0).std(axis=0), b_a * math.sqrt(H),
                               rtol=0.05)


@pytest.mark.parametrize('kind', ['accelerometer', 'magnetometer'])
def test_allan_deviation_of_the_white_noise_is_within_5_percent_of_n_over_sqrt_tau(kind):
    if kind == 'accelerometer':
        density = 4e-3
        model = sensors.Accelerometer(density, seed=11)
        record = np.array([model.measure(quaternion.IDENTITY, (0, 0, 0), (0, 0, 0), H)
                           for _ in range(RECORD)])
    else:
        density = 4e-8
        model = sensors.Magnetometer(density, seed=11, field=FIELD)
        record = np.array([model.measure(quaternion.IDENTITY, H) for _ in range(RECORD)])
    ms = 2 ** np.arange(9)
    for axis in range(3):
        adev = np.array([allan_deviation(record[:, axis], int(m)) for m in ms])
        np.testing.assert_allclose(adev, density / np.sqrt(ms * H), rtol=0.05)


def test_each_sensor_draws_from_a_stream_of_its_own():
    seed = 7
    acc = sensors.Accelerometer(1.0, seed=seed)
    first = acc.measure(quaternion.IDENTITY, (0, 0, 0), (0, 0, 0), 1.0)
    expected = streams.generator(seed, sensors.ACCELEROMETER).standard_normal(6)[:3]
    assert first == (0.0 + expected[0], 0.0 + expected[1], G + expected[2])
    mag = sensors.Magnetometer(1.0, seed=seed)
    assert np.array_equal(mag.measure(quaternion.IDENTITY, 1.0),
                          streams.generator(seed, sensors.MAGNETOMETER).standard_normal(6)[:3])
    # No stream meets another: the gyro's of this and the next seeds (the fleet gives
    # vehicle i noise_seed + i), the other sensor's, the next seeds' own.
    heads = {('gyro', s): tuple(np.random.default_rng(s).standard_normal(6)) for s in
             range(seed, seed + 4)}
    for s in range(seed, seed + 4):
        for key in (sensors.ACCELEROMETER, sensors.MAGNETOMETER):
            heads[(key, s)] = tuple(streams.generator(s, key).standard_normal(6))
    assert len(set(heads.values())) == len(heads)
    # The gyro keeps its stream: default_rng(seed) itself.
    gyro = sensors.Gyro(1.0, seed=seed)
    assert np.array_equal(gyro.measure((0.0, 0.0, 0.0), 1.0),
                          np.random.default_rng(seed).standard_normal(6)[:3])


def test_turning_the_gyro_on_changes_no_accelerometer_draw_and_reset_repeats_the_run():
    base = {'accelerometer_noise_density': 4e-3, 'accelerometer_bias_random_walk': 6e-3,
            'magnetometer_noise_density': 4e-8, 'noise_seed': 9}

    def run(sim, steps=50):
        return [(r.measured_specific_force, r.measured_magnetic_field)
                for r in (sim.step() for _ in range(steps))]
    quiet = Simulator(params.defaults().with_changes(**base))
    noisy = Simulator(params.defaults().with_changes(gyro_noise_density=1e-3, **base))
    first = run(quiet)
    assert first == run(noisy)
    quiet.reset()
    assert run(quiet) == first
    assert first[0][0] != (0.0, 0.0, G)


def test_the_readings_come_on_published_steps_with_dt_of_the_publish_period():
    sim = Simulator(params.defaults().with_changes(accelerometer_noise_density=4e-3,
                                                   publish_decimation=4))
    results = [sim.step() for _ in range(8)]
    assert [r.accelerometer_variance for r in results] == [0.0] * 3 + [
        16e-6 / (4 * H)] * 5
    assert len({r.measured_specific_force for r in results[3:7]}) == 1


def test_banks_give_the_single_sensors_bits():
    rng = np.random.default_rng(5)
    n, steps = 6, 30
    seeds = np.arange(100, 100 + n)
    offset = (0.05, -0.02, 0.01)
    accs = [sensors.Accelerometer(4e-3, 6e-3, (0.01, 0.0, -0.02), int(s), offset, G)
            for s in seeds]
    mags = [sensors.Magnetometer(4e-8, (1e-7, 0.0, 0.0), int(s), FIELD) for s in seeds]
    acc_bank = sensors.AccelerometerBank(n, 4e-3, 6e-3, (0.01, 0.0, -0.02), offset, G, block=7)
    mag_bank = sensors.MagnetometerBank(n, 4e-8, (1e-7, 0.0, 0.0), FIELD, block=5)
    acc_bank.reset(np.arange(n), seeds)
    mag_bank.reset(np.arange(n), seeds)
    everyone = np.arange(n)
    for _ in range(steps):
        q = rng.normal(size=(4, n))
        q /= np.linalg.norm(q, axis=0)
        omega, omega_dot = rng.normal(size=(3, n)), rng.normal(size=(3, n))
        dt = float(rng.choice((H, 2 * H)))
        got_a = acc_bank.measure(q, omega, omega_dot, dt, everyone)
        got_m = mag_bank.measure(q, dt, everyone)
        for i in range(n):
            qi = tuple(q[:, i])
            assert tuple(got_a[:, i]) == accs[i].measure(qi, tuple(omega[:, i]),
                                                         tuple(omega_dot[:, i]), dt)
            assert tuple(got_m[:, i]) == mags[i].measure(qi, dt)


@pytest.mark.parametrize('name, value', [
    ('accelerometer_noise_density', math.nan), ('accelerometer_noise_density', -1e-3),
    ('accelerometer_bias_random_walk', math.nan), ('accelerometer_bias_random_walk', -1.0),
    ('magnetometer_noise_density', math.nan), ('magnetometer_noise_density', -4e-8),
    ('imu_offset', [0.0, math.inf, 0.0]), ('imu_offset', [math.nan, 0.0, 0.0]),
    ('accelerometer_bias', [math.nan, 0.0, 0.0]), ('magnetometer_bias', [0.0, 0.0, math.inf, 0.0]),
    ('magnetic_field', [math.nan, 0.0, 0.0]), ('gravity', math.nan), ('gravity', -9.8),
    ('gravity', 0.0), ('imu_frame_id', ' '),
])
def test_bad_sensor_parameters_are_refused_with_one_message_and_nothing_half_applied(
        name, value):
    p = params.defaults()
    with pytest.raises(params.ParameterError) as error:
        # A good value beside the bad one: neither is taken.
        p.with_changes(**{'magnetometer_bias': [1e-7, 0.0, 0.0], name: value})
    message = str(error.value)
    assert f"'{name}'" in message and '\n' not in message
    assert p == params.defaults()


def test_sensing_defaults_are_off_and_the_default_field_is_the_documented_wmm_value():
    p = params.defaults()
    assert not p.accelerometer_active and not p.magnetometer_active
    assert p.gravity == G and p.imu_offset == (0.0, 0.0, 0.0) and p.imu_frame == p.frame_id
    # WMM2025, Zurich, 2025.0: X 21519.9, Y 1286.8, Z 43242.4 nT (north, east, down).
    assert p.magnetic_field == (1286.8e-9, 21519.9e-9, -43242.4e-9) or np.allclose(
        p.magnetic_field, (1286.8e-9, 21519.9e-9, -43242.4e-9), rtol=1e-12, atol=0)
    declination = math.degrees(math.atan2(p.magnetic_field[0], p.magnetic_field[1]))
    assert declination == pytest.approx(3.422, abs=1e-3)
    sim = Simulator(p)
    assert sim.step().measured_specific_force is None       # not sampled unless asked
    assert sim.current_result().measured_specific_force == (0.0, 0.0, G)


@pytest.mark.parametrize('sample_imu', [True, False])
def test_fleet_vehicle_i_reads_the_sensors_of_a_simulator_seeded_noise_seed_plus_i(sample_imu):
    from quad_attitude_sim.sim import fleet as core_fleet
    noise = {'accelerometer_noise_density': 4e-3, 'accelerometer_bias_random_walk': 6e-3,
             'magnetometer_noise_density': 4e-8, 'gyro_noise_density': 3e-4,
             'imu_offset': [0.02, 0.0, -0.01], 'noise_seed': 20, 'publish_decimation': 2}
    if not sample_imu:
        # Noise off: the truths, sampled only when asked.
        noise = {'imu_offset': [0.02, 0.0, -0.01], 'publish_decimation': 2}
    fp = core_fleet.validate_fleet({'vehicle_count': 3, **noise,
                                    'uav1.initial_angular_velocity': [1.0, -2.0, 0.5],
                                    'uav2.initial_orientation': list(
                                        quaternion.from_euler(0.5, -0.3, 2.0))})
    fleet = core_fleet.Fleet(fp)
    fleet.sample_imu = True
    sims = []
    for i, p in enumerate(fp.vehicles):
        sim = Simulator(p.with_changes(noise_seed=p.noise_seed + i))
        sim.sample_imu = True
        sims.append(sim)
    for k in range(40):
        if k == 10:
            fleet.command_torque(2, (0.01, -0.02, 0.003))
            sims[2].command_torque((0.01, -0.02, 0.003))
        if k == 24:
            # On its own, in step with the publish period: the same published steps.
            fleet.reset(1)
            sims[1].reset()
        got = fleet.step()
        for i, sim in enumerate(sims):
            want = sim.step()
            if want.measured_specific_force is None:
                # Not sampled yet (no published step since start or reset).
                assert k in (0, 24)
                continue
            assert tuple(got.measured_specific_force[:, i]) == want.measured_specific_force
            assert tuple(got.measured_magnetic_field[:, i]) == want.measured_magnetic_field
            assert got.accelerometer_variance == want.accelerometer_variance
            assert got.magnetometer_variance == want.magnetometer_variance
