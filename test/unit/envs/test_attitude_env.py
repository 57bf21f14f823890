"""The Gymnasium environments: conformance, seeding, the node's physics to the bit, the example."""

import importlib.util
import math
import os

import gymnasium
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
import numpy as np
import pytest
import quad_attitude_sim.envs as envs
from quad_attitude_sim.physics import rigid_body
from quad_attitude_sim.sim import params
from quad_attitude_sim.sim.params import ParameterError
from quad_attitude_sim.sim.simulator import Simulator

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))

ENV_ID = envs.ENV_ID


def make_vec(n, **options):
    return gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode='vector_entry_point',
                              **options)


def test_check_env_passes_and_the_spaces_are_float32():
    env = gymnasium.make(ENV_ID)
    check_env(env.unwrapped)
    assert env.observation_space.dtype == np.float32 and env.observation_space.shape == (9,)
    assert env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1.0) and np.all(env.action_space.high == 1.0)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    # Physics in float64 inside.
    assert all(isinstance(v, float) for v in env.unwrapped.state['angular_velocity'])
    env.close()


def test_make_vec_builds_the_native_vector_env_in_the_documented_autoreset_mode():
    venv = make_vec(8)
    assert isinstance(venv, envs.AttitudeVectorEnv)
    assert venv.metadata['autoreset_mode'] is AutoresetMode.NEXT_STEP
    obs, _ = venv.reset(seed=1)
    assert obs.shape == (8, 9) and obs.dtype == np.float32
    assert venv.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = venv.step(venv.action_space.sample())
    assert reward.shape == (8,) and reward.dtype == np.float64
    assert terminated.dtype == np.bool_ and truncated.dtype == np.bool_
    assert venv.observation_space.contains(obs)


def run(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    trail = [obs]
    for a in actions:
        trail.append(env.step(a))
    return trail


def test_seeded_runs_repeat_exactly_and_seeds_differ():
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1, 1, (50, 3)).astype(np.float32)
    first = run(gymnasium.make(ENV_ID), actions, 7)
    again = run(gymnasium.make(ENV_ID), actions, 7)
    other = run(gymnasium.make(ENV_ID), actions, 8)
    assert repr(first) == repr(again)
    assert repr(first) != repr(other)
    vector_actions = rng.uniform(-1, 1, (30, 16, 3)).astype(np.float32)
    a = run(make_vec(16, duration=0.1), vector_actions, 3)
    b = run(make_vec(16, duration=0.1), vector_actions, 3)
    assert repr(a) == repr(b)   # including the auto-resets every 8 steps


def test_attitude_env_steps_the_simulator_bit_for_bit():
    # The node's stepper and the environment, from one state with the same torques:
    # omega and the quaternion agree to the bit at every step, with saturation (actions
    # beyond [-1, 1]) and the rate clamp acting.
    inertia, max_torque = (0.002, 0.0025, 0.004), (0.1, 0.08, 0.05)
    omega0, q0 = (25.0, -3.0, 1.0), (0.1, -0.3, 0.2, 0.9)
    sim = Simulator(params.validate({'inertia': list(inertia), 'max_torque': list(max_torque),
                                     'initial_angular_velocity': list(omega0),
                                     'initial_orientation': list(q0)}))
    env = gymnasium.make(ENV_ID, inertia=list(inertia), max_torque=list(max_torque))
    env.reset(options={'angular_velocity': omega0, 'orientation': q0,
                       'setpoint': (0.0, 0.0, 0.0, 1.0)})
    state = env.unwrapped.state
    assert state['orientation'] == sim.orientation
    rng = np.random.default_rng(4)
    clamped = 0
    for _ in range(200):
        # Biased on x, so that the rate clamp at 30 rad/s acts now and then.
        action = rng.uniform([-0.3, -1.3, -1.3], 1.3).astype(np.float32)
        torque = [float(min(1.0, max(-1.0, a))) * m for a, m in zip(action, max_torque)]
        sim.command_torque(torque)
        result = sim.step()
        obs, reward, terminated, *_ = env.step(action)
        state = env.unwrapped.state
        assert state['angular_velocity'] == result.angular_velocity
        assert state['orientation'] == result.orientation
        clamped += result.clamped
        assert terminated == result.clamped
        # The observation is the float32 of the documented quantities.
        assert tuple(obs[3:6]) == tuple(np.float32(result.angular_velocity))
        assert np.allclose(obs[6:], np.clip(action, -1, 1))
        # A terminated episode is stepped on (the env does not refuse): the physics goes on.
    assert clamped > 0


def test_reward_and_observation_are_the_documented_formulas():
    env = gymnasium.make(ENV_ID, attitude_weight=2.0, rate_weight=0.5, effort_weight=0.25)
    angle = 0.4
    setpoint = (0.0, 0.0, math.sin(0.3), math.cos(0.3))
    # Body = setpoint turned by angle about its x axis.
    turn = (math.sin(angle / 2), 0.0, 0.0, math.cos(angle / 2))
    x, y, z, w = setpoint
    a, b, c, d = turn
    body = (w * a + d * x + y * c - z * b, w * b + d * y + z * a - x * c,
            w * c + d * z + x * b - y * a, w * d - x * a - y * b - z * c)
    obs, _ = env.reset(options={'orientation': body, 'setpoint': setpoint,
                                'angular_velocity': (0.0, 0.0, 0.0)})
    np.testing.assert_allclose(obs[:3], [2 * math.sin(angle / 2), 0.0, 0.0], atol=1e-7)
    obs, reward, *_ = env.step(np.array([0.5, -0.5, 0.0], dtype=np.float32))
    e, omega, u = obs[:3].astype(float), obs[3:6].astype(float), obs[6:].astype(float)
    expected = -(2.0 * e @ e + 0.5 * omega @ omega + 0.25 * u @ u)
    assert reward == pytest.approx(expected, rel=1e-6)
    assert omega @ omega > 0.0


def test_termination_on_leaving_the_rate_envelope_costs_at_least_flying_it_out():
    env = gymnasium.make(ENV_ID, max_angular_velocity=[5.0, 5.0, 5.0])
    env.reset(options={'angular_velocity': (4.9, 0.0, 0.0)})
    config = env.unwrapped.config
    _, reward, terminated, truncated, _ = env.step(np.array([1.0, 0.0, 0.0], np.float32))
    assert terminated and not truncated
    # The penalty covers every step left at the largest cost a step can have.
    assert reward <= -(config.max_steps - 1) * config.worst_step_cost
    assert config.worst_step_cost == 4.0 + 0.01 * 75.0 + 0.03


def test_next_step_autoreset_ignores_the_action_and_restarts_the_episode():
    venv = make_vec(4, duration=3 * 0.0125)
    obs, _ = venv.reset(seed=5)
    ones = np.ones((4, 3), dtype=np.float32)
    for step in range(1, 4):
        obs, reward, terminated, truncated, _ = venv.step(ones)
        assert np.all(truncated == (step == 3)) and not terminated.any()
    before = venv.unwrapped._fleet.setpoint.copy()
    obs, reward, terminated, truncated, _ = venv.step(ones)
    assert np.all(reward == 0.0) and not terminated.any() and not truncated.any()
    assert np.all(obs[:, 6:] == 0.0)                                  # the action was ignored
    assert not np.array_equal(venv.unwrapped._fleet.setpoint, before)  # new episodes drawn
    assert np.all(venv.unwrapped._fleet.steps == 0)
    obs, reward, *_ = venv.step(ones)
    assert np.all(reward < 0.0) and np.all(obs[:, 6:] == 1.0)


def test_vector_env_gives_the_bits_of_single_envs():
    n = 5
    rng = np.random.default_rng(6)
    omega = rng.uniform(-2, 2, (n, 3))
    q = rng.normal(size=(n, 4))
    r = rng.normal(size=(n, 4))
    inertia = np.array([[0.002, 0.002, 0.004]] * n) * rng.uniform(0.8, 1.2, (n, 1))
    venv = make_vec(n)
    venv.reset(options={'angular_velocity': omega, 'orientation': q, 'setpoint': r,
                        'inertia': inertia})
    singles = [gymnasium.make(ENV_ID) for _ in range(n)]
    for i, env in enumerate(singles):
        env.reset(options={'angular_velocity': omega[i], 'orientation': q[i],
                           'setpoint': r[i], 'inertia': inertia[i]})
    for _ in range(40):
        actions = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        obs, reward, *_ = venv.step(actions)
        for i, env in enumerate(singles):
            o, rw, *_ = env.step(actions[i])
            assert np.array_equal(o, obs[i]) and rw == reward[i]


def test_domain_randomisation_draws_within_its_ranges_from_the_seed():
    low, high = [0.0018, 0.0018, 0.0030], [0.0022, 0.0022, 0.0036]
    venv = make_vec(500, inertia_range=[low, high], inertia_scale=[0.5, 2.0],
                    initial_rate=3.0, initial_angle=0.2)
    venv.reset(seed=11)
    fleet = venv.unwrapped._fleet
    inertia = fleet.inertia.T
    assert np.all(inertia >= 0.5 * np.array(low)) and np.all(inertia <= 2.0 * np.array(high))
    assert np.ptp(inertia[:, 0]) > 0.001   # the scale factor is drawn, not fixed
    assert np.all(np.abs(fleet.omega) <= 3.0) and np.abs(fleet.omega).max() > 2.5
    obs = venv.reset(seed=11)[0]
    error_angle = 2 * np.arcsin(np.minimum(1, np.linalg.norm(obs[:, :3], axis=1) / 2))
    assert error_angle.max() <= 0.2 + 1e-6
    # Each drawn body is rigid (the triangle inequalities hold for every corner).
    j = inertia
    assert np.all(j[:, 0] + j[:, 1] >= j[:, 2]) and np.all(j[:, 1] + j[:, 2] >= j[:, 0])


@pytest.mark.parametrize('options, name', [
    ({'step_size': 0.5}, 'step_size'),
    ({'max_torque': [0.1, -0.1, 0.1]}, 'max_torque'),
    ({'duration': 0.0}, 'duration'),
    ({'initial_angle': 4.0}, 'initial_angle'),
    ({'inertia_scale': [2.0, 1.0]}, 'inertia_scale'),
    ({'inertia_range': [[0.001, 0.001, 0.001], [0.001, 0.001, 0.003]]}, 'inertia'),
    ({'wind': 1.0}, 'wind'),
])
def test_bad_options_are_refused_naming_the_option(options, name):
    with pytest.raises(ParameterError, match=f"'{name}'"):
        gymnasium.make(ENV_ID, **options)
    with pytest.raises(ParameterError, match=f"'{name}'"):
        make_vec(2, **options)


def test_step_size_and_limits_are_options():
    env = gymnasium.make(ENV_ID, step_size=0.005, duration=1.0,
                         max_angular_velocity=[10.0, 10.0, 10.0])
    assert env.unwrapped.config.max_steps == 200
    assert env.observation_space.high[3] == 10.0
    env.reset(options={'angular_velocity': (1.0, 0.0, 0.0)})
    env.step(np.zeros(3, np.float32))
    # One torque-free step about a principal axis: omega unchanged, the attitude turns by h.
    assert env.unwrapped.state['angular_velocity'] == (1.0, 0.0, 0.0)
    assert env.unwrapped.state['orientation'][0] == pytest.approx(math.sin(0.005 / 2))


def test_rgb_array_render_draws_the_attitude():
    env = gymnasium.make(ENV_ID, render_mode='rgb_array')
    env.reset(options={'orientation': (0.0, 0.0, 0.0, 1.0)})
    level = env.render()
    env.reset(options={'orientation': (math.sin(0.5), 0.0, 0.0, math.cos(0.5))})
    tilted = env.render()
    assert level.shape == tilted.shape and level.shape[2] == 3 and level.dtype == np.uint8
    assert np.mean(level != tilted) > 0.001
    venv = make_vec(3, render_mode='rgb_array', render_envs=2)
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and frames[0].shape == level.shape
    plain = gymnasium.make(ENV_ID)
    plain.reset(seed=0)
    assert plain.render() is None


def test_the_example_training_loop_beats_the_zero_action_policy(tmp_path):
    path = os.path.join(REPO, 'examples',
                        'cem_attitude.py')
    spec = importlib.util.spec_from_file_location('cem_attitude', path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    lines = []
    result = example.train(generations=6, population=24, episodes=4, seed=3, log=lines.append)
    assert len(result['curve']) == 6 and len(lines) == 8
    # The learnt linear policy beats doing nothing on the same evaluation episodes by far.
    assert result['curve'][-1] > 0.1 * result['zero']
    # The PD baseline (the reference attitude controller) on the same evaluation episodes, printed.
    assert result['pd'] > 0.1 * result['zero']
    assert any(line.startswith('PD controller') and f'{result["pd"]:.1f}' in line
               for line in lines)
    example.plot(result, tmp_path / 'curve.png')
    assert (tmp_path / 'curve.png').stat().st_size > 1000


def test_the_node_stepper_and_dynamics_agree_on_what_a_command_does():
    # The physics behind both: the env's step is the dynamics' attitude step and clamp.
    env = gymnasium.make(ENV_ID)
    env.reset(options={'angular_velocity': (1.0, -2.0, 0.5), 'orientation': (0, 0, 0, 1.0)})
    env.step(np.array([0.3, 0.0, -0.2], np.float32))
    torque = (float(np.float32(0.3)) * 0.1, 0.0, float(np.float32(-0.2)) * 0.1)
    omega, q = rigid_body.rk4_step_attitude((1.0, -2.0, 0.5), (0.0, 0.0, 0.0, 1.0),
                                            (0.002, 0.002, 0.004), torque, 0.0125)
    assert env.unwrapped.state['angular_velocity'] == omega
    assert env.unwrapped.state['orientation'] == q


# The fidelity models as options -----------------------------------------------------------

# Not the study's planar body (J_x + J_y = J_z), so that every product of inertia may be on.
BODY = [0.0022, 0.0025, 0.0035]
TURBULENCE = {'sigma': [0.01, 0.02, 0.01], 'correlation_time': [0.2, 0.3, 0.2]}
MODELS = {
    'lag': {'actuator_time_constant': 0.02},
    'tensor': {'inertia_products': [0.0002, 0.0001, -0.0001]},
    'gyro': {'gyro_noise_density': 0.003, 'gyro_bias_random_walk': 0.0005,
             'gyro_bias': [0.01, 0.0, -0.02]},
    'turbulence': {'turbulence': TURBULENCE},
}
MODELS['all'] = {k: v for options in list(MODELS.values()) for k, v in options.items()}


def simulator_twin(env, options, omega0, q0):
    """Return a Simulator with the env's options and seeds, and the turbulence profile."""
    from quad_attitude_sim.sim import profiles
    state = env.unwrapped.state
    values = {k: v for k, v in options.items() if k != 'turbulence'}
    values.update(initial_angular_velocity=list(omega0), initial_orientation=list(q0),
                  noise_seed=state.get('noise_seed', 0))
    sim = Simulator(params.validate(values))
    profile = None
    if 'turbulence' in options:
        profile = profiles.from_dict({'profile': 'turbulence', **options['turbulence'],
                                      'sample_time': env.unwrapped.config.sim.step_size,
                                      'seed': state['turbulence_seed']})
    return sim, profile


@pytest.mark.parametrize('model', list(MODELS))
def test_attitude_env_with_a_model_on_steps_the_simulator_with_it_bit_for_bit(model):
    # As the ideal plant's test: saturation and the rate clamp acting, 200 steps; the
    # Simulator gets the env's per-episode noise seed as noise_seed and the turbulence as
    # the profile with the env's seed, sampled at the start of every step.
    options = {'inertia': BODY, 'max_torque': [0.1, 0.08, 0.05], **MODELS[model]}
    omega0, q0 = (25.0, -3.0, 1.0), (0.1, -0.3, 0.2, 0.9)
    env = gymnasium.make(ENV_ID, **options)
    env.reset(seed=4, options={'angular_velocity': omega0, 'orientation': q0,
                               'setpoint': (0.0, 0.0, 0.0, 1.0)})
    sim, profile = simulator_twin(env, options, omega0, q0)
    h = env.unwrapped.config.sim.step_size
    rng = np.random.default_rng(4)
    clamped = 0
    for k in range(200):
        action = rng.uniform([-0.3, -1.3, -1.3], 1.3).astype(np.float32)
        sim.command_torque([float(min(1.0, max(-1.0, a))) * m
                            for a, m in zip(action, options['max_torque'])])
        if profile is not None:
            sim.apply_disturbance(profile(k * h))
        result = sim.step()
        obs, reward, terminated, *_ = env.step(action)
        state = env.unwrapped.state
        assert state['angular_velocity'] == result.angular_velocity, k
        assert state['orientation'] == result.orientation, k
        assert terminated == result.clamped
        clamped += result.clamped
        if 'actuator_time_constant' in options:
            assert state['actuator_torque'] == result.applied_torque
        if 'turbulence' in options:
            assert state['disturbance'] == profile((k + 1) * h)   # the next step's
        # The observed rates are the gyro's reading (the truth with the gyro off).
        assert tuple(obs[3:6]) == tuple(np.float32(result.measured_angular_velocity))
        if 'gyro_noise_density' in options:
            assert state['measured_angular_velocity'] == result.measured_angular_velocity
            assert result.measured_angular_velocity != result.angular_velocity
    assert clamped > 0


def test_check_env_passes_with_every_model_on_and_the_vector_env_conforms():
    env = gymnasium.make(ENV_ID, inertia=BODY, **MODELS['all'])
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    # The gyro's reading has no bound: the rates' part of the space is unbounded.
    assert np.all(np.isinf(env.observation_space.high[3:6]))
    venv = make_vec(8, inertia=BODY, **MODELS['all'])
    obs, _ = venv.reset(seed=1)
    obs, reward, terminated, truncated, _ = venv.step(venv.action_space.sample())
    assert venv.observation_space.contains(obs) and reward.dtype == np.float64


def test_models_are_seeded_by_reset_and_leave_the_episodes_draws_alone():
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, (60, 3)).astype(np.float32)
    options = {'inertia': BODY, **MODELS['all']}
    first = run(gymnasium.make(ENV_ID, **options), actions, 7)
    again = run(gymnasium.make(ENV_ID, **options), actions, 7)
    other = run(gymnasium.make(ENV_ID, **options), actions, 8)
    assert repr(first) == repr(again) and repr(first) != repr(other)
    # The seeds are drawn after the episode's own draws: the same setpoint, attitude and
    # rates as with every model off; each episode draws new seeds.
    on, off = gymnasium.make(ENV_ID, **options), gymnasium.make(ENV_ID, inertia=BODY)
    on.reset(seed=9)
    off.reset(seed=9)
    for key in ('angular_velocity', 'orientation', 'setpoint', 'inertia'):
        assert on.unwrapped.state[key] == off.unwrapped.state[key]
    seeds = on.unwrapped.state['noise_seed'], on.unwrapped.state['turbulence_seed']
    on.reset()
    assert (on.unwrapped.state['noise_seed'], on.unwrapped.state['turbulence_seed']) != seeds
    # Vector env: seeded runs repeat, auto-resets included.
    vector_actions = rng.uniform(-1, 1, (30, 16, 3)).astype(np.float32)
    a = run(make_vec(16, duration=0.1, **options), vector_actions, 3)
    b = run(make_vec(16, duration=0.1, **options), vector_actions, 3)
    assert repr(a) == repr(b)


def test_vector_env_with_the_models_gives_the_bits_of_single_envs():
    n = 5
    rng = np.random.default_rng(6)
    omega = rng.uniform(-2, 2, (n, 3))
    q = rng.normal(size=(n, 4))
    r = rng.normal(size=(n, 4))
    inertia = np.array([BODY] * n) * rng.uniform(0.8, 1.2, (n, 1))
    noise, gusts = np.arange(n) + 10, np.arange(n) + 20
    options = {'inertia': BODY, **MODELS['all']}
    venv = make_vec(n, **options)
    venv.reset(options={'angular_velocity': omega, 'orientation': q, 'setpoint': r,
                        'inertia': inertia, 'noise_seed': noise, 'turbulence_seed': gusts})
    singles = [gymnasium.make(ENV_ID, **options) for _ in range(n)]
    for i, env in enumerate(singles):
        env.reset(options={'angular_velocity': omega[i], 'orientation': q[i],
                           'setpoint': r[i], 'inertia': inertia[i], 'noise_seed': noise[i],
                           'turbulence_seed': gusts[i]})
    for _ in range(40):
        actions = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        obs, reward, *_ = venv.step(actions)
        for i, env in enumerate(singles):
            o, rw, *_ = env.step(actions[i])
            assert np.array_equal(o, obs[i]) and rw == reward[i]


def at_rest(n, **options):
    """Return a vector env of n vehicles at rest on their setpoints, reset with seed 12."""
    venv = make_vec(n, initial_rate=0.0, initial_angle=0.0, duration=100.0, **options)
    venv.reset(seed=12)
    return venv


def test_gyro_white_noise_in_the_env_has_the_documented_statistics():
    # At rest with zero action the truth stays exactly zero, so the observed rates are the
    # white noise alone: N / sqrt(h) per sample, independent across steps and vehicles.
    n, steps, density = 512, 100, 0.003
    venv = at_rest(n, gyro_noise_density=density)
    zero = np.zeros((n, 3), dtype=np.float32)
    samples = np.array([venv.step(zero)[0][:, 3:6] for _ in range(steps)], dtype=float)
    assert np.all(venv.unwrapped._fleet.omega == 0.0)
    sigma = density / math.sqrt(0.0125)
    m = samples.size
    # The sample standard deviation of m normals has a relative standard error
    # 1 / sqrt(2 m) = 0.18 % here: 1.5 % is more than 8 of them.
    assert abs(samples.std() / sigma - 1.0) < 0.015
    assert abs(samples.mean()) < 6.0 * sigma / math.sqrt(m)
    # Correlations (between neighbouring vehicles; between successive steps) of m / 2
    # pairs have a standard error 1 / sqrt(m / 2) = 0.0047 at most: 0.03 is over 6.
    across = np.corrcoef(samples[:, 0::2].ravel(), samples[:, 1::2].ravel())[0, 1]
    along = np.corrcoef(samples[:-1].ravel(), samples[1:].ravel())[0, 1]
    assert abs(across) < 0.03 and abs(along) < 0.03


def test_gyro_bias_random_walk_in_the_env_spreads_as_b_sqrt_t():
    # B alone: after k samples each vehicle's bias, observed as its rate at rest, is
    # normal with variance B^2 k h. The sample variance of m such values has a relative
    # standard error sqrt(2 / m) = 1.3 % for m = 4096 x 3: 8 % is over 6 of them.
    n, steps, walk = 4096, 40, 0.0005
    venv = at_rest(n, gyro_bias_random_walk=walk)
    zero = np.zeros((n, 3), dtype=np.float32)
    for _ in range(steps):
        obs = venv.step(zero)[0]
    bias = venv.unwrapped._fleet.gyro.bias.T
    assert np.array_equal(obs[:, 3:6], bias.astype(np.float32))
    assert abs(np.var(bias) / (walk * walk * steps * 0.0125) - 1.0) < 0.08


def test_turbulence_in_the_env_has_sigma_and_the_autocorrelation_of_its_correlation_time():
    # The turbulence torque of every vehicle: stationary from its first sample, standard
    # deviation sigma, autocorrelation exp(-lag / tau_c); the vehicles' paths independent.
    n, steps, sigma, tau_c, h = 1024, 400, 0.01, 0.2, 0.0125
    venv = at_rest(n, turbulence={'sigma': [sigma] * 3, 'correlation_time': [tau_c] * 3})
    fleet = venv.unwrapped._fleet
    zero = np.zeros((n, 3), dtype=np.float32)
    record = []
    for _ in range(steps):
        record.append(fleet.turbulence.torque.copy())
        venv.step(zero)
    x = np.array(record)   # (steps, 3, n)
    phi = math.exp(-h / tau_c)
    growth = (1 + phi * phi) / (1 - phi * phi)   # sum over lags of the AR(1)'s rho^2
    # The sample variance of m values of an AR(1) has a relative standard error
    # sqrt(2 growth / m) (0.51 % here, m = 1.2e6); the standard deviation's is half of it
    # (0.26 %): the bound 2 % is 7.8 of them.
    se_std = 0.5 * math.sqrt(2 * growth / x.size)
    assert abs(x.std() / sigma - 1.0) < 0.02 and 0.02 > 7.5 * se_std
    lag = round(tau_c / h)
    # Bartlett's variance of the lag-k autocorrelation of an AR(1): (growth (1 - phi^2k)
    # - 2 k phi^2k) / m, a standard error 0.0028 here: the bound 0.02 is 7 of them.
    pairs = x[lag:].size
    se_r = math.sqrt((growth * (1 - phi ** (2 * lag)) - 2 * lag * phi ** (2 * lag)) / pairs)
    r = np.sum(x[:-lag] * x[lag:]) / np.sum(x * x) * x.size / pairs
    assert abs(r - math.exp(-1.0)) < 0.02 and 0.02 > 6.5 * se_r
    # Two vehicles' independent paths: the correlation of m / 2 pairs has a standard
    # error sqrt(growth / (m / 2)) = 0.0051: the bound 0.035 is 6.9 of them.
    se_cross = math.sqrt(growth / (x.size / 2))
    cross = np.corrcoef(x[:, :, 0::2].ravel(), x[:, :, 1::2].ravel())[0, 1]
    assert abs(cross) < 0.035 and 0.035 > 6.5 * se_cross
    # The torque acts: a vehicle at rest is turned by it.
    assert np.all(np.abs(fleet.omega).max(axis=0) > 0.0)


def test_domain_randomisation_with_products_factorises_every_drawn_tensor():
    products = [0.0002, 0.0001, -0.0001]
    venv = make_vec(64, inertia=BODY, inertia_products=products,
                    inertia_range=[[0.0020, 0.0023, 0.0033], [0.0024, 0.0027, 0.0037]],
                    inertia_scale=[0.5, 2.0])
    venv.reset(seed=13)
    fleet = venv.unwrapped._fleet
    for i in range(64):
        inertia = fleet.inertia[:, i]
        # The products are the option's times the vehicle's drawn scale factor...
        scale = fleet.tensor[0:3, i] / np.array(products)
        assert 0.5 <= scale[0] <= 2.0 and np.allclose(scale, scale[0], rtol=1e-15, atol=0)
        # ... and the factor is InertiaTensor.of's, to the bit.
        tensor = rigid_body.InertiaTensor.of(inertia, fleet.tensor[0:3, i])
        assert tuple(fleet.tensor[:, i]) == tensor[3:]
        # Every drawn tensor is a rigid body: positive definite and the triangle inequality.
        moments = np.linalg.eigvalsh(np.array(tensor.matrix()))
        assert moments.min() > 0.0 and moments[0] + moments[1] >= moments[2] * (1 - 1e-12)


@pytest.mark.parametrize('options, name', [
    ({'actuator_time_constant': 0.001}, 'actuator_time_constant'),
    ({'actuator_time_constant': -1.0}, 'actuator_time_constant'),
    ({'inertia_products': [0.0, 0.0003, 0.0]}, 'inertia_products'),   # planar study body
    ({'inertia': BODY, 'inertia_products': [0.003, 0.0, 0.0]}, 'inertia_products'),
    ({'gyro_noise_density': -0.1}, 'gyro_noise_density'),
    ({'gyro_bias': [0.0, 0.0]}, 'gyro_bias'),
    ({'turbulence': {'sigma': [0.01, 0.01, -0.01]}}, 'turbulence.sigma'),
    ({'turbulence': {'correlation_time': [0.0, 0.2, 0.2]}}, 'turbulence.correlation_time'),
    ({'turbulence': {'seed': 3}}, 'turbulence.seed'),
    ({'turbulence': {'sample_time': 0.01}}, 'turbulence.sample_time'),
    ({'turbulence': 0.01}, 'turbulence'),
    ({'noise_seed': 3}, 'noise_seed'),
    ({'inertia': BODY, 'inertia_products': [0.0004, 0.0, 0.0],
      'inertia_range': [[0.0003, 0.0025, 0.0035], [0.0023, 0.0025, 0.0035]]}, 'inertia'),
])
def test_bad_model_options_are_refused_naming_the_option(options, name):
    with pytest.raises(ParameterError, match=f"'{name}'"):
        gymnasium.make(ENV_ID, **options)
    with pytest.raises(ParameterError, match=f"'{name}'"):
        make_vec(2, **options)


def test_an_explicit_inertia_whose_tensor_is_not_positive_definite_changes_nothing():
    env = gymnasium.make(ENV_ID, inertia=BODY, inertia_products=[0.0002, 0.0, 0.0])
    env.reset(seed=0)
    before = env.unwrapped.state
    with pytest.raises(ParameterError, match="'inertia'.*not positive definite"):
        env.reset(options={'inertia': (0.00001, 0.0025, 0.0035)})
    assert env.unwrapped.state == before
