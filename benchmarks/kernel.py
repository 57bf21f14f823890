"""
The compiled batch kernel's benchmarks, each against a baseline of the same run.

* ``batch_ns_per_body_step``: :func:`integrate.simulate` on N bodies
  (``record=False``) against :func:`baselines.numpy_naive_simulate`, a
  straightforward numpy RK4 over (N, 3) arrays (:func:`bench_batch`).
* ``kernel_ns_per_body_step``: the same at the kernel's sizes, also against
  :func:`baselines.numpy_inplace_simulate`, the numpy in-place loop that was the
  package's batch path before the kernel; all give the same bits.
* ``kernel_compile_s``: the first call's compile time in a fresh process with an
  empty cache, then the cached load in the next process, and numba's import.
* ``single_body_us``: the compiled kernel called for one body against the
  plain-float :func:`rigid_body.rk4_step` (and the attitude step against
  :func:`rigid_body.rk4_step_attitude`), in this process.
* ``kernel_models_ns_per_body_step``: the kernel with the fidelity models on (full
  inertia tensor, actuator lag, both; with and without the attitude) against the
  ideal plant in the same run, and ``kernel_compile_s``'s ``models_*`` figures: the
  compile and cached load of the models' signatures.

Figures are nanoseconds per body and step, microseconds per single-body step and
seconds of compile or load; repeats are interleaved (:func:`common.interleaved`).
"""

import json
import os
import subprocess
import sys
import tempfile

import numpy as np
from quad_attitude_sim.physics import integrate, rigid_body

from .baselines import numpy_inplace_simulate, numpy_naive_simulate
from .common import H, interleaved, OMEGA0, program_path, stats, STUDY_J, table_row, TORQUE

CONFIG = {
    'full': {'sizes': (1_000, 100_000, 1_000_000), 'body_steps': 8_000_000, 'repeats': 3,
             'single_steps': 20_000, 'single_repeats': 5},
    'smoke': {'sizes': (10, 300), 'body_steps': 3_000, 'repeats': 2, 'single_steps': 300,
              'compile_combinations': ('batch lag',), 'empty_cache': False,
              'single_repeats': 2},
}

# Targets: (ratio, relation, limit, what it says).
TARGETS = (
    ('kernel N=100000 numpy_naive / project', '>=', 7.0, '>= 7 x faster than naive numpy'),
    ('kernel N=1000000 numpy_naive / project', '>=', 7.0, '>= 7 x faster than naive numpy'),
    ('kernel N=100000 numpy_inplace / project', '>=', 2.0, '>= 2 x the old in-place loop'),
    ('kernel N=1000000 numpy_inplace / project', '>=', 2.0, '>= 2 x the old in-place loop'),
    ('kernel N=1000 numpy_inplace / project', '>=', 1.0, 'no slower than the old loop'),
)
# The slowest first call of a model combination after the set-up, over the ideal plant's
# cached load in the same run.
FIRST_USE_RATIO = 'kernel first call after set-up (slowest combination) / ideal cached load'
TARGETS += ((FIRST_USE_RATIO, '<=', 10.0, '<= 10 x the cached load of the ideal plant'),)
# The start-up condition for one compiled RK4 serving single bodies too (the other: the
# compiled call is faster than the plain-float one).
SWITCH_STARTUP_LIMIT_S = 0.5


def bench_batch(sizes, body_steps, repeats):
    """
    Return ns per body and step, project against the naive numpy RK4, for each N.

    The workload of :func:`bench_kernel` without the in-place loop, at the batch sizes.
    """
    return bench_kernel(sizes, body_steps, repeats, inplace=False)


def bench_kernel(sizes, body_steps, repeats, inplace=True):
    """
    Return ns per body-step of the kernel, naive numpy and the old in-place loop, per N.

    inplace=False leaves the old loop out (:func:`bench_batch`).
    """
    rng = np.random.default_rng(11)
    rows = []
    for n in sizes:
        steps = max(2, round(body_steps / n))
        omega0 = rng.uniform(-5.0, 5.0, (n, 3))
        torque = rng.uniform(-1e-3, 1e-3, (n, 3))
        variants = {
            'project': lambda: integrate.simulate(omega0, STUDY_J, torque, H, steps,
                                                  record=False)[1],
            'numpy_naive': lambda: numpy_naive_simulate(omega0, STUDY_J, torque, H, steps),
        }
        if inplace:
            variants['numpy_inplace'] = lambda: numpy_inplace_simulate(omega0, STUDY_J, torque,
                                                                       H, steps)
        seconds, finals = interleaved(variants, repeats)
        row = {'N': n, 'steps': steps}
        for name in variants:
            row[name] = stats([s / (n * steps) * 1e9 for s in seconds[name]])
        row['same_bits'] = all(np.array_equal(finals['project'], finals[name])
                               for name in variants)
        rows.append(row)
    return rows


def bench_kernel_models(sizes, body_steps, repeats):
    """
    Return ns per body-step of the kernel with the fidelity models against the ideal plant.

    Omega only through :func:`integrate.simulate` (as ``kernel_ns_per_body_step``), and
    with the attitude through :func:`compiled.rk4` on rows; interleaved repeats per N.
    """
    from quad_attitude_sim.physics import compiled
    rng = np.random.default_rng(12)
    products = (1e-4, 0.0, 0.0)
    rows = []
    for n in sizes:
        steps = max(2, round(body_steps / n))
        omega0 = rng.uniform(-5.0, 5.0, (n, 3))
        torque = rng.uniform(-1e-3, 1e-3, (n, 3))
        w = np.ascontiguousarray(omega0.T)
        q = np.zeros((4, n))
        q[3] = 1.0
        j = np.array(np.broadcast_to(np.array(STUDY_J)[:, None], (3, n)))
        t = np.ascontiguousarray(torque.T)
        tensor = compiled.tensor_rows(j, np.array(products))
        u = np.zeros((3, n))

        def simulate(**models):
            return lambda: integrate.simulate(omega0, STUDY_J, torque, H, steps, record=False,
                                              **models)[1]

        variants = {
            'ideal': simulate(),
            'tensor': simulate(inertia_products=products),
            'lag': simulate(actuator_time_constant=0.02),
            'tensor_lag': simulate(inertia_products=products, actuator_time_constant=0.02),
            'ideal_attitude': lambda: compiled.rk4(compiled.Body(w, j, q), t, H, steps),
            'tensor_lag_attitude': lambda: compiled.rk4(compiled.Body(w, j, q), t, H, steps,
                                                        tensor=tensor,
                                                        lag=compiled.Lag(u, 0.02)),
        }
        seconds, _ = interleaved(variants, repeats)
        row = {'N': n, 'steps': steps}
        for name in variants:
            row[name] = stats([s / (n * steps) * 1e9 for s in seconds[name]])
        rows.append(row)
    return rows


def _first_call(what, env=None):
    """Run benchmarks/programs/compile_kernels.py what in a fresh process; return its JSON."""
    out = subprocess.run([sys.executable, program_path('compile_kernels'), what], env=env,
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def bench_compile(combinations=None, empty_cache=True):
    """
    Return the set-up's compile time and the first call of each model combination after it.

    The set-up: every signature compiled into an empty cache (what ``make warm`` does, in
    one process here), in a fresh process. Then each combination's first call in a fresh
    process of its own against the package's cache, which ``make warm`` filled: the ideal
    plant's first call (its cached load) is the reference of the ratios. combinations:
    the names of programs/compile_kernels.py's COMBINATIONS to call (default: all).
    empty_cache: the set-up into an empty cache (False: into the package's own, where it
    loads what is there; the smoke run, so that the test suite compiles nothing twice).
    """
    if empty_cache:
        with tempfile.TemporaryDirectory(prefix='quad_attitude_sim_numba_') as cache:
            setup = _first_call('warm', dict(os.environ, NUMBA_CACHE_DIR=cache))
    else:
        setup = _first_call('warm')
    if combinations is None:
        sys.path.insert(0, os.path.dirname(program_path('compile_kernels')))
        try:
            from compile_kernels import COMBINATIONS
        finally:
            sys.path.pop(0)
        combinations = tuple(COMBINATIONS)
    reference = _first_call('ideal')
    first = {name: _first_call(name)['first_call_s'] for name in combinations}
    return {'setup_compile_s': setup['seconds'], 'signatures': setup['signatures'],
            'numba_import_s': reference['numba_import_s'],
            'ideal_cached_load_s': reference['first_call_s'], 'first_call_s': first}


# Single body: compiled call against the plain-float path ----------------------------

def bench_single_body(steps, repeats):
    """Return us per single-body step: compiled kernel calls against the plain-float path."""
    from quad_attitude_sim.physics import compiled
    compiled.compile_signatures()
    inf = np.full(3, np.inf)
    nothing = np.empty((0, 1, 3))
    no_q = np.empty((4, 0))
    q0 = (0.0, 0.0, 0.0, 1.0)

    def plain():
        w = OMEGA0
        for _ in range(steps):
            w = rigid_body.rk4_step(w, STUDY_J, TORQUE, H)
        return w

    def plain_attitude():
        w, q = OMEGA0, q0
        for _ in range(steps):
            w, q = rigid_body.rk4_step_attitude(w, q, STUDY_J, TORQUE, H)
        return w + q

    def compiled_rows(attitude):
        def run():
            w = np.array(OMEGA0).reshape(3, 1)
            q = np.array(q0).reshape(4, 1) if attitude else no_q
            j = np.array(STUDY_J).reshape(3, 1)
            t = np.array(TORQUE).reshape(3, 1)
            step = compiled.rk4_rows
            body, torques = (w, j, q, inf), (t, t, t)
            for _ in range(steps):
                step(body, torques, H, 1, nothing)
            return tuple(w[:, 0]) + (tuple(q[:, 0]) if attitude else ())
        return run

    def compiled_tuples():
        # What a drop-in rk4_step(omega, inertia, torque, h) would pay: its three 3-tuples
        # made into kernel rows, the call, a tuple back.
        w = OMEGA0
        step = compiled.rk4_rows
        for _ in range(steps):
            rows = np.array(w).reshape(3, 1)
            t = np.array(TORQUE).reshape(3, 1)
            step((rows, np.array(STUDY_J).reshape(3, 1), no_q, inf), (t, t, t), H, 1, nothing)
            w = tuple(rows[:, 0].tolist())
        return w

    def compiled_simulator_style():
        # What Simulator.step would pay with its state kept as kernel rows: the held torque
        # written into its row, one call, omega and the quaternion read out as the tuples
        # of a StepResult.
        w = np.array(OMEGA0).reshape(3, 1)
        q = np.array(q0).reshape(4, 1)
        j = np.array(STUDY_J).reshape(3, 1)
        t = np.empty((3, 1))
        step = compiled.rk4_rows
        body, torques = (w, j, q, inf), (t, t, t)
        for _ in range(steps):
            t[:, 0] = TORQUE
            step(body, torques, H, 1, nothing)
            out = tuple(w[:, 0].tolist()) + tuple(q[:, 0].tolist())
        return out

    variants = {'plain_float_rk4_step': plain, 'compiled_rows': compiled_rows(False),
                'compiled_tuple_in_out': compiled_tuples,
                'plain_float_rk4_step_attitude': plain_attitude,
                'compiled_rows_attitude': compiled_rows(True),
                'compiled_attitude_simulator_style': compiled_simulator_style}
    seconds, finals = interleaved(variants, repeats)
    result = {name: stats([s / steps * 1e6 for s in seconds[name]]) for name in variants}
    result['steps'] = steps
    result['same_bits'] = (finals['plain_float_rk4_step'] == finals['compiled_rows']
                           == finals['compiled_tuple_in_out']
                           and finals['plain_float_rk4_step_attitude']
                           == finals['compiled_rows_attitude']
                           == finals['compiled_attitude_simulator_style'])
    return result


# Hooks for bench.py -----------------------------------------------------------------

NAMES = ('batch', 'kernel')


def run(config, wanted):
    """Run the benchmarks of this module named in wanted; return their raw results."""
    raw = {}
    if 'kernel' in wanted:
        raw['kernel'] = bench_kernel(config['sizes'], config['body_steps'], config['repeats'])
        raw['kernel_models'] = bench_kernel_models(config['sizes'], config['body_steps'],
                                                   config['repeats'])
        raw['kernel_compile'] = bench_compile(config.get('compile_combinations'),
                                              config.get('empty_cache', True))
        raw['single_body'] = bench_single_body(config['single_steps'], config['single_repeats'])
    return raw


def add_figures(raw, out, ratios):
    """Add this module's keys to the report (out) and its ratios (speed-ups, costs)."""
    if 'batch' in raw:
        out['batch_ns_per_body_step'] = [
            {'N': row['N'], 'project': row['project']['median'],
             'numpy_naive': row['numpy_naive']['median']} for row in raw['batch']]
        for row in raw['batch']:
            ratios[f'batch N={row["N"]} project / numpy_naive'] = (
                row['project']['median'] / row['numpy_naive']['median'])
    if 'kernel' in raw:
        out['kernel_ns_per_body_step'] = [
            {'N': row['N'], **{k: row[k]['median']
                               for k in ('project', 'numpy_naive', 'numpy_inplace')}}
            for row in raw['kernel']]
        for row in raw['kernel']:
            for base in ('numpy_naive', 'numpy_inplace'):
                ratios[f'kernel N={row["N"]} {base} / project'] = (
                    row[base]['median'] / row['project']['median'])
        out['kernel_models_ns_per_body_step'] = [
            {'N': row['N'], **{k: v['median'] for k, v in row.items() if isinstance(v, dict)}}
            for row in raw['kernel_models']]
        for row in raw['kernel_models']:
            for name in ('tensor', 'lag', 'tensor_lag'):
                ratios[f'kernel models N={row["N"]} {name} / ideal'] = (
                    row[name]['median'] / row['ideal']['median'])
            ratios[f'kernel models N={row["N"]} tensor_lag_attitude / ideal_attitude'] = (
                row['tensor_lag_attitude']['median'] / row['ideal_attitude']['median'])
        c = raw['kernel_compile']
        out['kernel_compile_s'] = {k: c[k] for k in ('setup_compile_s', 'signatures',
                                                     'numba_import_s', 'ideal_cached_load_s',
                                                     'first_call_s')}
        ratios[FIRST_USE_RATIO] = max(c['first_call_s'].values()) / c['ideal_cached_load_s']
        s = raw['single_body']
        out['single_body_us'] = {k: v['median'] for k, v in s.items() if isinstance(v, dict)}
        ratios['single body compiled_rows / plain_float'] = (
            s['compiled_rows']['median'] / s['plain_float_rk4_step']['median'])
        ratios['single body compiled_tuple_in_out / plain_float'] = (
            s['compiled_tuple_in_out']['median'] / s['plain_float_rk4_step']['median'])
        ratios['single body attitude compiled_rows / plain_float'] = (
            s['compiled_rows_attitude']['median']
            / s['plain_float_rk4_step_attitude']['median'])
        ratios['single body attitude compiled_simulator_style / plain_float'] = (
            s['compiled_attitude_simulator_style']['median']
            / s['plain_float_rk4_step_attitude']['median'])
    if 'single_body' in raw and 'node_startup' in raw:
        # The node's step is the attitude step; the fair compiled form keeps its state as
        # kernel rows and reads the StepResult's tuples out (a drop-in tuple API is slower).
        faster = ratios['single body attitude compiled_simulator_style / plain_float'] < 1.0
        small = raw['node_startup']['growth_s'] < SWITCH_STARTUP_LIMIT_S
        out['single_body_switch'] = {
            'compiled_call_faster': bool(faster),
            'startup_growth_below_0_5_s': bool(small),
            'switch': bool(faster and small)}


def table(raw, ratios):
    """Return the printed lines of this module's figures."""
    lines = []
    for row in raw.get('batch', []):
        n = row['N']
        lines.append(table_row(
            f'batch N={n} project', row['project'], 'ns/body-step',
            f'{ratios[f"batch N={n} project / numpy_naive"]:.3f} x numpy_naive, '
            f'{row["steps"]} steps'))
        lines.append(table_row(f'batch N={n} numpy_naive', row['numpy_naive'], 'ns/body-step',
                               f'same bits: {row["same_bits"]}'))
    for row in raw.get('kernel', []):
        n = row['N']
        lines.append(table_row(
            f'kernel N={n} project', row['project'], 'ns/body-step',
            f'{ratios[f"kernel N={n} numpy_naive / project"]:.1f} x faster than '
            f'naive, {ratios[f"kernel N={n} numpy_inplace / project"]:.2f} x '
            f'the in-place loop, {row["steps"]} steps'))
        lines.append(table_row(f'kernel N={n} numpy_naive', row['numpy_naive'], 'ns/body-step'))
        lines.append(table_row(f'kernel N={n} numpy_inplace (old loop)', row['numpy_inplace'],
                               'ns/body-step', f'same bits: {row["same_bits"]}'))
    for row in raw.get('kernel_models', []):
        n = row['N']
        for name in ('tensor', 'lag', 'tensor_lag', 'ideal_attitude', 'tensor_lag_attitude'):
            base = 'ideal_attitude' if name == 'tensor_lag_attitude' else 'ideal'
            note = (f'{row[name]["median"] / row[base]["median"]:.2f} x the ideal plant '
                    f'({row[base]["median"]:.2f})')
            if name == 'ideal_attitude':
                note = 'the ideal plant with the attitude, through compiled.rk4'
            elif name != 'tensor_lag_attitude':
                note += ', through simulate'
                if 'tensor' in name:
                    note += ' (the tensor factorised in the call)'
            lines.append(table_row(f'kernel models N={n} {name}', row[name], 'ns/body-step', note))
    if 'kernel_compile' in raw:
        c = raw['kernel_compile']
        lines.append(f'{"kernel set-up (every signature, empty cache)":<44} '
                     f'{c["setup_compile_s"]:>12.3f} s; {c["signatures"]} signatures; '
                     f'numba import {c["numba_import_s"]:.3f} s')
        lines.append(f'{"kernel ideal plant, cached load":<44} '
                     f'{c["ideal_cached_load_s"]:>12.3f} s')
        for name, seconds in c['first_call_s'].items():
            lines.append(f'{"kernel first call after set-up: " + name:<44} {seconds:>12.3f} s; '
                         f'{seconds / c["ideal_cached_load_s"]:.2f} x the ideal load')
    if 'single_body' in raw:
        s = raw['single_body']
        for name in ('plain_float_rk4_step', 'compiled_rows', 'compiled_tuple_in_out',
                     'plain_float_rk4_step_attitude', 'compiled_rows_attitude',
                     'compiled_attitude_simulator_style'):
            lines.append(table_row(f'single body {name}', s[name], 'us/step'))
        lines.append(f'{"  single body same bits":<44} {s["same_bits"]}')
    return lines


def switch_verdict(figures):
    """Return the printed verdict on one compiled RK4 for single bodies, or ''."""
    v = figures.get('single_body_switch')
    if not v:
        return ''
    return ('single-body switch: compiled call faster: '
            f'{v["compiled_call_faster"]}; start-up growth < {SWITCH_STARTUP_LIMIT_S} s: '
            f'{v["startup_growth_below_0_5_s"]} -> '
            + ('both hold' if v['switch'] else 'keep the plain-float single-body path'))
