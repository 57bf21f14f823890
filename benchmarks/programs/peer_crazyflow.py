"""
Crazyflow's batched step, timed per body-step; run in a venv of its own by benchmarks/peers.py.

Prints one JSON line: ns per body-step (median of the repeats), with N worlds of one drone,
``sim.step(scan)`` per call (a jax scan of scan steps), at Crazyflow's defaults: float32,
explicit Euler at 500 Hz, its default dynamics and control. Arguments: N, scan, repeats.
"""

import json
import statistics
import sys
import time


def main(argv):
    """Time Crazyflow's Sim.step over N worlds and print the figure as JSON."""
    import jax
    from crazyflow.sim import Sim
    n, scan, repeats = (int(a) for a in argv[:3])
    jax.config.update('jax_platform_name', 'cpu')
    sim = Sim(n_worlds=n, n_drones=1, device='cpu')
    sim.reset()
    sim.step(scan)  # compiles
    jax.block_until_ready(sim.data)
    figures = []
    for _ in range(repeats):
        start = time.perf_counter()
        sim.step(scan)
        jax.block_until_ready(sim.data)
        figures.append((time.perf_counter() - start) / (n * scan) * 1e9)
    print(json.dumps({'peer': 'crazyflow', 'ns_per_body_step': statistics.median(figures),
                      'all': figures, 'n': n, 'steps_per_call': scan,
                      'model': f'{sim.dynamics} dynamics, {sim.control} control, '
                               f'{sim.integrator} at {sim.freq} Hz, float32'}))


if __name__ == '__main__':
    main(sys.argv[1:])
