"""
The controller a campaign flies: the package's compiled cascade, or the user's own.

``controller.kind`` in the configuration (or ``study campaign --controller KIND:TARGET``):

* ``reference``: the package's cascade, compiled into the campaign kernel
  (:func:`..control.batch.closed_loop_rows`);
* ``compiled``: ``module:function``, a numba law of one vehicle fused into the kernel
  (:mod:`..control.fused`), replayed alone;
* ``policy``: an ONNX file (:mod:`.policy`), flown as a python controller;
* ``python``: ``controller.target: module:Class``, a vectorised numpy controller. The
  class is made with no arguments once per block; ``reset(parameters)`` is called once
  per block with a mapping of every column of the block's runs (the sampled values, the
  user's ``controller.parameters`` as ``parameters.NAME``, the seeds) and the fixed
  values (``vehicle.NAME`` and ``controller.NAME``, a vector's axes as ``.x``, ``.y``,
  ``.z``), each an array of the block's N runs; then ``update(t, attitude, rate,
  setpoint)`` once per control sample for the whole block, at t = k step_size s, with
  attitude (N, 4) quaternions [x, y, z, w] (body relative to world, ENU), rate (N, 3)
  the gyro's reading (body FLU, rad/s) and setpoint (N, 4) the attitude setpoint in
  force. It returns the torque (N, 3) float64 in N m, or ``(torque, saturated)`` with
  saturated (N,) bool, whether the command was cut on some axis (without it
  ``saturation_time`` is null). With the rotors (``vehicle.actuation: motors``) it
  returns the 4 rotor speeds (N, 4) float64 in rad/s instead (the plant's rotors take
  them as they are), reset() also gets the cascade's allocation
  (:func:`_allocation_values`), and a run whose imu is dropped keeps its command.
  Between two updates the block's plant is stepped by the
  compiled plant step of the reference kernel (:mod:`..control.stepped`), so the plant,
  the gyro, the disturbance and the figures are the reference kernel's code.

A controller is refused before any block runs (:func:`check`), naming it and what it
should have given, when it does not import, has the wrong signature, or returns the
wrong shape or dtype on a probe of two runs. A run whose command is not finite is
marked ``controller_failed`` and fails; its command is 0 from then on, and the
campaign goes on. The table's rows of a ``python`` block depend on the whole block
(numpy's products can depend on the batch's shape), so a run is replayed by running
its block again (:func:`replay`), after checking the controller's source file against
the hash in ``campaign.json`` (:func:`identity`).
"""

import hashlib
import importlib
import inspect
import os
import sys

import numpy as np

from . import runs
from .kinds import check_output, KEYS, KINDS, NODE_KINDS, parse, SUPPORTED, with_option
from ..sim.params import ParameterError

__all__ = ['KEYS', 'KINDS', 'SUPPORTED', 'check', 'check_output', 'evaluate',
           'evaluate_block', 'identity', 'load_class', 'load_law', 'parameters_of', 'parse',
           'replay', 'with_option']

# Fixed values a python controller's reset() gets, beside the block's columns.
CONTROLLER_VALUES = ('integral_limit', 'max_rate_setpoint', 'max_torque', 'inertia',
                     'feed_forward', 'anti_windup', 'max_update_interval',
                     'max_update_interval_ns')
VEHICLE_VALUES = ('step_size', 'step_ns', 'max_torque', 'max_angular_velocity',
                  'publish_decimation', 'gravity', 'magnetic_field')
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
_AXES = ('x', 'y', 'z')
_SHAPE = 'torque (N, 3) float64 N m, or (torque, saturated (N,) bool)'
_MOTORS_SHAPE = ('rotor speeds (N, 4) float64 rad/s (output: motors), or (speeds, saturated '
                 '(N,) bool)')


def _import(target):
    """Import module:Class's module (the working directory on the path, as python -m has it)."""
    name, _, attribute = target.partition(':')
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        module = importlib.import_module(name)
    except Exception as error:
        raise ParameterError('controller.target', target,
                             f'does not import: {type(error).__name__}: {error}') from None
    if not hasattr(module, attribute):
        raise ParameterError('controller.target', target,
                             f'does not import: module {name} has no {attribute}')
    return module, getattr(module, attribute)


def _arguments(function):
    """Return the names of a callable's parameters, or None when it has no signature."""
    try:
        return list(inspect.signature(function).parameters)
    except (TypeError, ValueError):
        return None


def load_class(target):
    """Return the controller class of module:Class, its signature checked."""
    _, cls = _import(target)
    if not inspect.isclass(cls):
        raise ParameterError('controller.target', target,
                             'must name a class (with reset(parameters) and update(t, '
                             'attitude, rate, setpoint))')
    for method, names in (('reset', ['parameters']),
                          ('update', ['t', 'attitude', 'rate', 'setpoint'])):
        function = getattr(cls, method, None)
        arguments = _arguments(function) if callable(function) else None
        if arguments is None or len(arguments) != len(names) + 1:
            raise ParameterError('controller.target', target,
                                 f'has the wrong signature: {cls.__name__}.{method} must be '
                                 f'{method}(self, {", ".join(names)})')
    return cls


def load_law(target):
    """Return (module, law, PARAMETERS, STATE) of a compiled law module:function, checked."""
    from ..control import fused
    module, law = _import(target)
    if not fused.is_compiled(law):
        raise ParameterError('controller.target', target,
                             'must name a numba-compiled function (numba.njit) '
                             'law(t, x, p, s, u) -> saturated')
    arguments = _arguments(law.py_func)
    if arguments is None or len(arguments) != 5:
        raise ParameterError('controller.target', target,
                             f'has the wrong signature: {law.__name__}('
                             f'{", ".join(arguments or [])}) must be law(t, x (11,), '
                             'p (P,), s (S,), u (3,)) -> saturated')
    names = getattr(module, 'PARAMETERS', None)
    size = getattr(module, 'STATE', None)
    if not isinstance(names, (tuple, list)) or not all(isinstance(v, str) for v in names):
        raise ParameterError('controller.target', target,
                             f'its module {module.__name__} must name the columns of p in '
                             'PARAMETERS, a tuple of strings')
    if not isinstance(size, int) or isinstance(size, bool) or size < 0:
        raise ParameterError('controller.target', target,
                             f'its module {module.__name__} must give STATE, the number of '
                             'values of s (an integer >= 0)')
    if not isinstance(getattr(module, 'ATTITUDE_ERROR', False), bool):
        raise ParameterError('controller.target', target,
                             f'its module {module.__name__} must give ATTITUDE_ERROR as '
                             'True (x (16,) with the attitude error) or False, not '
                             f'{module.ATTITUDE_ERROR!r}')
    return module, law, tuple(names), size


def source_file(target, kind='python'):
    """Return the path of the controller's source file (a policy's ONNX file)."""
    if kind == 'policy':
        return os.path.abspath(target)
    module, _ = _import(target)
    return os.path.abspath(inspect.getsourcefile(module))


def identity(config):
    """Return what ``campaign.json`` stores of the controller: kind, target, source hash."""
    if config.kind == 'reference':
        return {'kind': 'reference'}
    if config.kind in NODE_KINDS:
        from . import nodes
        return nodes.identity(config)
    path = source_file(config.target, config.kind)
    with open(path, 'rb') as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    return {'kind': config.kind, 'target': config.target, 'source': path, 'sha256': digest}


def parameters_of(config, cols, rows=None):
    """Return reset()'s mapping: every column of the runs at rows, and the fixed values."""
    rows = slice(None) if rows is None else rows
    out = {name: np.array(values[rows]) for name, values in cols.items()}
    n = len(out['index'])
    for prefix, holder, names in (('controller', config.controller, CONTROLLER_VALUES),
                                  ('vehicle', config.vehicle, VEHICLE_VALUES)):
        for name in names:
            value = getattr(holder, name)
            if isinstance(value, (tuple, list)):
                for axis, v in zip(_AXES, value):
                    out[f'{prefix}.{name}.{axis}'] = np.full(n, v)
            else:
                out[f'{prefix}.{name}'] = np.full(n, value)
    if config.motors:
        out.update(_allocation_values(config.controller, n))
    return out


def _allocation_values(controller, n):
    """
    Return the cascade's allocation as reset() gets it with the rotors (arrays of n runs).

    ``controller.hover_thrust`` (N), ``controller.rotor_min_speed`` and ``.rotor_max_speed``
    (rad/s), and ``controller.allocation.R.J``, the rows of the healthy mixer the
    controller allocates with (:class:`~..control.allocation.Allocator`'s): R ``thrust``
    (N s^2), ``x``, ``y``, ``z`` (N m s^2), J the rotor 1 to 4.
    """
    from ..control.allocation import Allocator
    allocator = Allocator.of(controller)
    out = {f'controller.{name}': np.full(n, float(getattr(controller, name)))
           for name in ('hover_thrust', 'rotor_min_speed', 'rotor_max_speed')}
    for name, row in zip(('thrust',) + _AXES, allocator.rows):
        for j, value in enumerate(row):
            out[f'controller.allocation.{name}.{j + 1}'] = np.full(n, value)
    return out


def _maker(config):
    """Return a function making the block's controller: the class, or a policy's loader."""
    if config.kind == 'policy':
        from .kinds import observation
        from .policy import Policy, session
        mode = observation(config)
        session(config.target, mode)
        return lambda: Policy(config.target, mode)
    return load_class(config.target)


def _outputs(target, result, n, motors=False):
    """
    Return (command, saturated or None) of update's result, or raise naming the shape.

    command: torque (n, 3), or with motors (``output: motors``) rotor speeds (n, 4).
    """
    shape = (_MOTORS_SHAPE if motors else _SHAPE).replace('N', str(n))
    saturated = None
    if isinstance(result, tuple):
        if len(result) != 2:
            raise ParameterError('controller.target', target,
                                 f'update returned a tuple of {len(result)}: it must return '
                                 f'{shape}')
        result, saturated = result
    if not isinstance(result, np.ndarray) or result.shape != (n, 4 if motors else 3) or \
            result.dtype != np.float64:
        got = (f'shape {result.shape} dtype {result.dtype}' if isinstance(result, np.ndarray)
               else type(result).__name__)
        raise ParameterError('controller.target', target,
                             f'update returned {got}: it must return {shape}')
    if saturated is not None and (not isinstance(saturated, np.ndarray) or
                                  saturated.shape != (n,) or saturated.dtype != np.bool_):
        got = (f'shape {saturated.shape} dtype {saturated.dtype}'
               if isinstance(saturated, np.ndarray) else type(saturated).__name__)
        raise ParameterError('controller.target', target,
                             f'update returned saturated as {got}: it must be ({n},) bool')
    return result, saturated


def check(config):
    """
    Refuse, before any block runs, a controller that cannot fly the campaign.

    Imports it, checks its signature, and probes it on the first two runs of block 0:
    reset, then one update at t = 0 level, with the run's initial rate.
    """
    if config.kind == 'reference':
        return
    if config.kind in NODE_KINDS:
        from . import nodes
        return nodes.check(config)
    if config.kind == 'compiled':
        return _check_law(config)
    columns = runs.columns
    cls = _maker(config)
    cols = columns(config, 0)
    rows = np.arange(min(2, len(cols['index'])))
    n = len(rows)
    try:
        controller = cls()
        controller.reset(parameters_of(config, cols, rows))
        rate = np.array([cols[f'initial_angular_velocity.{a}'][rows] for a in _AXES]).T
        result = controller.update(0.0, np.tile(IDENTITY, (n, 1)), np.ascontiguousarray(rate),
                                   np.tile(IDENTITY, (n, 1)))
    except ParameterError:
        raise
    except Exception as error:
        raise ParameterError('controller.target', config.target,
                             f'failed on a probe of {n} runs: {type(error).__name__}: '
                             f'{error}') from None
    _, saturated = _outputs(config.target, result, n, config.motors)
    if saturated is None and 'saturation_time' in config.thresholds:
        raise ParameterError('pass.saturation_time', config.thresholds['saturation_time'],
                             f'needs the saturation of the controller, and '
                             f'{config.target} does not return it (update returns no '
                             'saturated)')


def _law_parameters(config, cols, names, rows=None):
    """Return p's rows (n, P) of the runs at rows; refuse a name that is no column."""
    values = parameters_of(config, cols, rows)
    missing = [name for name in names if name not in values]
    if missing:
        raise ParameterError('controller.target', config.target,
                             f'its PARAMETERS name {", ".join(missing)}, which the campaign '
                             f'does not have: sample them in controller.parameters '
                             '(parameters.NAME), or use a column of the table')
    out = np.empty((len(values['index']), len(names)))
    for j, name in enumerate(names):
        out[:, j] = values[name]
    return out


def _check_law(config):
    """Probe a compiled law on two runs at t = 0, level; refuse it naming what is wrong."""
    columns = runs.columns
    from ..control import fused
    module, law, names, size = load_law(config.target)
    cols = columns(config, 0)
    rows = np.arange(min(2, len(cols['index'])))
    p = _law_parameters(config, cols, names, rows)
    size_x = fused.input_size(module)
    for j in rows:
        x = fused.inputs(IDENTITY, [cols[f'initial_angular_velocity.{a}'][j] for a in _AXES],
                         IDENTITY, size_x)
        u = np.zeros(3)
        try:
            saturated = law(0.0, x, p[j], np.zeros(size), u)
        except Exception as error:
            raise ParameterError('controller.target', config.target,
                                 f'failed on a probe: {type(error).__name__}: '
                                 f'{str(error).splitlines()[0] if str(error) else ""}'
                                 ' (law(t float, x (11,) float64, p (P,) float64, s (S,) '
                                 'float64, u (3,) float64) -> bool)') from None
        if not isinstance(saturated, (bool, np.bool_)):
            raise ParameterError('controller.target', config.target,
                                 f'returned {type(saturated).__name__}: the law must write '
                                 'the torque into u (3,) float64 and return saturated, a '
                                 'bool')
    _, key = fused.kernel(law, module)
    print(f'controller: compiled law {config.target}, kernel {key}: compiled on first use '
          "for each model combination (numba's cache keeps it)", file=sys.stderr)


def _fly_law(config, cols, groups, steps, index_of_turbulence):
    """Fly a block's runs with the compiled law, each group in one kernel call."""
    group_inputs = runs.group_inputs
    from ..control import batch, fused, metrics
    module, law, names, size = load_law(config.target)
    loop, _ = fused.kernel(law, module)
    size_x = fused.input_size(module)
    n = len(cols['index'])
    v = config.vehicle
    figures = {name: np.empty(n) for name in metrics.FIELDS}
    for name in ('diverged', 'clamped', 'controller_failed'):
        figures[name] = np.zeros(n, dtype=bool)
    for rows in groups:
        g = group_inputs(config, cols, rows, steps, index_of_turbulence)
        failed = np.zeros(g.n, dtype=np.bool_)
        run, state, model, disturbance, gyro, rows_of, tensor, lag = batch.records(
            g, steps, v.step_ns, config.settling_band, config.transient,
            v.publish_decimation, index_of_turbulence)
        law_rows = fused.LawRows(_law_parameters(config, cols, names, rows),
                                 np.zeros((g.n, size)), failed, np.empty((g.n, size_x)),
                                 np.empty((g.n, 3)),
                                 np.empty((5, g.n if size_x == fused.ERROR_INPUTS else 0)))
        loop(batch.Rows(run, state, model, disturbance, gyro, rows_of), law_rows, tensor,
             lag, g.estimator)
        done = metrics.finish(g.running, steps, v.step_ns, g.step_time, g.angle)
        done.update(diverged=g.diverged, clamped=g.clamped, controller_failed=failed)
        for name, values in done.items():
            figures[name][rows] = values
    return figures


class _Group:
    """The kernel's rows of one model combination of a block, and where its runs sit."""

    def __init__(self, config, cols, rows, steps, index_of_turbulence):
        group_inputs = runs.group_inputs
        from ..control import batch, stepped
        self.rows = rows
        self.g = group_inputs(config, cols, rows, steps, index_of_turbulence)
        self.records = batch.records(self.g, steps, config.vehicle.step_ns,
                                     config.settling_band, config.transient,
                                     config.vehicle.publish_decimation, index_of_turbulence)
        self.scratch = self.records[5].scratch
        self.rotors = self.g.rotors
        # The controller's command, written here before each call (views of the rows):
        # the torque, or with the rotors their 4 speeds.
        self.command = (self.scratch[stepped.TORQUE] if self.rotors is None
                        else self.rotors.command)
        self.cut = self.records[5].flags[stepped.CUT]

    def call(self, start, sample):
        """Start the group's loops (start), or take sample's body after the controller."""
        from ..control import batch, stepped
        stepped.sample_rows(start, sample, batch.Rows(*self.records[:6]), *self.records[6:],
                            self.rotors, self.g.faults, self.g.estimator)

    def rate(self):
        """Return the rate the controller reads: the gyro's reading, or the truth without."""
        from ..control import stepped
        # With the sensor faults the reading row holds the truth without a gyro, and stuck
        # axes.
        if self.g.gyro_on or self.g.faults is not None:
            return self.scratch[stepped.MEASURED]
        return self.g.omega

    def dropped(self):
        """Return (n,) bool, True for a vehicle whose imu of this sample was lost (faults)."""
        if self.g.faults is None:
            return np.zeros(self.g.n, dtype=bool)
        return self.g.faults.dropped


def evaluate(config, cols, groups, steps, index_of_turbulence):
    """
    Fly a block's runs with the configuration's python controller; return their figures.

    groups: the positions of the runs of each model combination (one compiled plant
    step each); the controller sees the whole block at once. Returns {figure: (N,)}:
    metrics.FIELDS, diverged, clamped and controller_failed.
    """
    if config.kind == 'compiled':
        return _fly_law(config, cols, groups, steps, index_of_turbulence)
    from ..control import batch, estimation_kernel, metrics
    n = len(cols['index'])
    v = config.vehicle
    parts = [_Group(config, cols, rows, steps, index_of_turbulence) for rows in groups]
    controller = _maker(config)()
    controller.reset(parameters_of(config, cols))
    for part in parts:
        part.call(True, batch.Sample(0, 0.0, 0, 0, False, 0, 0.0, 0, 0))
    failed = np.zeros(n, dtype=bool)
    reported = True
    cursor = samples = last_sample_ns = 0
    attitude, rate, setpoint = np.empty((n, 4)), np.empty((n, 3)), np.empty((n, 4))
    for k in range(steps + 1):
        time_ns = k * v.step_ns
        time = time_ns / 1e9
        for part in parts:
            e = part.g.estimator
            if e is None:
                attitude[part.rows] = part.g.q.T
                rate[part.rows] = part.rate().T
            else:
                # The estimator's update on the sensors' readings: its attitude and rate.
                if part.g.faults is None:
                    estimation_kernel.filter_rows(e, part.rate(), k == 0, v.step_ns / 1e9)
                else:
                    estimation_kernel.filter_held_rows(e, part.rate(), time_ns,
                                                       part.g.faults.dropped)
                attitude[part.rows] = e.attitude.T
                rate[part.rows] = e.rates.T
            setpoint[part.rows] = np.where((time < part.g.step_time)[:, None], IDENTITY,
                                           part.g.target.T)
        command, saturated = _outputs(config.target, controller.update(
            time, attitude.copy(), rate.copy(), setpoint.copy()), n, config.motors)
        reported = reported and saturated is not None
        failed |= ~np.isfinite(command).all(axis=1)
        command = np.where(failed[:, None], 0.0, command)
        cut = (saturated if saturated is not None else np.zeros(n, dtype=bool)) & ~failed
        upto = int(index_of_turbulence[k]) if k < steps else cursor
        sampling = (k + 1) % v.publish_decimation == 0
        now_ns = time_ns + v.step_ns
        # The sample's step (first and last are the kernel's: every vehicle of a part).
        sample = batch.Sample(k, time, cursor, max(cursor, upto), bool(sampling), 6 * samples,
                              (now_ns - last_sample_ns) / 1e9, 0, 0)
        for part in parts:
            # A vehicle whose imu was dropped keeps its command, as the cascade's does.
            held = part.dropped()
            part.command[:] = np.where(held, part.command, command[part.rows].T)
            part.cut[:] = np.where(held, part.cut, cut[part.rows])
            part.call(False, sample)
        cursor = max(cursor, upto)
        if k < steps and sampling:
            samples += 1
            last_sample_ns = now_ns
    figures = {name: np.empty(n) for name in metrics.FIELDS}
    figures['diverged'] = np.zeros(n, dtype=bool)
    figures['clamped'] = np.zeros(n, dtype=bool)
    for part in parts:
        done = metrics.finish(part.g.running, steps, v.step_ns, part.g.step_time, part.g.angle)
        done['diverged'], done['clamped'] = part.g.diverged, part.g.clamped
        for name, values in done.items():
            figures[name][part.rows] = values
    if not reported:
        figures['saturation_time'][:] = np.nan
    figures['controller_failed'] = failed
    return figures


def evaluate_block(config, block):
    """Return block's runs as {column: array} flown by the configuration's controller."""
    if config.kind == 'reference':
        return runs.evaluate(config, block)
    if config.kind in NODE_KINDS:
        from . import nodes
        return nodes.evaluate_block(config, block)
    cols, steps, index_of_turbulence, groups = runs.prepare(config, block)
    figures = evaluate(config, cols, groups, steps, index_of_turbulence)
    figures['passed'] = runs.passed(config, figures)
    figures['margin'] = runs.margin(config, figures)
    cols.update(figures)
    return cols


def replay(config, stored, index):
    """
    Return run index's row again by running its whole block (a python controller's run).

    stored: the controller's entry of ``campaign.json`` (:func:`identity`); a source
    file that changed since the campaign ran is refused, naming it.
    """
    now = identity(config)
    if stored is None or stored.get('kind') != config.kind:
        raise ParameterError('campaign.json', stored,
                             f'holds no controller of kind {config.kind} to replay')
    if now['sha256'] != stored.get('sha256'):
        raise ParameterError('controller.target', config.target,
                             f'its source file {now["source"]} changed since the campaign '
                             f'ran (sha256 {stored.get("sha256")}, now {now["sha256"]}): '
                             "the replay would not be the campaign's run")
    block = int(index) // config.block
    at = int(index) - block * config.block
    if config.kind == 'compiled':
        # Alone: a law's vehicle does not depend on the others of its block.
        cols, steps, index_of_turbulence, _ = runs.prepare(config, block)
        alone = {name: values[at:at + 1] for name, values in cols.items()}
        figures = _fly_law(config, alone, [np.arange(1)], steps, index_of_turbulence)
        figures['passed'] = runs.passed(config, figures)
        figures['margin'] = runs.margin(config, figures)
        alone.update(figures)
        return {name: values[0].item() for name, values in alone.items()}
    cols = evaluate_block(config, block)
    return {name: (values[at].item() if hasattr(values[at], 'item') else values[at])
            for name, values in cols.items()}
