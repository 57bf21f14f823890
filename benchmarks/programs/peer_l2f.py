"""
RLtools' l2f vector step, timed per body-step; run in a venv of its own by benchmarks/peers.py.

Prints one JSON line: ns per body-step (median of the repeats) for N vehicles as N / 8192
vectors of l2f's largest compiled batch (8192), one ``vector.step`` per vector per step, at
l2f's defaults (float32 actions, RK4 at its 100 Hz integration step). Run with
OMP_NUM_THREADS=1 for one thread. Arguments: N, steps, repeats.
"""

import json
import statistics
import sys
import time

import numpy as np


def main(argv):
    """Time l2f's vector step over N vehicles and print the figure as JSON."""
    import l2f
    from l2f import vector8192 as vector
    n, steps, repeats = (int(a) for a in argv[:3])
    width = 8192
    banks = max(1, round(n / width))
    device = l2f.Device()
    sets = []
    for b in range(banks):
        rng, env = vector.VectorRng(), vector.VectorEnvironment()
        params, state, next_state = (vector.VectorParameters(), vector.VectorState(),
                                     vector.VectorState())
        vector.initialize_rng(device, rng, b)
        vector.initialize_environment(device, env)
        vector.sample_initial_parameters(device, env, params, rng)
        vector.initial_state(device, env, params, state)
        sets.append((rng, env, params, state, next_state))
    probe = np.zeros((width, 4), dtype=np.float32)
    try:
        vector.step(device, *sets[0][1:3], sets[0][3], probe, sets[0][4], sets[0][0])
        dtype = np.float32
    except (RuntimeError, TypeError):
        dtype = np.float64
    action = np.full((width, 4), 0.1, dtype=dtype)

    def run():
        for _ in range(steps):
            for rng, env, params, state, next_state in sets:
                vector.step(device, env, params, state, action, next_state, rng)
                state.assign(next_state)

    run()
    figures = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        figures.append((time.perf_counter() - start) / (banks * width * steps) * 1e9)
    print(json.dumps({'peer': 'l2f', 'ns_per_body_step': statistics.median(figures),
                      'all': figures, 'n': banks * width, 'steps_per_call': 1,
                      'model': f'l2f defaults, {np.dtype(dtype).name} actions'}))


if __name__ == '__main__':
    main(sys.argv[1:])
