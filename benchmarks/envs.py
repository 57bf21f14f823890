"""
The Gymnasium environments' benchmarks, each against a baseline of the same run.

* ``vector_env``: one ``step()`` of the native vector env at 4096 vehicles against
  one bare kernel call for the same N, and against
  :class:`baselines.NumpyAttitudeVectorEnv`, the same task written the obvious way
  in numpy (one expression per RK4 stage and per observation or reward term); the
  single ``AttitudeEnv`` through ``gymnasium.make`` (wrappers included) against
  :func:`rigid_body.rk4_step_attitude`.
* ``vector_env_models``: one ``step()`` of the vector env with each fidelity model
  on (and all of them) against the env with none, and the single ``AttitudeEnv``
  with all of them against none. No targets: the figures of the models' cost.

Figures are microseconds per ``step()`` (all N vehicles) and env-steps per second;
repeats are interleaved (:func:`common.interleaved`).
"""

import numpy as np
from quad_attitude_sim.physics import rigid_body

from .baselines import NumpyAttitudeVectorEnv
from .common import H, interleaved, OMEGA0, stats, STUDY_J, table_row, TORQUE

ENV_ID = 'quad_attitude_sim/Attitude-v0'

CONFIG = {
    'full': {'env_n': 4096, 'env_steps': 200, 'env_repeats': 5, 'single_env_steps': 20_000},
    'smoke': {'env_n': 64, 'env_steps': 5, 'env_repeats': 2, 'single_env_steps': 200},
}

# (ratio, relation, limit, what it says).
TARGETS = (
    ('vector_env step / bare kernel', '<=', 3.0, 'step() <= 3 x one bare kernel call'),
    ('vector_env steps/s / numpy vector env', '>=', 5.0, '>= 5 x a plain numpy vector env'),
    ('AttitudeEnv make step / rk4_step_attitude', '<=', 6.0,
     'env.step() <= 6 x rk4_step_attitude'),
)


def bench_envs(n, steps, repeats, single_steps):
    """Return the vector env, the bare kernel, the numpy env and the single env's figures."""
    import gymnasium
    import quad_attitude_sim.envs  # noqa: F401  (registers the environment)
    from quad_attitude_sim.physics import compiled
    venv = gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode='vector_entry_point')
    venv.reset(seed=0)
    numpy_env = NumpyAttitudeVectorEnv(n, venv.unwrapped.config)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1.0, 1.0, (steps, n, 3)).astype(np.float32)
    fleet = venv.unwrapped._fleet
    omega, q = fleet.omega.copy(), fleet.orientation.copy()
    inertia, torque = fleet.inertia.copy(), np.full((3, n), 1e-3)
    inf, nothing = np.full(3, np.inf), np.empty((0, n, 3))
    body, torques = (omega, inertia, q, inf), (torque, torque, torque)

    def run_vector():
        for a in actions:
            venv.step(a)

    def run_bare():
        for _ in range(steps):
            compiled.rk4_rows(body, torques, H, 1, nothing)

    def run_numpy():
        for a in actions:
            numpy_env.step(a)

    seconds, _ = interleaved({'vector_env': run_vector, 'bare_kernel': run_bare,
                              'numpy_vector_env': run_numpy}, repeats)
    per_step = {name: stats([s / steps * 1e6 for s in values])
                for name, values in seconds.items()}

    env = gymnasium.make(ENV_ID)
    env.reset(seed=0)
    single_actions = [np.float32(v) for v in rng.uniform(-1, 1, (64, 3))]

    def run_single_env():
        for k in range(single_steps):
            _, _, terminated, truncated, _ = env.step(single_actions[k & 63])
            if terminated or truncated:
                env.reset()

    def run_attitude_step():
        w, qq = OMEGA0, (0.0, 0.0, 0.0, 1.0)
        for _ in range(single_steps):
            w, qq = rigid_body.rk4_step_attitude(w, qq, STUDY_J, TORQUE, H)

    seconds, _ = interleaved({'attitude_env_make_step': run_single_env,
                              'rk4_step_attitude': run_attitude_step}, repeats)
    single = {name: stats([s / single_steps * 1e6 for s in values])
              for name, values in seconds.items()}
    venv.close()
    env.close()
    return {'num_envs': n, 'steps': steps, 'step_us': per_step,
            'env_steps_per_s': {name: n / (per_step[name]['median'] * 1e-6)
                                for name in ('vector_env', 'numpy_vector_env')},
            'single_us': single}


ENV_MODELS = {
    'lag': {'actuator_time_constant': 0.02},
    'tensor': {'inertia_products': [1e-4, 0.0, 0.0]},
    'gyro': {'gyro_noise_density': 0.003, 'gyro_bias_random_walk': 0.0005},
    'turbulence': {'turbulence': {'sigma': [0.01] * 3, 'correlation_time': [0.2] * 3}},
}
ENV_MODELS['all'] = {k: v for options in list(ENV_MODELS.values()) for k, v in options.items()}


def bench_env_models(n, steps, repeats, single_steps):
    """Return us per step() of the envs with each fidelity model on, against none."""
    import gymnasium
    import quad_attitude_sim.envs  # noqa: F401  (registers the environment)
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1.0, 1.0, (steps, n, 3)).astype(np.float32)
    made = {'off': {}, **ENV_MODELS}
    venvs = {}
    for name, options in made.items():
        venvs[name] = gymnasium.make_vec(ENV_ID, num_envs=n,
                                         vectorization_mode='vector_entry_point', **options)
        venvs[name].reset(seed=0)

    def stepping(venv):
        def run():
            for a in actions:
                venv.step(a)
        return run

    seconds, _ = interleaved({name: stepping(v) for name, v in venvs.items()}, repeats)
    vector = {name: stats([s / steps * 1e6 for s in values]) for name, values in seconds.items()}
    singles = {name: gymnasium.make(ENV_ID, **made[name]) for name in ('off', 'all')}
    single_actions = [np.float32(v) for v in rng.uniform(-1, 1, (64, 3))]

    def single(env):
        env.reset(seed=0)

        def run():
            for k in range(single_steps):
                _, _, terminated, truncated, _ = env.step(single_actions[k & 63])
                if terminated or truncated:
                    env.reset()
        return run

    seconds, _ = interleaved({name: single(env) for name, env in singles.items()}, repeats)
    single_us = {name: stats([s / single_steps * 1e6 for s in values])
                 for name, values in seconds.items()}
    for env in list(venvs.values()) + list(singles.values()):
        env.close()
    return {'num_envs': n, 'steps': steps, 'step_us': vector, 'single_us': single_us}


# Hooks for bench.py -----------------------------------------------------------------

NAMES = ('envs',)


def run(config, wanted):
    """Run the benchmarks of this module named in wanted; return their raw results."""
    raw = {}
    if 'envs' in wanted:
        raw['envs'] = bench_envs(config['env_n'], config['env_steps'], config['env_repeats'],
                                 config['single_env_steps'])
        raw['env_models'] = bench_env_models(config['env_n'], config['env_steps'],
                                             config['env_repeats'], config['single_env_steps'])
    return raw


def add_figures(raw, out, ratios):
    """Add this module's keys to the report (out) and its ratios (costs)."""
    if 'envs' in raw:
        e = raw['envs']
        out['vector_env'] = {'num_envs': e['num_envs'],
                             'step_us': {k: v['median'] for k, v in e['step_us'].items()},
                             'env_steps_per_s': e['env_steps_per_s'],
                             'single_us': {k: v['median'] for k, v in e['single_us'].items()}}
        ratios['vector_env step / bare kernel'] = (e['step_us']['vector_env']['median']
                                                   / e['step_us']['bare_kernel']['median'])
        ratios['vector_env steps/s / numpy vector env'] = (
            e['env_steps_per_s']['vector_env'] / e['env_steps_per_s']['numpy_vector_env'])
        ratios['AttitudeEnv make step / rk4_step_attitude'] = (
            e['single_us']['attitude_env_make_step']['median']
            / e['single_us']['rk4_step_attitude']['median'])
    if 'env_models' in raw:
        m = raw['env_models']
        out['vector_env_models'] = {
            'num_envs': m['num_envs'],
            'step_us': {k: v['median'] for k, v in m['step_us'].items()},
            'single_us': {k: v['median'] for k, v in m['single_us'].items()}}
        for name, value in m['step_us'].items():
            if name != 'off':
                ratios[f'vector_env models {name} / off'] = (value['median']
                                                             / m['step_us']['off']['median'])
        ratios['AttitudeEnv models all / off'] = (m['single_us']['all']['median']
                                                  / m['single_us']['off']['median'])


def table(raw, ratios):
    """Return the printed lines of this module's figures."""
    lines = []
    if 'envs' in raw:
        e = raw['envs']
        n = e['num_envs']
        for name in ('vector_env', 'bare_kernel', 'numpy_vector_env'):
            note = (f'{e["env_steps_per_s"][name]:,.0f} env-steps/s'
                    if name in e['env_steps_per_s'] else '')
            lines.append(table_row(f'{name} step, {n} envs', e['step_us'][name], 'us/step', note))
        for name in ('attitude_env_make_step', 'rk4_step_attitude'):
            lines.append(table_row(f'single {name}', e['single_us'][name], 'us/step'))
    if 'env_models' in raw:
        m = raw['env_models']
        off = m['step_us']['off']['median']
        for name, value in m['step_us'].items():
            note = f'{m["num_envs"] / (value["median"] * 1e-6):,.0f} env-steps/s'
            if name != 'off':
                note += f', {value["median"] / off:.2f} x off'
            lines.append(table_row(f'vector_env models {name}, {m["num_envs"]} envs', value,
                                   'us/step', note))
        for name, value in m['single_us'].items():
            lines.append(table_row(f'single AttitudeEnv models {name}', value, 'us/step'))
    return lines
