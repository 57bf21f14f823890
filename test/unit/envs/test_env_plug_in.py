"""A sensor of its own appended to the registry enters the sensor observation, env unedited."""

import types

import numpy as np
import pytest
from quad_attitude_sim.envs.attitude import AttitudeEnv, AttitudeVectorEnv
from quad_attitude_sim.physics import quaternion
from quad_attitude_sim.sim import params, sensors

MOCAP = {'mocap_enabled': True, 'mocap_rate': 40.0, 'mocap_latency': 0.025,
         'mocap_noise': 0.01, 'mocap_dropout': 0.2}
START = {'orientation': quaternion.from_euler(0.3, -0.2, 0.9),
         'angular_velocity': (0.5, -0.2, 0.1), 'noise_seed': 42}


class _StopwatchBank:
    """N stopwatches: per body the time of its last sample (s), omega_x then, its seed."""

    def __init__(self, n, p):
        self.rows = np.zeros((3, n))
        self.sampled = np.zeros(n, dtype=np.bool_)

    def reset(self, index, seeds):
        self.rows[:, index] = 0.0
        self.rows[2, index] = np.asarray(seeds, dtype=float) % 1000.0
        self.sampled[index] = False

    def sample(self, time_ns, q, omega, index):
        self.rows[0, index] = time_ns[index] / 1e9
        self.rows[1, index] = omega[0, index]
        self.sampled[index] = True


def _stopwatch():
    """Return a throwaway plug-in module: a sensor of its own with a bank and 3 values."""
    plug_in = types.ModuleType('stopwatch')
    plug_in.NAME = 'stopwatch'
    plug_in.IMU = False
    plug_in.OBSERVATION = 3
    plug_in.OBSERVATION_BOUND = np.inf
    plug_in.on = lambda p: True
    plug_in.bank = _StopwatchBank
    plug_in.observation = lambda bank: np.where(bank.sampled, bank.rows, 0.0)
    return plug_in


@pytest.fixture
def stopwatch(monkeypatch):
    plug_in = _stopwatch()
    monkeypatch.setattr(sensors, 'SENSORS', sensors.SENSORS + (plug_in,))
    return plug_in


@pytest.mark.parametrize('mocap', [{}, MOCAP], ids=['alone', 'after_mocap'])
def test_its_declared_width_and_values_follow_the_registrys_earlier_sensors(stopwatch, mocap):
    before = 16 + 4 * bool(mocap)
    env = AttitudeEnv(observation='sensors', **mocap)
    assert env.observation_space.shape == (before + 3,)
    assert np.all(env.observation_space.high[before:] == np.inf)
    assert np.all(env.observation_space.high[16:before] == 1.0)
    obs, _ = env.reset(options=START)
    assert not obs[before:].any()
    # The registry without it: the same observation, without its 3 values at the end.
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sensors, 'SENSORS', sensors.SENSORS[:-1])
        plain = AttitudeEnv(observation='sensors', **mocap)
    expected, _ = plain.reset(options=START)
    assert np.array_equal(obs[:before], expected)
    step_ns = params.defaults().step_ns
    rng = np.random.default_rng(1)
    for k in range(1, 41):
        action = rng.uniform(-1.0, 1.0, size=3)
        obs, *_ = env.step(action)
        expected, *_ = plain.step(action)
        assert np.array_equal(obs[:before], expected)
        # Sampled after the step, at its simulated time, with the truth's rates (no gyro
        # noise: obs[6] is omega_x) and the episode's noise seed.
        assert obs[before] == np.float32(k * step_ns / 1e9)
        assert obs[before + 1] == obs[6] and obs[before + 2] == 42.0


def test_it_is_observed_per_vehicle_only_with_the_sensor_observation(stopwatch):
    assert AttitudeEnv().observation_space.shape == (9,)
    env = AttitudeVectorEnv(num_envs=3, observation='sensors')
    obs, _ = env.reset(seed=3)
    assert obs.shape == (3, 19) and not obs[:, 16:].any()
    for k in range(1, 6):
        obs, *_ = env.step(np.zeros((3, 3)))
        assert np.all(obs[:, 16] == np.float32(k * params.defaults().step_ns / 1e9))
        assert np.array_equal(obs[:, 17], obs[:, 6])
    # Each vehicle reset with a seed of its own drawn by reset(seed=...).
    assert len(set(obs[:, 18].tolist())) == 3
