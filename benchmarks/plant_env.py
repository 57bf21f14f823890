"""
BatchPlant.step against the vector environment's step(), with the rotors, in one run.

Two figures, interleaved round-robin after a warm-up so that load on the machine falls
on both alike: :meth:`..sim.batch.BatchPlant.step` of N vehicles with the rotors and the
vector environment's ``step()`` of N vehicles with the rotors, each in ns per body-step;
their ratio (target <= 1: the plant step is no slower than the env's, which also
observes and rewards); and the environment's cost of one ``step()`` call of one vehicle
in us (target <= 50: the call's fixed cost).

    python3 -m benchmarks.plant_env              # N = 100k
    python3 -m benchmarks.plant_env --n 10000
"""

import argparse
import math
import statistics

import numpy as np

from quad_attitude_sim.sim import params

from .common import interleaved

TARGETS = {'BatchPlant.step / env step (ns per body-step)': 1.0,
           'env step() of one vehicle (us)': 50.0}


def bench_plant_env(n=100_000, steps=20, single_steps=2_000, repeats=5):
    """Return {figure: median}: ns per body-step of each, their ratio, the env's call in us."""
    import gymnasium
    import quad_attitude_sim.envs  # noqa: F401  (registers the environment)
    from quad_attitude_sim.sim.batch import BatchPlant
    hover = math.sqrt(0.5 * 9.80665 / 4.0 / params.defaults().thrust_coefficient)
    p = params.defaults().with_changes(actuation='motors', initial_rotor_speeds=[hover] * 4,
                                       initial_angular_velocity=[0.3, -0.2, 0.1])
    plant = BatchPlant([p] * n)
    plant.prepare()
    rng = np.random.default_rng(1)
    command = np.ascontiguousarray(hover + rng.uniform(-2.0, 2.0, (4, n)))
    envs = {}
    for count in (n, 1):
        envs[count] = gymnasium.make_vec(quad_attitude_sim.envs.ENV_ID, num_envs=count,
                                         vectorization_mode='vector_entry_point',
                                         actuation='motors')
        envs[count].reset(seed=0)
    actions = {count: rng.uniform(-0.1, 0.1, (count, 4)).astype(np.float32)
               for count in envs}

    def run_plant():
        for _ in range(steps):
            plant.step(command)

    def run_env():
        for _ in range(steps):
            envs[n].step(actions[n])

    def run_single():
        for _ in range(single_steps):
            envs[1].step(actions[1])

    seconds, _ = interleaved({'plant': run_plant, 'env': run_env, 'single': run_single},
                             repeats)
    plant_ns = statistics.median(seconds['plant']) / (steps * n) * 1e9
    env_ns = statistics.median(seconds['env']) / (steps * n) * 1e9
    assert not plant.diverged.any()
    return {'BatchPlant.step (ns per body-step)': plant_ns,
            'env step (ns per body-step)': env_ns,
            'BatchPlant.step / env step (ns per body-step)': plant_ns / env_ns,
            'env step() of one vehicle (us)':
                statistics.median(seconds['single']) / single_steps * 1e6}


def main():
    """Print the figures and whether each target is met."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--n', type=int, default=100_000)
    args = parser.parse_args()
    for name, value in bench_plant_env(args.n).items():
        target = TARGETS.get(name)
        verdict = 'met' if target is not None and value <= target else 'not met'
        met = '' if target is None else f'  (target <= {target:g}: {verdict})'
        print(f'{name}: {value:.3g}{met}')


if __name__ == '__main__':
    main()
