"""
The gyro model: Allan deviation against N and B, seeds, and the truth left alone.

Allan deviations are computed here, by this test's own overlapping estimator,
from long zero-rate records. Record lengths and checks were chosen from a Monte
Carlo of 200 records each (numpy normals, the same estimator): at 200,000
samples the relative spread (one standard deviation) of the estimate is 0.19 %
for white noise at tau = h, 0.0043 for the fitted white-noise slope, 0.34 % to
1.23 % for the random walk at m = 4 ... 64 samples per cluster, and 0.006 for
its slope. Every bound below is at least 8 of those standard deviations away
from its expected value (and the estimates have thousands of degrees of
freedom, so their tails are close to normal): a correct model fails a check
with probability below 1e-12. The seeds are fixed, so the test is repeatable;
the statement is about all seeds.
"""

import math

import numpy as np
import pytest

from quad_attitude_sim.sim import params
from quad_attitude_sim.sim.sensors import Gyro
from quad_attitude_sim.sim.simulator import Simulator
from reference import allan_deviation

H = 0.0125
RECORD = 200_000
N = 8.73e-5          # rad/s/sqrt(Hz): an MPU-6000's 0.005 deg/s/sqrt(Hz)
B = 3.9e-5           # rad/s^2/sqrt(Hz)


def zero_rate_record(gyro, n=RECORD, dt=H):
    return np.array([gyro.measure((0.0, 0.0, 0.0), dt) for _ in range(n)])


def slope(taus, values):
    return float(np.polyfit(np.log(taus), np.log(values), 1)[0])


def test_white_noise_allan_deviation_is_n_over_sqrt_tau():
    record = zero_rate_record(Gyro(noise_density=N, seed=1))
    ms = 2 ** np.arange(11)                 # tau = h ... 1024 h
    for axis in range(3):
        adev = np.array([allan_deviation(record[:, axis], int(m)) for m in ms])
        assert adev[0] == pytest.approx(N / math.sqrt(H), rel=0.05)
        assert slope(ms * H, adev) == pytest.approx(-0.5, abs=0.05)


def test_bias_random_walk_allan_deviation_is_b_sqrt_tau_over_3():
    # With samples (not averages) of a discrete walk, AVAR(m) = B^2 tau / 3 (1 + 1 / (2 m^2));
    # from m = 4 on that factor is within 1.6 % of one, inside the 10 %.
    record = zero_rate_record(Gyro(bias_random_walk=B, seed=2))
    ms = 2 ** np.arange(2, 7)               # tau = 4 h ... 64 h
    for axis in range(3):
        adev = np.array([allan_deviation(record[:, axis], int(m)) for m in ms])
        np.testing.assert_allclose(adev, B * np.sqrt(ms * H / 3), rtol=0.10)
        assert slope(ms * H, adev) == pytest.approx(0.5, abs=0.05)


def test_white_noise_standard_deviation_and_the_bias_walk_per_sample():
    # Per sample: white N / sqrt(dt); the bias moves by B sqrt(dt) n, so its increments have
    # standard deviation B sqrt(dt). 200,000 samples: the sample standard deviations are
    # within 0.16 % (one sigma), so 2 % is 12 sigma.
    for dt in (H, 0.05):
        gyro = Gyro(noise_density=N, bias_random_walk=B, seed=3)
        record, biases = [], []
        for _ in range(RECORD):
            record.append(gyro.measure((0.0, 0.0, 0.0), dt))
            biases.append(gyro.bias)
        white = np.array(record) - np.array(biases)
        steps = np.diff(np.array(biases), axis=0)
        np.testing.assert_allclose(white.std(axis=0), N / math.sqrt(dt), rtol=0.02)
        np.testing.assert_allclose(steps.std(axis=0), B * math.sqrt(dt), rtol=0.02)
        assert gyro.variance(dt) == N * N / dt


def test_same_seed_same_stream_another_seed_another_and_reset_restarts():
    def stream(seed, n=3000):
        gyro = Gyro(noise_density=N, bias_random_walk=B, initial_bias=(0.01, 0.0, -0.02),
                    seed=seed)
        return gyro, [gyro.measure((1.0, -2.0, 0.5), H) for _ in range(n)]
    gyro, first = stream(7)
    assert stream(7)[1] == first
    assert all(a != b for a, b in zip(stream(8)[1], first))
    gyro.reset()
    assert gyro.bias == (0.01, 0.0, -0.02)
    assert [gyro.measure((1.0, -2.0, 0.5), H) for _ in range(3000)] == first


def test_noise_and_bias_draws_do_not_depend_on_each_other():
    # Six normals per sample whatever is on: the white noise with the walk on is the white
    # noise without it, plus the bias (up to the rounding of one addition).
    white = Gyro(noise_density=N, seed=4)
    both = Gyro(noise_density=N, bias_random_walk=B, seed=4)
    for _ in range(2000):
        a = white.measure((0.0, 0.0, 0.0), H)
        b = both.measure((0.0, 0.0, 0.0), H)
        for i in range(3):
            assert abs(b[i] - (a[i] + both.bias[i])) <= 2 * np.finfo(float).eps * abs(b[i])


def test_an_idle_gyro_returns_the_truth_and_draws_nothing():
    gyro = Gyro()
    assert not gyro.active
    assert gyro.measure((1.0, 2.0, 3.0), H) == (1.0, 2.0, 3.0) and gyro.samples == 0
    biased = Gyro(initial_bias=(0.1, 0.0, 0.0))
    assert biased.active and biased.measure((1.0, 2.0, 3.0), H) == (1.1, 2.0, 3.0)


def sim(**changes):
    base = {'initial_angular_velocity': [1.0, -2.0, 0.5], 'command_timeout': 0.0}
    base.update(changes)
    return Simulator(params.defaults().with_changes(**base))


def test_simulator_measures_on_imu_and_keeps_the_truth_bit_for_bit():
    noisy = sim(gyro_noise_density=N, gyro_bias_random_walk=B, gyro_bias=[0.01, 0.0, 0.0],
                noise_seed=11)
    ideal = sim()
    gyro = Gyro(N, B, (0.01, 0.0, 0.0), 11)
    for s in (noisy, ideal):
        s.command_torque((0.02, -0.01, 0.005))
    for _ in range(500):
        r, truth = noisy.step(), ideal.step()
        assert r.angular_velocity == truth.angular_velocity
        assert r.kinetic_energy == truth.kinetic_energy
        assert r.measured_angular_velocity == gyro.measure(r.angular_velocity, H)
        assert r.gyro_variance == N * N / H
        assert truth.measured_angular_velocity == truth.angular_velocity
        assert truth.gyro_variance == 0.0


def test_simulator_reset_restarts_the_stream_and_the_bias():
    s = sim(gyro_noise_density=N, gyro_bias_random_walk=B, noise_seed=5)
    first = [s.step().measured_angular_velocity for _ in range(300)]
    assert s.gyro_bias != (0.0, 0.0, 0.0)
    s.reset()
    assert s.gyro_bias == (0.0, 0.0, 0.0)
    assert [s.step().measured_angular_velocity for _ in range(300)] == first
    # A new seed and initial bias are initial conditions: they act at the next reset.
    s.params = s.params.with_changes(noise_seed=6, gyro_bias=[0.0, 0.0, 0.5])
    assert s.step().measured_angular_velocity != first[300 - 1]
    s.reset()
    other = [s.step().measured_angular_velocity for _ in range(300)]
    assert all(a != b for a, b in zip(other, first))
    assert s.gyro_bias[2] == pytest.approx(0.5, abs=0.01)


def test_gyro_samples_at_the_published_rate():
    # With publish_decimation n the imu is published every n steps: one sample per
    # published step, with dt = n h, held in between.
    n = 4
    s = sim(gyro_noise_density=N, noise_seed=9, publish_decimation=n)
    gyro = Gyro(N, 0.0, (0.0, 0.0, 0.0), 9)
    held = None
    for k in range(1, 41):
        r = s.step()
        if k % n == 0:
            held = gyro.measure(r.angular_velocity, n * H)
            assert r.gyro_variance == N * N / (n * H)
        if held is not None:
            assert r.measured_angular_velocity == held
    assert gyro.samples == 10


def test_gyro_switched_on_at_runtime_starts_its_interval_at_the_last_published_step():
    s = sim(publish_decimation=2)
    for _ in range(7):
        s.step()
    s.params = s.params.with_changes(gyro_noise_density=N)
    r = s.step()          # step 8, published: its interval began at step 6
    assert r.gyro_variance == N * N / (2 * H)
    assert r.measured_angular_velocity != r.angular_velocity


def test_gyro_bank_is_n_gyros_bit_for_bit_whatever_the_order_of_samples_and_resets():
    # Each bank gyro against its own Gyro with the same seed: subsets of the gyros sampled
    # at different steps, one re-seeded midway (a new episode), block refills crossed.
    from quad_attitude_sim.sim.sensors import GyroBank
    n, bias = 6, (0.01, -0.02, 0.0)
    bank = GyroBank(n, N, 0.0004, bias, block=16)
    seeds = [1, 2, 3, 2**63 - 1, 0, 77]
    bank.reset(np.arange(n), seeds)
    singles = [Gyro(N, 0.0004, bias, s) for s in seeds]
    rng = np.random.default_rng(0)
    for k in range(150):
        omega = rng.normal(size=(3, n))
        index = np.flatnonzero(rng.uniform(size=n) < 0.7)
        if k == 60:
            bank.reset([4], [1234])
            singles[4] = Gyro(N, 0.0004, bias, 1234)
        measured = bank.measure(omega[:, index], H, index)
        for c, i in enumerate(index):
            assert tuple(measured[:, c]) == singles[i].measure(tuple(omega[:, i]), H)
            assert tuple(bank.bias[:, i]) == singles[i].bias
    # Off: the truth comes back, and nothing is drawn.
    off = GyroBank(2)
    assert not off.active and np.array_equal(off.measure(np.ones((3, 2)), H, [0, 1]),
                                             np.ones((3, 2)))


def test_normal_streams_are_each_bodys_default_rng_stream_in_any_order():
    # Every pattern of draws and re-seeds: all bodies in step, some re-seeded while the
    # others are in step (they join after the others' next draw), subsets drawing, block
    # refills crossed; body i's values are always default_rng(seed_i)'s, in order.
    from quad_attitude_sim.sim.streams import NormalStreams
    n, width = 7, 3
    streams = NormalStreams(n, width, block=5)
    seeds = list(range(100, 100 + n))
    streams.seed(np.arange(n), seeds)
    expected = [np.random.default_rng(s) for s in seeds]
    rng = np.random.default_rng(1)
    for k in range(120):
        if k % 11 == 3:
            again = rng.choice(n, size=rng.integers(1, 3), replace=False)
            new = rng.integers(0, 2**63, size=again.size)
            streams.seed(again, new)
            for i, s in zip(again, new):
                expected[i] = np.random.default_rng(int(s))
        if k % 4 == 0:
            index = np.sort(rng.choice(n, size=rng.integers(1, n), replace=False))
        else:
            index = np.arange(n)
        values = streams.draw(index)
        assert values.shape == (index.size, width)
        for row, i in zip(values, index):
            assert tuple(row) == tuple(expected[i].standard_normal(width)), (k, i)
