"""
The rotors' cost, in one run: the compiled plant step and Simulator.step, motors against torque.

Two ratios, each against a baseline measured in the same run, interleaved round-robin
after a warm-up so that load on the machine falls on both alike:

* the compiled plant step of N bodies (:func:`..sim.batch.plant_rows`, called on
  prepared rows, so the figure is the kernel's) with the rotors, against the ideal plant
  (torque mode, principal axes), in ns per body-step; target <= 3;
* :meth:`Simulator.step` with the rotors against :meth:`Simulator.step` in torque mode,
  in us per step, the seed's body with the attitude; target <= 3.

Both runs check that what they timed is what they claim: the rotors turned (speeds
changed) and nothing diverged.

    make bench BENCH_ARGS='--only rotors'       # in the runner's table
    python3 -m benchmarks.rotors                # alone, at 1k, 10k and 100k bodies
"""

import argparse
import math
import statistics
import sys

import numpy as np

from quad_attitude_sim.sim import params
from quad_attitude_sim.sim.simulator import Simulator

from .common import interleaved

__all__ = ['CONFIG', 'TARGETS', 'bench_rotors', 'main', 'table_lines']

CONFIG = {'full': {'n': 100_000, 'repeats': 7}, 'smoke': {'n': 100, 'repeats': 2, 'steps': 50}}

# (ratio, limit): each must be <= its limit.
TARGETS = {'kernel motors / ideal (ns per body-step)': 3.0,
           'Simulator.step motors / torque (us per step)': 3.0}
HOVER = math.sqrt(0.5 * 9.80665 / 4.0 / params.defaults().thrust_coefficient)   # rad/s


def _kernel_rows(n, motors):
    """Return (the arguments of plant_rows for n bodies, their speeds rows or None)."""
    from quad_attitude_sim.sim.batch import BatchPlant
    p = params.defaults().with_changes(initial_angular_velocity=[0.3, -0.2, 0.1])
    if motors:
        p = p.with_changes(actuation='motors', initial_rotor_speeds=[HOVER] * 4)
    plant = BatchPlant([p] * n)
    rng = np.random.default_rng(1)
    if motors:
        command = np.ascontiguousarray(HOVER + rng.uniform(-2.0, 2.0, (4, n)))
    else:
        command = np.ascontiguousarray(rng.uniform(-0.01, 0.01, (3, n)))
    args, _ = plant._arguments(command, np.zeros((3, n)))
    return args, plant


def _simulator(motors):
    p = params.defaults().with_changes(initial_angular_velocity=[0.3, -0.2, 0.1],
                                       command_timeout=3600.0)
    if motors:
        sim = Simulator(p.with_changes(actuation='motors', initial_rotor_speeds=[HOVER] * 4))
        sim.command_motors([HOVER + 5.0, HOVER - 5.0, HOVER + 3.0, HOVER - 3.0])
    else:
        sim = Simulator(p)
        sim.command_torque((0.001, -0.001, 0.0005))
    return sim


def bench_rotors(n=100_000, kernel_steps=None, steps=5_000, repeats=7):
    """
    Return the figures: medians, ratios, targets met; see the module documentation.

    n bodies for the kernel, kernel_steps calls per timed run (default: 2e6 body-steps
    per run); steps Simulator steps per timed run; repeats timed runs of each,
    interleaved.
    """
    kernel_steps = kernel_steps or max(1, 2_000_000 // n)
    from quad_attitude_sim.sim.batch import plant_rows
    kernel = {name: _kernel_rows(n, name == 'motors') for name in ('ideal', 'motors')}

    def run_kernel(name):
        args, _ = kernel[name]
        for _ in range(kernel_steps):
            plant_rows(*args)
    speeds_before = kernel['motors'][1].rotor_speeds.copy()
    kernel_s, _ = interleaved({name: (lambda name=name: run_kernel(name)) for name in kernel},
                              repeats)
    ns = {name: statistics.median(s) / (n * kernel_steps) * 1e9 for name, s in kernel_s.items()}
    sims = {name: _simulator(name == 'motors') for name in ('torque', 'motors')}

    def run_simulator(sim):
        step = sim.step
        for _ in range(steps):
            step()
    sim_s, _ = interleaved({name: (lambda sim=sim: run_simulator(sim)) for name, sim in
                            sims.items()}, repeats)
    us = {name: statistics.median(s) / steps * 1e6 for name, s in sim_s.items()}
    ratios = {'kernel motors / ideal (ns per body-step)': ns['motors'] / ns['ideal'],
              'Simulator.step motors / torque (us per step)': us['motors'] / us['torque']}
    checks = {
        'rotors turned (kernel)': bool(np.any(kernel['motors'][1].rotor_speeds
                                              != speeds_before)),
        'no body diverged (kernel)': not any(k[1].diverged.any() for k in kernel.values()),
        'no Simulator diverged': not any(s.diverged for s in sims.values()),
    }
    return {'n': n, 'kernel_steps': kernel_steps, 'steps': steps, 'repeats': repeats,
            'kernel_ns_per_body_step': ns, 'simulator_us_per_step': us, 'ratios': ratios,
            'met': {name: ratios[name] <= limit for name, limit in TARGETS.items()},
            'checks': checks}


def table_lines(f):
    """Return the runner's lines of one :func:`bench_rotors` result."""
    ns, us = f['kernel_ns_per_body_step'], f['simulator_us_per_step']
    return [f'{"rotors: kernel N=" + str(f["n"]) + " ideal / motors":<44} '
            f'{ns["ideal"]:>12.4g} {ns["motors"]:>12.4g} ns/body-step',
            f'{"rotors: Simulator.step torque / motors":<44} {us["torque"]:>12.4g} '
            f'{us["motors"]:>12.4g} us/step',
            '  rotors checks: ' + ', '.join(f'{k} {v}' for k, v in f['checks'].items())]


def main(argv=None):
    """Print the table of :func:`bench_rotors` per N; exit status 1 when a target is missed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--bodies', type=int, nargs='+', default=[1_000, 10_000, 100_000])
    parser.add_argument('--repeats', type=int, default=7)
    args = parser.parse_args(argv)
    ok = True
    for n in args.bodies:
        f = bench_rotors(n=n, repeats=args.repeats)
        ns, us = f['kernel_ns_per_body_step'], f['simulator_us_per_step']
        print(f'kernel, N = {f["n"]}: ideal {ns["ideal"]:.2f} ns, motors {ns["motors"]:.2f} ns '
              'per body-step')
        print(f'Simulator.step: torque {us["torque"]:.2f} us, motors {us["motors"]:.2f} us')
        for name, ratio in f['ratios'].items():
            print(f'  {name}: {ratio:.2f} (target <= {TARGETS[name]:g}: '
                  f'{"met" if f["met"][name] else "MISSED"})')
        print('  checks: ' + ', '.join(f'{k} {v}' for k, v in f['checks'].items()))
        ok = ok and all(f['met'].values()) and all(f['checks'].values())
    with open('/proc/loadavg') as load:
        print(f'load average (1, 5, 15 min): {" ".join(load.read().split()[:3])}')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
