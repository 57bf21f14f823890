"""
Ours beside three peer simulators, per body-step at N vehicles on one thread, in one run.

Run with ``python3 -m benchmarks.peers [--setup] [--n N] [--rounds R] [--out FILE]``
in a shell with the package sourced. Each peer runs in a virtualenv of its own under
``~/.cache/quad_attitude_sim/peers/<name>`` (``--setup`` creates the missing ones and
installs the pinned peer there); none is a dependency of the package. A peer that is not
installed is reported as such, never guessed.

* ours: one ``step()`` of the native vector env (``actuation: motors``, the rotors' lag
  and mixer in the kernel) and one :meth:`BatchPlant.step` (fleet_sim's path) with
  motors, in float64 with RK4 at the default 12.5 ms step;
* `Crazyflow <https://github.com/utiasDSL/crazyflow>`_ 0.4.0: ``Sim.step(100)``, a jax
  scan of 100 steps per call, float32, explicit Euler at 500 Hz, its defaults;
* `RLtools' l2f <https://github.com/rl-tools/l2f>`_ 2.0.18: ``vector8192.step`` per bank
  of 8192, its defaults (RK4 at 100 Hz);
* `RotorPy <https://github.com/spencerfolk/rotorpy>`_ 3.0.0: ``BatchedMultirotor.step``
  on torch's CPU, float64, ``rk4`` at 100 Hz, aerodynamics off.

The three peers are 6-DOF with rotors, so the figures are not like for like: ours
integrates the attitude only (with the rotors' first-order lag). Rounds alternate the
four, so that the machine's drift falls on each alike; the table gives the median over
rounds with its range, and each peer's figure over ours.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

from .common import machine, program_path, stats

PEERS_ROOT = os.path.join(os.path.expanduser('~'), '.cache', 'quad_attitude_sim', 'peers')
# name: (pip requirements, program, its arguments after N: steps per call or steps, repeats)
PEERS = {
    'crazyflow': (('crazyflow==0.4.0',), 'peer_crazyflow', ('100', '3')),
    'l2f': (('l2f==2.0.18', 'numpy==2.4.6'), 'peer_l2f', ('20', '3')),
    'rotorpy': (('rotorpy[batched]==3.0.0',), 'peer_rotorpy', ('3', '3')),
}
# One thread everywhere: BLAS, OpenMP (l2f), torch, XLA (Crazyflow).
ONE_THREAD = {'OMP_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1', 'OPENBLAS_NUM_THREADS': '1',
              'XLA_FLAGS': '--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1',
              'JAX_PLATFORMS': 'cpu'}


def _python(name):
    return os.path.join(PEERS_ROOT, name, 'bin', 'python')


def setup(names):
    """Create each missing peer's virtualenv and install its pinned requirements."""
    for name in names:
        if os.path.exists(_python(name)):
            continue
        print(f'setting up {name} in {os.path.join(PEERS_ROOT, name)}', file=sys.stderr)
        subprocess.run([sys.executable, '-m', 'venv', os.path.join(PEERS_ROOT, name)],
                       check=True)
        subprocess.run([_python(name), '-m', 'pip', 'install', '-q', *PEERS[name][0]],
                       check=True)


def _peer(name, n):
    """Run one peer's program once; return its figure (ns per body-step) or a reason."""
    if not os.path.exists(_python(name)):
        return {'missing': 'not installed (python3 -m benchmarks.peers --setup)'}
    _, script, args = PEERS[name]
    done = subprocess.run([_python(name), program_path(script), str(n), *args],
                          capture_output=True, text=True, env={**os.environ, **ONE_THREAD},
                          timeout=1800)
    lines = [line for line in done.stdout.splitlines() if line.startswith('{')]
    if done.returncode != 0 or not lines:
        return {'missing': f'failed (exit {done.returncode}): {done.stderr.strip()[-300:]}'}
    return json.loads(lines[-1])


def _ours(n, steps, repeats):
    """Return ns per body-step of the vector env's step() and BatchPlant.step, with motors."""
    import gymnasium
    import quad_attitude_sim.envs  # noqa: F401  (registers the environment)
    from quad_attitude_sim.sim import params
    from quad_attitude_sim.sim.batch import BatchPlant
    from .common import interleaved
    from .envs import ENV_ID
    hover = math.sqrt(0.5 * 9.80665 / 4.0 / params.defaults().thrust_coefficient)
    venv = gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode='vector_entry_point',
                              actuation='motors')
    venv.reset(seed=0)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-0.2, 0.2, (steps, n, 4)).astype(np.float32)
    plant = BatchPlant([params.defaults().with_changes(
        actuation='motors', initial_rotor_speeds=[hover] * 4)] * n)
    command = np.ascontiguousarray(hover + rng.uniform(-2.0, 2.0, (4, n)))

    def run_env():
        for a in actions:
            venv.step(a)

    def run_plant():
        for _ in range(steps):
            plant.step(command)

    seconds, _ = interleaved({'env': run_env, 'plant': run_plant}, repeats)
    venv.close()
    per = {name: [s / (n * steps) * 1e9 for s in values] for name, values in seconds.items()}
    return {'vector env step() (motors)': {'ns_per_body_step': float(np.median(per['env'])),
                                           'all': per['env'], 'n': n, 'steps_per_call': 1,
                                           'model': 'attitude + rotor lag, float64, RK4 at '
                                                    '80 Hz'},
            'BatchPlant.step (motors)': {'ns_per_body_step': float(np.median(per['plant'])),
                                         'all': per['plant'], 'n': n, 'steps_per_call': 1,
                                         'model': 'fleet_sim path, outputs per step'}}


def run(n, rounds, names):
    """Alternate ours and the peers for rounds rounds; return the figures per name."""
    figures = {}
    for _ in range(rounds):
        for name, figure in _ours(n, 20, 3).items():
            figures.setdefault(name, []).append(figure)
        for name in names:
            figures.setdefault(name, []).append(_peer(name, n))
    return figures


def table(figures):
    """Return the printed lines: median [min, max] ns per body-step, and over ours."""
    ours = stats([f['ns_per_body_step'] for f in figures['vector env step() (motors)']])
    lines = [f'{"simulator":<30} {"ns/body-step":>12} {"min":>9} {"max":>9} '
             f'{"/ our env":>9}  model']
    for name, runs in figures.items():
        measured = [f for f in runs if 'ns_per_body_step' in f]
        if not measured:
            lines.append(f'{name:<30} {runs[-1]["missing"]}')
            continue
        s = stats([f['ns_per_body_step'] for f in measured])
        lines.append(f'{name:<30} {s["median"]:>12.1f} {s["min"]:>9.1f} {s["max"]:>9.1f} '
                     f'{s["median"] / ours["median"]:>9.2f}  N={measured[0]["n"]}, '
                     f'{measured[0]["steps_per_call"]} step(s)/call, '
                     f'{measured[0]["model"]}')
    return lines


def main(argv=None):
    """Parse the options, run the rounds, print the table and optionally write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--setup', action='store_true', help='install the missing peers')
    parser.add_argument('--n', type=int, default=100_000, help='vehicles (default 1e5)')
    parser.add_argument('--rounds', type=int, default=3, help='alternated rounds')
    parser.add_argument('--peers', default=','.join(PEERS), help='comma-separated names')
    parser.add_argument('--out', help='write the figures as JSON here')
    options = parser.parse_args(argv)
    names = [name for name in options.peers.split(',') if name]
    unknown = sorted(set(names) - set(PEERS))
    if unknown:
        parser.error(f'unknown peer(s) {", ".join(unknown)}; known: {", ".join(PEERS)}')
    if options.setup:
        setup(names)
    started = time.time()
    figures = run(options.n, options.rounds, names)
    lines = table(figures)
    print('\n'.join(lines))
    print(f'({options.rounds} alternated rounds in {time.time() - started:.0f} s, one thread '
          "each; figures are this machine's)")
    if options.out:
        with open(options.out, 'w') as f:
            json.dump({'machine': machine(), 'figures': figures, 'table': lines}, f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
