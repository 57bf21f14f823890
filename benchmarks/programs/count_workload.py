"""
One workload of :mod:`benchmarks.instructions`, repeated, for callgrind to count.

    python3 count_workload.py CASE REPS

Run with the tree to measure as the working directory: the set-up comes from that tree's
own ``benchmarks`` helpers (``benchmarks.step``, ``benchmarks.rotors``,
``benchmarks.envs``), so each tree is measured through its own API. The case's set-up
and a warm-up of WARM repetitions run first, then REPS repetitions (0 counts the set-up
alone; the difference of two counts is the repetitions').
"""

import os
import sys

sys.path.insert(0, os.getcwd())

import numpy as np  # noqa: E402

WARM = 3
# The vector env's and the kernel's sizes (the kernel smaller than the timed bench's 1e5:
# a count needs no long run, and callgrind runs it about 50 x slower).
ENV_N = 4096
KERNEL_N = 10_000


def _simulator(name):
    """Return Simulator.step of the timed bench's variant name (``step.VARIANTS``)."""
    from benchmarks.step import make_simulator, VARIANTS
    changes, torque = next((c, t) for n, c, t in VARIANTS if n == name)
    sim = make_simulator(changes)
    sim.reset()
    sim.command_torque(torque)
    return sim.step


def _kernel(motors):
    from benchmarks.rotors import _kernel_rows
    from quad_attitude_sim.sim.batch import plant_rows
    args, _ = _kernel_rows(KERNEL_N, motors)
    return lambda: plant_rows(*args)


def _vector_env(model):
    import gymnasium
    import quad_attitude_sim.envs  # noqa: F401  (registers the environment)
    from benchmarks.envs import ENV_ID, ENV_MODELS
    venv = gymnasium.make_vec(ENV_ID, num_envs=ENV_N, vectorization_mode='vector_entry_point',
                              **({} if model == 'off' else ENV_MODELS[model]))
    venv.reset(seed=0)
    actions = np.random.default_rng(2).uniform(-1.0, 1.0, (64, ENV_N, 3)).astype(np.float32)
    count = iter(range(1 << 62))
    return lambda: venv.step(actions[next(count) & 63])


def _single_env():
    import gymnasium
    import quad_attitude_sim.envs  # noqa: F401
    from benchmarks.envs import ENV_ID
    env = gymnasium.make(ENV_ID)
    env.reset(seed=0)
    actions = [np.float32(v) for v in np.random.default_rng(1).uniform(-1, 1, (64, 3))]
    count = iter(range(1 << 62))

    def step():
        _, _, terminated, truncated, _ = env.step(actions[next(count) & 63])
        if terminated or truncated:
            env.reset()
    return step


def _rk4(attitude):
    from benchmarks.common import H, OMEGA0, STUDY_J, TORQUE
    from quad_attitude_sim.physics import rigid_body
    if not attitude:
        return lambda: rigid_body.rk4_step(OMEGA0, STUDY_J, TORQUE, H)
    return lambda: rigid_body.rk4_step_attitude(OMEGA0, (0.0, 0.0, 0.0, 1.0), STUDY_J, TORQUE, H)


def _rotors_simulator(motors):
    from benchmarks.rotors import _simulator
    return _simulator(motors).step


def workload(case):
    """Return the zero-argument callable of one repetition of case (see CASES)."""
    kind, _, name = case.partition(':')
    if kind == 'Simulator.step':
        return _simulator(name)
    if kind == 'Simulator.step rotors bench':
        return _rotors_simulator(name == 'motors')
    if kind == 'plant_rows':
        return _kernel(name == 'motors')
    if kind == 'vector env step':
        return _vector_env(name)
    if kind == 'AttitudeEnv step':
        return _single_env()
    if kind == 'rk4_step':
        return _rk4(name == 'attitude')
    raise SystemExit(f'unknown case {case!r}')


def main():
    """Set case up, warm it, then run it REPS times (the command line's)."""
    case, reps = sys.argv[1], int(sys.argv[2])
    run = workload(case)
    for _ in range(WARM):
        run()
    for _ in range(reps):
        run()


if __name__ == '__main__':
    main()
