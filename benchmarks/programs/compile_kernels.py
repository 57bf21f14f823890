"""
The compiled kernels' compile or cached-load times, in a fresh process.

    python3 compile_kernels.py all|one|none

Prints one JSON line, in seconds: numba's import, the kernel module's import,
compile_all(task=False) (the RK4 kernels), compile_all() (all kernels), and the
fidelity models' signatures (every one with 'all', a single one with 'one', the
smoke run's, none with 'none'); and the cache hits and misses of the RK4 dispatcher. With an empty
NUMBA_CACHE_DIR the times are compile times, with a warm one load times.
"""

import json
import sys
import time

import numpy as np


def main(models):
    """Compile or load the kernels, print the JSON line of their times; return 0."""
    start = time.perf_counter()
    import numba  # noqa: F401  (its import is timed)
    imported = time.perf_counter()
    from quad_attitude_sim.physics import compiled
    loaded = time.perf_counter()
    compiled.compile_all(task=False)
    physics = time.perf_counter()
    compiled.compile_all()
    done = time.perf_counter()
    if models == 'all':
        compiled.compile_all(models=True)
    elif models == 'one':
        # The smoke run: one of the models' signatures (all of them take over a minute).
        one = np.ones((3, 1))
        compiled.rk4(one.copy(), one, one, 0.01, tensor=compiled.tensor_rows(one, np.zeros(3)))
    finished = time.perf_counter()
    s = compiled.rk4_rows.stats
    print(json.dumps({'numba_import_s': imported - start, 'module_import_s': loaded - imported,
                      'physics_s': physics - loaded, 'kernels_s': done - loaded,
                      'models_s': finished - done,
                      'cache_hits': sum(s.cache_hits.values()),
                      'cache_misses': sum(s.cache_misses.values())}))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1]))
