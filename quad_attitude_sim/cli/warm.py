"""
Compile every kernel signature the package uses into numba's cache: ``make build`` runs it.

Each kernel module lists the combinations of its models that the package calls
(``compile_signatures``); compiling them once at set-up means that no user waits at the
first call of a model combination: later processes load the compiled code from the
cache. Prints the number of signatures, the time taken and the cache directory.

    python3 -m quad_attitude_sim.cli.warm
"""

import argparse
import sys
import time

# The modules holding compiled kernels, each with compile_signatures().
KERNEL_MODULES = ('quad_attitude_sim.physics.compiled', 'quad_attitude_sim.sim.batch',
                  'quad_attitude_sim.envs.task', 'quad_attitude_sim.control.batch')


def warm():
    """Compile (or load) every signature; return (signatures, seconds, cache directory)."""
    import importlib
    start = time.perf_counter()
    for name in KERNEL_MODULES:
        importlib.import_module(name).compile_signatures()
    from ..physics import compiled
    count = sum(len(d.signatures) for d in compiled.dispatchers())
    return count, time.perf_counter() - start, compiled.cache_dir()


def main(argv=None):
    """Run :func:`warm` and print one line."""
    argparse.ArgumentParser(prog='warm', description=__doc__.splitlines()[1]).parse_args(argv)
    count, seconds, directory = warm()
    print(f'warm: {count} kernel signatures compiled or loaded in {seconds:.1f} s '
          f'(cache {directory})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
