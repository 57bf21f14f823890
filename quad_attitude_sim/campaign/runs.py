"""
One block of a campaign: its runs' parameters drawn, their closed loops run, their figures.

Block b holds runs b * block .. (b + 1) * block - 1 (fewer in the last). Its draws come
from one numpy Generator seeded with ``SeedSequence(seed, spawn_key=(b,))``, two arrays
of uniforms per sampled value in the configuration's order (the value, and whether it
is the distribution's zero), so run i's parameters depend on the campaign's seed, its
block size and i alone: never on which worker runs the block, or when. Each run also
gets two integer seeds in [0, 2^63), the ``noise_seed`` of attitude_sim's gyro and the
``seed`` of the scenario's turbulence profile, which the nodes take as they are.

:func:`evaluate` runs a block's closed loops in :func:`..control.batch.closed_loop_rows`,
one call per combination of the models that need a signature (the full inertia tensor,
the actuator lag; the rotors and faults of :mod:`.motors`, the estimator of
:mod:`.estimation`, alone or together), and returns one column per
parameter and figure.

:func:`margin` is each run's distance to failure against the configuration's
thresholds (the least of its criteria's, each a fraction of its threshold): a run
passes (:func:`passed`) exactly when its margin is >= 0.
"""

import math

import numpy as np

from . import estimation, motors
from .config import AXES, ParameterError, PRODUCT_AXES
from ..control import metrics
from ..physics import quaternion
from ..sim import profiles

__all__ = ['FIGURES', 'columns', 'derive', 'draw', 'evaluate', 'evaluate_columns',
           'group_inputs', 'has_threshold', 'margin', 'passed', 'prepare', 'require_threshold',
           'target_of', 'turbulence_index']

# The figures of a run, after its parameters, in this order.
FIGURES = metrics.FIELDS + ('diverged', 'clamped', 'passed', 'margin')
# Seeds up to 2^63 - 1: a ROS integer parameter is an int64.
_SEED_BOUND = 2 ** 63


def draw(dist, value, zero):
    """Return the draws of dist from uniforms value and zero (arrays in [0, 1))."""
    kind, v = dist.kind, dist.values
    if kind == 'fixed':
        out = np.full(value.shape, v[0])
    elif kind == 'uniform':
        out = v[0] + (v[1] - v[0]) * value
        out = np.minimum(out, v[1])
    elif kind == 'loguniform':
        out = np.minimum(np.exp(math.log(v[0]) + (math.log(v[1]) - math.log(v[0])) * value),
                         v[1])
        out = np.maximum(out, v[0])
    else:
        out = np.asarray(v)[np.minimum((value * len(v)).astype(np.int64), len(v) - 1)]
    if dist.zero > 0.0:
        out = np.where(zero < dist.zero, 0.0, out)
    return out


def columns(config, block):
    """
    Return the parameters of block's runs: {column: array (n,)}, index and seeds first.

    The sampled values under their configuration names, then what the nodes take: the
    inertia (``inertia.x`` = scale jx, ``inertia.y`` = scale jy, ``inertia.z`` = scale
    (ratio (jx + jy)), kg m^2) and ``inertia_products.*`` (scale times the sampled
    products); a gust's ``disturbance.end`` = start + duration.
    """
    first = block * config.block
    last = min(first + config.block, config.runs)
    n = last - first
    rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(block,)))
    out = {'index': np.arange(first, last, dtype=np.int64),
           'noise_seed': rng.integers(0, _SEED_BOUND, n, dtype=np.int64),
           'disturbance.seed': rng.integers(0, _SEED_BOUND, n, dtype=np.int64)}
    for name, dist in config.sampled.items():
        value, zero = rng.random(n), rng.random(n)
        out[name] = draw(dist, value, zero)
    return derive(config, out)


def derive(config, out):
    """
    Add to out, the sampled values of some runs, what the nodes take; return out.

    ``inertia.x``, ``.y``, ``.z``, ``inertia_products.*`` and a gust's
    ``disturbance.end``, as :func:`columns` describes them.
    """
    scale = out['inertia_scale']
    jx, jy = out['inertia_jx'], out['inertia_jy']
    out['inertia.x'] = scale * jx
    out['inertia.y'] = scale * jy
    out['inertia.z'] = scale * (out['inertia_ratio'] * (jx + jy))
    for axis in PRODUCT_AXES:
        out[f'inertia_products.{axis}'] = scale * out[f'inertia_p{axis}']
    if config.disturbance == 'gust':
        out['disturbance.end'] = out['disturbance.start'] + out['disturbance.duration']
    return estimation.derive(config, out)


def target_of(roll, pitch, yaw):
    """Return the normalised setpoint quaternion of a step to roll, pitch, yaw (rad)."""
    return quaternion.normalize_quaternion(quaternion.from_euler(roll, pitch, yaw))


def turbulence_index(steps, step_ns, sample_time):
    """Return the turbulence path's sample at each step's start, as the profile takes it."""
    return np.array([max(0, math.floor((k * step_ns / 1e9) / sample_time + 1e-6))
                     for k in range(steps)], dtype=np.int64)


def _vector(cols, name, names=AXES):
    return np.array([cols[f'{name}.{a}'] for a in names])


def group_inputs(config, cols, rows, steps, index_of_turbulence):
    """
    Return the kernel's inputs of the runs at positions rows (one model combination).

    A namespace of the rows :func:`..control.batch.closed_loop_rows` takes (its
    argument names), the state at t = 0 and the outputs to fill; ``n`` the runs.
    """
    from types import SimpleNamespace
    from ..control import batch
    from ..physics import compiled
    n = len(rows)
    v, c = config.vehicle, config.controller

    def take(name):
        return np.ascontiguousarray(cols[name][rows])

    def vector(name, names=AXES):
        return np.ascontiguousarray(_vector(cols, name, names)[:, rows])

    def fixed(values):
        return np.ascontiguousarray(np.broadcast_to(np.array(values, float)[:, None],
                                                    (len(values), n)))

    inertia = vector('inertia')
    products = vector('inertia_products', PRODUCT_AXES)
    tensor = compiled.tensor_rows(inertia, products) if products.any() else None
    time_constant = take('actuator_time_constant')
    lagged = bool(time_constant[0] > 0.0)
    gains = np.concatenate([vector(key) for key in ('attitude_gain', 'rate_gain',
                                                    'rate_integral_gain',
                                                    'rate_derivative_gain')]
                           + [fixed(c.integral_limit), fixed(c.max_rate_setpoint),
                              fixed(c.max_torque), fixed(c.inertia)])
    step_time = take('setpoint.time')
    # The setpoint takes the profile's sines: interpreted, once per run.
    target = np.ascontiguousarray(np.array([
        target_of(r, p, y) for r, p, y in zip(take('setpoint.roll').tolist(),
                                              take('setpoint.pitch').tolist(),
                                              take('setpoint.yaw').tolist())]).T)
    window = np.empty((2, n))
    torque = np.zeros((3, n))
    kind = config.disturbance
    window[0], window[1] = math.inf, math.inf
    if kind in ('constant', 'step', 'gust'):
        torque = vector('disturbance.torque')
        window[0] = -math.inf if kind == 'constant' else take(
            'disturbance.time' if kind == 'step' else 'disturbance.start')
        window[1] = take('disturbance.end') if kind == 'gust' else math.inf
    turbulent = kind == 'turbulence'
    sigma = phi = kick = np.zeros((3, n))
    normals = np.zeros((0, n))
    if turbulent:
        sigma = vector('disturbance.sigma')
        correlation = vector('disturbance.correlation_time')
        phi, kick = np.empty((3, n)), np.empty((3, n))
        count = 3 * (int(index_of_turbulence.max(initial=0)) + 1)
        streams = np.empty((n, count))
        for j, seed in enumerate(take('disturbance.seed').tolist()):
            phi[:, j], kick[:, j] = profiles.gauss_markov_coefficients(
                tuple(sigma[:, j]), tuple(correlation[:, j]), config.sample_time)
            np.random.default_rng(seed).standard_normal(out=streams[j])
        normals = np.ascontiguousarray(streams.T)
    noise, walk = take('gyro_noise_density'), take('gyro_bias_random_walk')
    bias = vector('gyro_bias')
    active = (noise > 0.0) | (walk > 0.0) | (bias != 0.0).any(axis=0)
    gyro_on = bool(active.any())
    samples = steps // v.publish_decimation
    gyro_normals = np.zeros((6 * samples if gyro_on else 0, n))
    if gyro_on:
        # Each run's stream is the node's: default_rng(noise_seed), drawn in order.
        which = np.flatnonzero(active)
        streams = np.empty((len(which), 6 * samples))
        for j, seed in enumerate(cols['noise_seed'][rows[which]].tolist()):
            np.random.default_rng(seed).standard_normal(out=streams[j])
        gyro_normals[:, which] = streams.T
    q = np.zeros((4, n))
    q[3] = 1.0
    return SimpleNamespace(
        n=n, omega=vector('initial_angular_velocity'), q=q, inertia=inertia, tensor=tensor,
        actuator=np.zeros((3, n)) if lagged else None,
        time_constant=time_constant if lagged else None, max_torque=fixed(v.max_torque),
        limit=fixed(v.max_angular_velocity), gains=gains, step_time=step_time,
        target=target, window=window, window_torque=torque, turbulent=turbulent,
        turbulence=normals, phi=phi, kick=kick, sigma=sigma, gyro_on=gyro_on,
        gyro_normals=gyro_normals, gyro=np.ascontiguousarray(np.array([noise, walk])),
        bias=bias, gyro_active=active, axis=np.empty((3, n)), levels=np.empty((3, n)),
        angle=np.empty(n), running=np.empty((batch.RUNNING, n)),
        diverged=np.empty(n, dtype=np.bool_), clamped=np.empty(n, dtype=np.bool_),
        rotors=motors.rotors_of(config, cols, rows, steps) if config.motors else None,
        faults=(motors.faults_of(config, cols, rows, steps) if motors.sensor_faults(config)
                else None),
        estimator=estimation.rows(config, cols, rows, steps))


def _group(config, cols, rows, steps, index_of_turbulence):
    """Run the closed loops of the runs at positions rows (one model combination)."""
    from ..control import batch
    v, c = config.vehicle, config.controller
    g = group_inputs(config, cols, rows, steps, index_of_turbulence)
    run, state, model, disturbance, gyro, loop, tensor, lag = batch.records(
        g, steps, v.step_ns, config.settling_band, config.transient, v.publish_decimation,
        index_of_turbulence)
    law = batch.Law(g.gains, bool(c.feed_forward), bool(c.anti_windup),
                    int(c.max_update_interval_ns))
    batch.closed_loop_rows(batch.Rows(run, state, model, disturbance, gyro, loop), law,
                           tensor, lag, g.rotors, g.faults, g.estimator)
    figures = metrics.finish(g.running, steps, v.step_ns, g.step_time, g.angle)
    figures['diverged'] = g.diverged
    figures['clamped'] = g.clamped
    return figures


def passed(config, figures):
    """Return the pass of each run (N,) bool against the configuration's thresholds."""
    ok = ~np.asarray(figures['diverged'], dtype=bool)
    if 'controller_failed' in figures:
        ok &= ~np.asarray(figures['controller_failed'], dtype=bool)
    for key, threshold in config.thresholds.items():
        if key == 'clamped':
            if not threshold:
                ok &= ~np.asarray(figures['clamped'], dtype=bool)
            continue
        with np.errstate(invalid='ignore'):
            ok &= np.asarray(figures[key]) <= threshold
    return ok


def margin(config, figures):
    """
    Return the margins of the runs (N,) float64 against the configuration's thresholds.

    A criterion's margin: (t - f) / t for a threshold t > 0 and a figure f (1 at f = 0,
    0 at the threshold, negative above it); for t = 0, 0 when f <= 0, else -inf; -inf for
    a figure not reached (NaN), and for a rate clamp that acted under ``clamped: false``.
    A run's margin is the least of its criteria's (+inf with none), -inf when it
    diverged or its controller failed (``controller_failed``, where the figures have it).
    ``margin >= 0`` is exactly :func:`passed`.
    """
    diverged = np.asarray(figures['diverged'], dtype=bool)
    out = np.full(diverged.shape, np.inf)
    for key, threshold in config.thresholds.items():
        if key == 'clamped':
            if not threshold:
                out[np.asarray(figures['clamped'], dtype=bool)] = -np.inf
            continue
        figure = np.asarray(figures[key], dtype=float)
        with np.errstate(invalid='ignore', over='ignore'):
            if threshold > 0.0:
                # t - f is exact near t and at least an ulp of t away from 0 when f != t,
                # so the quotient is never a -0.0 (>= 0) for a figure above t.
                criterion = (threshold - figure) / threshold
            else:
                criterion = np.where(figure <= 0.0, 0.0, -np.inf)
        out = np.minimum(out, np.where(np.isnan(criterion), -np.inf, criterion))
    out[diverged] = -np.inf
    if 'controller_failed' in figures:
        out[np.asarray(figures['controller_failed'], dtype=bool)] = -np.inf
    return out


def has_threshold(config):
    """Return True when the configuration has a threshold on a figure (not only clamped)."""
    return any(key != 'clamped' for key in config.thresholds)


def require_threshold(config, method):
    """Raise ParameterError naming ``pass`` unless config has a figure's threshold."""
    if not has_threshold(config):
        raise ParameterError('pass', config.source.get('pass', {}),
                             f'--method {method} searches on the margin to the thresholds: '
                             f'give at least one of {", ".join(metrics.FIELDS)}')


def prepare(config, block):
    """
    Return what a block's closed loops need: (cols, steps, turbulence index, groups).

    cols: :func:`columns`; the rest as :func:`_plan` gives them.
    """
    cols = columns(config, block)
    return (cols,) + _plan(config, cols)


def _plan(config, cols):
    """
    Return (steps, turbulence index, groups) of runs given by their parameters.

    groups: the positions of the runs of each model combination that needs a signature
    of its own (the full inertia tensor, the actuator lag).
    """
    n = len(cols['index'])
    steps = config.steps
    index_of_turbulence = (turbulence_index(steps, config.vehicle.step_ns, config.sample_time)
                           if config.disturbance == 'turbulence' else np.zeros(steps, np.int64))
    tensor = np.zeros(n, dtype=bool)
    for axis in PRODUCT_AXES:
        tensor |= cols[f'inertia_products.{axis}'] != 0.0
    lagged = cols['actuator_time_constant'] > 0.0
    groups = [np.flatnonzero((tensor == full) & (lagged == lag))
              for full in (False, True) for lag in (False, True)]
    return steps, index_of_turbulence, [rows for rows in groups if rows.size]


def evaluate(config, block):
    """
    Return block's runs as {column: array}: the parameters, then FIGURES.

    The reference cascade's; :func:`.controllers.evaluate_block` flies every kind.
    """
    return evaluate_columns(config, columns(config, block))


def evaluate_columns(config, cols):
    """
    Run the closed loops of runs given by their parameters; return cols with FIGURES added.

    cols: {column: array (n,)} as :func:`columns` returns them (``index``, the two
    seeds, every sampled value and what :func:`derive` adds); other columns are kept.
    The reference cascade's (:func:`.controllers.evaluate_block` flies every kind).
    """
    if config.kind != 'reference':
        raise ValueError(f'runs.evaluate flies the reference cascade, not a {config.kind} '
                         'controller: use campaign.controllers.evaluate_block')
    steps, index_of_turbulence, groups = _plan(config, cols)
    n = len(cols['index'])
    figures = {name: np.empty(n) for name in metrics.FIELDS}
    figures['diverged'] = np.zeros(n, dtype=bool)
    figures['clamped'] = np.zeros(n, dtype=bool)
    for rows in groups:
        done = _group(config, cols, rows, steps, index_of_turbulence)
        for name, values in done.items():
            figures[name][rows] = values
    figures['passed'] = passed(config, figures)
    figures['margin'] = margin(config, figures)
    cols.update(figures)
    return cols
