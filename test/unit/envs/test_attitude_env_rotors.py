"""The environments with actuation motors: 4 rotor commands, the Simulator's rotors to the bit."""

import gymnasium
from gymnasium.utils.env_checker import check_env
import numpy as np
import pytest
import quad_attitude_sim.envs as envs
from quad_attitude_sim.sim import params
from quad_attitude_sim.sim.params import ParameterError
from quad_attitude_sim.sim.simulator import Simulator

MOTORS = {'actuation': 'motors', 'rotor_min_speed': 100.0, 'rotor_inertia': 2e-5,
          'motor_efficiency': [1.0, 0.8, 1.0, 1.0], 'initial_rotor_speeds': [700.0] * 4}


def test_check_env_passes_with_motors_and_the_spaces_have_the_rotors():
    env = gymnasium.make(envs.ENV_ID, **MOTORS)
    check_env(env.unwrapped)
    assert env.action_space.shape == (4,)
    assert env.observation_space.shape == (10,)
    vector = gymnasium.make_vec(envs.ENV_ID, num_envs=3, vectorization_mode='vector_entry_point',
                                **MOTORS)
    obs, _ = vector.reset(seed=1)
    assert obs.shape == (3, 10) and vector.action_space.shape == (3, 4)


@pytest.mark.parametrize('products', [None, [0.0002, 0.0001, -0.0001]])
def test_the_motors_env_steps_the_simulator_in_motors_mode_bit_for_bit(products):
    body = [0.0022, 0.0025, 0.0035]
    options = {'inertia': body, **MOTORS}
    if products is not None:
        options['inertia_products'] = products
    omega0, q0 = (2.0, -3.0, 1.0), (0.1, -0.3, 0.2, 0.9)
    env = gymnasium.make(envs.ENV_ID, **options)
    env.reset(options={'angular_velocity': omega0, 'orientation': q0,
                       'setpoint': (0.0, 0.0, 0.0, 1.0)})
    sim = Simulator(params.validate({**options, 'initial_angular_velocity': list(omega0),
                                     'initial_orientation': list(q0)}))
    p = sim.params
    rng = np.random.default_rng(3)
    for k in range(200):
        action = rng.uniform(-1.3, 1.3, 4).astype(np.float32)
        u = [float(min(1.0, max(-1.0, a))) for a in action]
        sim.command_motors([p.rotor_min_speed + 0.5 * (v + 1.0) *
                            (p.rotor_max_speed - p.rotor_min_speed) for v in u])
        result = sim.step()
        obs, reward, terminated, *_ = env.step(action)
        state = env.unwrapped.state
        assert state['angular_velocity'] == result.angular_velocity, k
        assert state['orientation'] == result.orientation, k
        assert state['rotor_speeds'] == result.rotor_speeds, k
        assert tuple(obs[6:]) == tuple(np.float32(u))
        assert terminated == result.clamped
        if terminated:
            break


def test_vector_env_with_motors_gives_the_bits_of_single_envs():
    n = 4
    vector = gymnasium.make_vec(envs.ENV_ID, num_envs=n, vectorization_mode='vector_entry_point',
                                **MOTORS)
    singles = [gymnasium.make(envs.ENV_ID, **MOTORS) for _ in range(n)]
    vector.reset(seed=5)
    states = vector.unwrapped._fleet
    for i, env in enumerate(singles):
        env.reset(options={'angular_velocity': tuple(states.omega[:, i]),
                           'orientation': tuple(states.orientation[:, i]),
                           'setpoint': tuple(states.setpoint[:, i])})
    rng = np.random.default_rng(8)
    for _ in range(50):
        actions = rng.uniform(-1.0, 1.0, (n, 4)).astype(np.float32)
        obs, reward, *_ = vector.step(actions)
        for i, env in enumerate(singles):
            single_obs, single_reward, *_ = env.step(actions[i])
            assert np.array_equal(obs[i], single_obs) and reward[i] == single_reward


def test_bad_rotor_options_are_refused_naming_the_option():
    with pytest.raises(ParameterError) as error:
        gymnasium.make(envs.ENV_ID, actuation='motors', motor_efficiency=[1.0, 2.0, 1.0, 1.0])
    assert error.value.name == 'motor_efficiency'
