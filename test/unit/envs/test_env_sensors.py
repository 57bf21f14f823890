"""The environments' sensor observation: the IMU's readings, bit for bit a Simulator's."""

import math

import numpy as np
import pytest

from quad_attitude_sim.envs.attitude import AttitudeEnv, AttitudeVectorEnv
from quad_attitude_sim.physics import quaternion
from quad_attitude_sim.sim import params
from quad_attitude_sim.sim.simulator import Simulator

NOISE = {'gyro_noise_density': 3e-4, 'accelerometer_noise_density': 4e-3,
         'accelerometer_bias_random_walk': 6e-3, 'magnetometer_noise_density': 4e-8}


@pytest.mark.parametrize('noise', [NOISE, {}])
def test_the_sensor_observation_is_a_simulators_imu_readings(noise):
    env = AttitudeEnv(observation='sensors', **noise)
    q0 = quaternion.from_euler(0.3, -0.2, 0.9)
    setpoint = quaternion.from_euler(0.0, 0.1, 0.0)
    obs, _ = env.reset(options={'orientation': q0, 'setpoint': setpoint,
                                'angular_velocity': (0.5, -0.2, 0.1), 'noise_seed': 42})
    assert obs.shape == (16,) and env.observation_space.contains(obs)
    sim = Simulator(params.defaults().with_changes(
        initial_orientation=list(q0), initial_angular_velocity=[0.5, -0.2, 0.1],
        noise_seed=42, command_timeout=0.0, **noise))
    sim.sample_imu = True
    field = np.linalg.norm(params.MAGNETIC_FIELD)

    def expected(r, action):
        return np.concatenate([np.array(r.measured_specific_force) / params.defaults().gravity,
                               np.array(r.measured_magnetic_field) / field,
                               r.measured_angular_velocity, action,
                               quaternion.normalize_quaternion(setpoint)]).astype(np.float32)
    assert np.array_equal(obs, expected(sim.current_result(), (0.0, 0.0, 0.0)))
    rng = np.random.default_rng(1)
    for _ in range(50):
        action = rng.uniform(-1.0, 1.0, size=3)
        obs, _, terminated, _, _ = env.step(action)
        sim.command_torque(tuple(action * 0.1))
        assert np.array_equal(obs, expected(sim.step(), action))
        assert not terminated
    if noise:
        assert env.state['noise_seed'] == 42


def test_the_vector_env_observes_the_sensors_and_rejects_an_unknown_observation():
    env = AttitudeVectorEnv(num_envs=4, observation='sensors', **NOISE)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (4, 16) and env.observation_space.contains(obs)
    for _ in range(20):
        obs, *_ = env.step(np.zeros((4, 3)))
    # Unit vectors, up to the noise: |f| / g and |m| / |m_world| near 1.
    assert np.allclose(np.linalg.norm(obs[:, 0:3], axis=1), 1.0, atol=0.05)
    assert np.allclose(np.linalg.norm(obs[:, 3:6], axis=1), 1.0, atol=0.1)
    with pytest.raises(params.ParameterError, match='observation'):
        AttitudeEnv(observation='pixels')
    assert math.isinf(env.single_observation_space.high[0])
