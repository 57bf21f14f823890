"""
Instructions per call, counted by callgrind: this tree against another commit, free of noise.

Run with ``python3 -m benchmarks.instructions [--against REV] [--only CASE ...]`` in a
shell with this tree's package sourced; it needs valgrind (Debian's package).

Why counts: on these shared 2-core machines the same code times up to 1.7 x apart from
one process to the next (a process runs in a fast or a slow mode, now and then changing
midway), so the medians of three timed rounds cannot tell 5 % apart. callgrind counts the
instructions a process executes, which do not depend on the load or on the mode: two
runs of the same case have given counts within 0.3 % of each other here.

How: each case (:data:`CASES`) is one repeated call, :meth:`Simulator.step`, the compiled
plant step, an env ``step()``, the single-body RK4. ``benchmarks/programs/count_workload.py``
sets it up through the measured tree's own ``benchmarks`` helpers (so each tree runs its
own API) and repeats it. Every case runs three times under callgrind in that tree's
sourced install: once to warm (numba's cache keeps a separate entry for the CPU that
valgrind presents, compiled on first use), once with no repetitions, once with ``REPS``;
the difference over ``REPS`` is the instructions of one call. OpenBLAS runs one thread
and the hash seed is fixed, so nothing else adds instructions.

Counts are not times (a cache miss or a vectorised loop costs what an instruction count
does not show), and numba's code under valgrind is compiled for the CPU valgrind presents
(no AVX-512), the same for both trees. They say whether a tree does more work per call; a
timed figure that moved while its count did not moved with the machine.
"""

import argparse
import concurrent.futures
import glob
import os
import shutil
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
# The cases whose first run may compile (numba): they get a warm-up run.
COMPILED = ('plant_rows', 'vector env step', 'AttitudeEnv step')
ENVIRONMENT = {'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1', 'PYTHONHASHSEED': '0'}


def count(tree, case, reps):
    """Return the instructions callgrind counts for case with reps repetitions in tree."""
    with tempfile.TemporaryDirectory() as scratch:
        log = os.path.join(scratch, 'log.%p')
        command = ('source install/setup.bash > /dev/null 2>&1 && exec valgrind --tool=callgrind '
                   f'--trace-children=yes --callgrind-out-file=/dev/null --log-file={log} '
                   f'"$(command -v python3)" {program_path("count_workload")} "$CASE" {reps}')
        # --trace-children: the venv's python3 may exec the interpreter again.
        done = subprocess.run(['bash', '-c', command], cwd=tree, capture_output=True, text=True,
                              env={**os.environ, **ENVIRONMENT, 'CASE': case})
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


def per_call(tree, case, reps):
    """Return the instructions of one repetition of case in tree (warm, then 0 and reps)."""
    if case.startswith(COMPILED):
        count(tree, case, 0)
    return (count(tree, case, reps) - count(tree, case, 0)) / reps


def main(argv=None):
    """Print each case's instructions per call, and with --against the base's and the ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--against', metavar='REV', help='the base commit (e.g. 896c0d7)')
    parser.add_argument('--only', nargs='+', metavar='CASE', help='case names, or prefixes')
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
    header = f'{"case":<{width}} {"this tree":>12}'
    if base:
        header += f' {options.against:>12} {"this/base":>9}  verdict'
    print(header, flush=True)
    trees = (ROOT, base) if base else (ROOT,)
    pool = concurrent.futures.ThreadPoolExecutor(options.jobs)
    futures = {(tree, name): pool.submit(per_call, tree, name, reps)
               for name, reps in cases for tree in trees}
    worse = 0
    for name, reps in cases:
        ours = futures[ROOT, name].result()
        line = f'{name:<{width}} {ours:>12.0f}'
        if base:
            theirs = futures[base, name].result()
            ratio = ours / theirs
            verdict = ('WORSE' if ratio > 1 + options.tolerance else
                       'better' if ratio < 1 - options.tolerance else 'same')
            worse += verdict == 'WORSE'
            line += f' {theirs:>12.0f} {ratio:>9.3f}  {verdict}'
        print(line, flush=True)
    if base:
        print(f'{len(cases)} cases, {worse} with more than {options.tolerance:.0%} more '
              f'instructions per call than {options.against}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
