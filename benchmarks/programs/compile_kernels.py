"""
The first call of one model combination of the compiled kernels, in a fresh process.

    python3 compile_kernels.py warm|COMBINATION

``warm`` compiles (or loads) every signature the package uses, as ``make warm`` does but
in this one process, and prints its seconds and the number of signatures. A combination
(see COMBINATIONS) makes its first call on one vehicle and prints the seconds of the
imports and of that call. With an empty numba cache the call compiles; after the set-up it
loads.
"""

import json
import sys
import time

import numpy as np


def _rk4(tensor=False, lag=False):
    from quad_attitude_sim.physics import compiled
    one, q = np.ones((3, 1)), np.zeros((4, 1))
    q[3] = 1.0
    if not tensor and not lag:
        compiled.rk4_rows((one.copy(), one, q, np.full(3, np.inf)), (one, one, one), 0.01, 1,
                          np.empty((0, 1, 3)))
        return
    compiled.rk4(compiled.Body(one.copy(), one, q), one, 0.01,
                 tensor=compiled.tensor_rows(one, np.array([1e-4, 0.0, 0.0])) if tensor else None,
                 lag=compiled.Lag(np.zeros((3, 1)), 0.02) if lag else None)


def _changes(tensor, lag):
    changes = {}
    if tensor:
        changes['inertia_products'] = [1e-4, 0.0, 0.0]
    if lag:
        changes['actuator_time_constant'] = 0.02
    return changes


def _batch(tensor=False, lag=False):
    from quad_attitude_sim.sim import batch, params
    batch.BatchPlant([params.defaults().with_changes(**_changes(tensor, lag))]).step(
        np.zeros((3, 1)))


def _env(tensor=False, lag=False):
    from quad_attitude_sim.envs.attitude import AttitudeVectorEnv
    env = AttitudeVectorEnv(num_envs=1, **_changes(tensor, lag))
    env.reset(seed=0)
    env.step(np.zeros((1, 3), dtype=np.float32))


# name: the first call of that combination (the ideal plant's is the reference).
COMBINATIONS = {
    'ideal': lambda: _rk4(),
    'rk4 tensor': lambda: _rk4(tensor=True),
    'rk4 lag': lambda: _rk4(lag=True),
    'rk4 tensor+lag': lambda: _rk4(tensor=True, lag=True),
    'batch ideal': lambda: _batch(),
    'batch tensor': lambda: _batch(tensor=True),
    'batch lag': lambda: _batch(lag=True),
    'batch tensor+lag': lambda: _batch(tensor=True, lag=True),
    'env ideal': lambda: _env(),
    'env tensor': lambda: _env(tensor=True),
    'env lag': lambda: _env(lag=True),
    'env tensor+lag': lambda: _env(tensor=True, lag=True),
}


def main(what):
    """Run warm or one combination's first call; print one JSON line; return 0."""
    start = time.perf_counter()
    import numba  # noqa: F401  (its import is timed)
    imported = time.perf_counter()
    if what == 'warm':
        from quad_attitude_sim.cli import warm
        count, seconds, _ = warm.warm()
        print(json.dumps({'numba_import_s': imported - start, 'seconds': seconds,
                          'signatures': count}))
        return 0
    from quad_attitude_sim.physics import compiled  # noqa: F401  (its import is timed)
    loaded = time.perf_counter()
    COMBINATIONS[what]()
    done = time.perf_counter()
    print(json.dumps({'numba_import_s': imported - start, 'module_import_s': loaded - imported,
                      'first_call_s': done - loaded}))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1]))
