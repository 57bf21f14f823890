"""
Instructions per call, counted by callgrind: this tree against another commit, free of noise.

Run with ``python3 -m benchmarks.instructions [--against REV] [--only CASE ...]`` in a
shell with this tree's package sourced; it needs valgrind (Debian's package).

Why counts: on these shared 2-core machines the same code times up to 1.7 x apart from
one process to the next (a process runs in a fast or a slow mode, now and then changing
midway), so the medians of three timed rounds cannot tell 5 % apart. callgrind counts the
instructions a process executes, which do not depend on the load or on the mode: two
counts of the same interpreted case (``Simulator.step``, ``rk4_step``) have agreed within
0.3 % here, of an array case (the compiled plant step, the envs) within 4 % (the arrays'
alignment moves the vector loops' ends, and numpy's: :func:`per_call`), so ``--counts 3``
compares medians of counts with three alignments.

How: each case (:data:`CASES`) is one repeated call, :meth:`Simulator.step`, the compiled
plant step, an env ``step()``, the single-body RK4. ``benchmarks/programs/count_workload.py``
sets it up through the measured tree's own ``benchmarks`` helpers (so each tree runs its
own API) and repeats it, in that tree's sourced install: once natively to warm, then
under callgrind with no repetitions and with ``REPS``; the difference over ``REPS`` is
the instructions of one call. valgrind presents an older CPU than the host's (here
haswell for znver3), and numba's cache keys its entries by CPU, so every run is given
that CPU (``NUMBA_CPU_NAME``, ``NUMBA_CPU_FEATURES``, read once under valgrind): the
warm-up compiles for it natively, at native speed, and the counted runs load it. OpenBLAS
runs one thread and the hash seed is fixed, so nothing else adds instructions.

Counts are not times (a cache miss or a vectorised loop costs what an instruction count
does not show), and numba's code under valgrind is compiled for the CPU valgrind presents
(see above), the same for both trees. They say whether a tree does more work per call; a
timed figure that moved while its count did not moved with the machine.
"""

import argparse
import ast
import concurrent.futures
import functools
import glob
import os
import shutil
import statistics
import subprocess
import sys
import tempfile

from .against import prepare, ROOT
from .common import program_path

# Each case: (name, repetitions). Enough repetitions that the counted part dwarfs the
# run-to-run wobble of the set-up (a few thousand instructions).
CASES = (
    ('Simulator.step:ideal', 3000),
    ('Simulator.step:lag', 3000),
    ('Simulator.step:tensor', 3000),
    ('Simulator.step:torque_free', 3000),
    ('Simulator.step rotors bench:torque', 3000),
    ('Simulator.step rotors bench:motors', 3000),
    ('rk4_step:project', 5000),
    ('rk4_step:attitude', 5000),
    ('plant_rows:ideal', 20),
    ('plant_rows:motors', 20),
    ('vector env step:off', 10),
    ('vector env step:lag', 10),
    ('vector env step:tensor', 10),
    ('vector env step:all', 5),
    ('AttitudeEnv step:single', 2000),
)
ENVIRONMENT = {'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1', 'PYTHONHASHSEED': '0'}


# Prints numba's target under valgrind: (triple, CPU name, features).
_TARGET = ('from numba.core.registry import cpu_target; '
           'print(repr(cpu_target.target_context.codegen().magic_tuple()))')


def valgrind_target():
    """Return {NUMBA_CPU_NAME, NUMBA_CPU_FEATURES}: the CPU numba sees under valgrind."""
    # --trace-children: the venv's python3 may exec the interpreter again.
    done = subprocess.run(['valgrind', '--tool=none', '--trace-children=yes',
                           '--log-file=/dev/null', sys.executable, '-c', _TARGET],
                          capture_output=True, text=True, check=True)
    _, name, features = ast.literal_eval(done.stdout.strip().splitlines()[-1])
    return {'NUMBA_CPU_NAME': name, 'NUMBA_CPU_FEATURES': features}


def count(tree, case, reps, valgrind=True, pad=0):
    """
    Return the instructions callgrind counts for case with reps repetitions in tree.

    valgrind False: run it natively instead (the warm-up) and return None. pad: see
    :func:`per_call`.
    """
    with tempfile.TemporaryDirectory() as scratch:
        log = os.path.join(scratch, 'log.%p')
        tool = (f'valgrind --tool=callgrind --trace-children=yes --callgrind-out-file=/dev/null '
                f'--log-file={log} ' if valgrind else '')
        command = (f'source install/setup.bash > /dev/null 2>&1 && exec {tool}'
                   f'"$(command -v python3)" {program_path("count_workload")} "$CASE" {reps}')
        done = subprocess.run(['bash', '-c', command], cwd=tree, capture_output=True, text=True,
                              env={**os.environ, **ENVIRONMENT, **_target(), 'CASE': case,
                                   'COUNT_PAD': 'x' * pad})
        if not valgrind:
            if done.returncode:
                raise RuntimeError(f'{case} in {tree}: exit {done.returncode}\n'
                                   f'{done.stderr[-2000:]}')
            return None
        if done.returncode:
            raise RuntimeError(f'{case} in {tree}: exit {done.returncode}\n{done.stderr[-2000:]}')
        counts = []
        for path in glob.glob(os.path.join(scratch, 'log.*')):
            with open(path) as f:
                counts += [int(line.split()[-1].replace(',', '')) for line in f
                           if 'Collected :' in line]
        if not counts:
            raise RuntimeError(f'{case} in {tree}: callgrind reported no count')
        # The process that ran the workload is the one that executed the most.
        return max(counts)


@functools.lru_cache(maxsize=None)
def _target():
    return valgrind_target()


def per_call(tree, case, reps, pad=0):
    """
    Return the instructions of one repetition of case in tree (warm, then 0 and reps).

    pad: the length of a padding variable in the runs' environment. valgrind lays a
    process out the same way every time, so a count repeats exactly; the environment's
    size moves the heap, and with it the arrays' alignment, which moves the ends of the
    vector loops (and numpy's): counts with other pads sample that.
    """
    count(tree, case, 0, valgrind=False, pad=pad)
    return (count(tree, case, reps, pad=pad) - count(tree, case, 0, pad=pad)) / reps


def main(argv=None):
    """Print each case's instructions per call, and with --against the base's and the ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--against', metavar='REV', help='the base commit (e.g. 896c0d7)')
    parser.add_argument('--only', nargs='+', metavar='CASE', help='case names, or prefixes')
    parser.add_argument('--counts', type=int, default=1,
                        help='counts of each case in each tree: the median is compared, '
                             'the spread (max / min - 1) printed')
    parser.add_argument('--tolerance', type=float, default=0.05)
    parser.add_argument('--jobs', type=int, default=os.cpu_count(),
                        help='callgrind runs at once (counts do not depend on the load)')
    options = parser.parse_args(argv)
    if shutil.which('valgrind') is None:
        print('benchmarks.instructions needs valgrind (apt-get install valgrind)', file=sys.stderr)
        return 2
    cases = [(name, reps) for name, reps in CASES
             if not options.only or any(name.startswith(o) for o in options.only)]
    base = prepare(options.against) if options.against else None
    width = max(len(name) for name, _ in CASES)
    header = f'{"case":<{width}} {"this tree":>12} {"spread":>7}'
    if base:
        header += f' {options.against:>12} {"spread":>7} {"this/base":>9}  verdict'
    print(header, flush=True)
    trees = (ROOT, base) if base else (ROOT,)
    _target()
    pool = concurrent.futures.ThreadPoolExecutor(options.jobs)
    # Count k runs with a pad of 40 k bytes (per_call): k = 0 is the plain count.
    futures = {(tree, name, k): pool.submit(per_call, tree, name, reps, 40 * k)
               for k in range(options.counts) for name, reps in cases for tree in trees}

    def counted(tree, name):
        values = [futures[tree, name, k].result() for k in range(options.counts)]
        return statistics.median(values), max(values) / min(values) - 1.0
    worse = 0
    for name, reps in cases:
        ours, spread = counted(ROOT, name)
        line = f'{name:<{width}} {ours:>12.0f} {spread:>7.1%}'
        if base:
            theirs, base_spread = counted(base, name)
            ratio = ours / theirs
            verdict = ('WORSE' if ratio > 1 + options.tolerance else
                       'better' if ratio < 1 - options.tolerance else 'same')
            worse += verdict == 'WORSE'
            line += f' {theirs:>12.0f} {base_spread:>7.1%} {ratio:>9.3f}  {verdict}'
        print(line, flush=True)
    if base:
        print(f'{len(cases)} cases, {worse} with more than {options.tolerance:.0%} more '
              f'instructions per call than {options.against} (median of {options.counts} '
              'counts each)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
