"""
A campaign through ROS 2 controller nodes: each block's runs flown by fleet_sim over DDS.

``controller.kind: node`` (``study campaign --controller-node 'COMMAND'``): any
executable, started once per vehicle with ``--ros-args -r __ns:=/<vehicle> -p
use_sim_time:=true --params-file <its run's parameters>`` appended. ``controller.kind:
node_class`` (``--controller-node-class module:Class``): an rclpy Node class, the
fleet's N instances in one child process spun by one executor (:mod:`..ros.node_host`).

A block's draws are those of ``campaign.block`` (:func:`.runs.columns`); its runs are
grouped by the models that need an arithmetic of their own (the full inertia tensor,
the actuator lag: a fleet has one) and flown in consecutive fleets of ``campaign.fleet``
vehicles, vehicle ``run<index>``, by :func:`..ros.campaign_fleet.fly` in this process's
own ROS domain (:mod:`..ros.domain`, claimed once per worker process). Each run's figures
are the compiled campaign's (:func:`..control.metrics.of_run` on the states fleet_sim
stepped), except ``saturation_time``, counted on fleet_sim's own saturation flag (the
command cut to the vehicle's max_torque): a node's internal saturation is not visible
over DDS. A run whose node failed has no figures (null), ``controller_failed`` true,
its reason in ``failure`` and a margin of -inf.

Nothing here imports rclpy: :mod:`..ros.campaign_fleet` is imported when a fleet flies.
"""

from types import SimpleNamespace

import numpy as np

from . import runs
from .config import ParameterError
from .offline import inputs
from ..control import metrics

__all__ = ['check', 'controller_parameters', 'evaluate_block', 'fleet_parameters',
           'identity', 'replay', 'vehicle_name']

_AXES = ('x', 'y', 'z')
_IDENTITY = (0.0, 0.0, 0.0, 1.0)
# The runs' values fleet_sim takes per vehicle (the others are shared by the fleet).
_OWN = ('inertia', 'inertia_products', 'actuator_time_constant', 'noise_seed',
        'initial_angular_velocity', 'gyro_noise_density', 'gyro_bias_random_walk',
        'gyro_bias')
# fleet_sim's shared values a campaign's vehicle sets.
_SHARED = ('step_size', 'max_torque', 'max_angular_velocity')


def vehicle_name(index):
    """Return the fleet vehicle (and namespace) of run index: ``run<index>``."""
    return f'run{int(index)}'


# What a node campaign flies of the document: section -> its keys (None: all of them).
# Any other section or key (a model fleet_sim's lockstep does not take) is refused.
_FLOWN = {'campaign': None,
          'vehicle': ('max_torque', 'max_angular_velocity', 'step_size', 'publish_decimation',
                      'command_timeout'),
          'controller': None, 'inertia': None, 'actuator_time_constant': None, 'gyro': None,
          'initial_angular_velocity': None,
          'disturbance': None, 'setpoint': None, 'gains': None,
          'faults': ('motor_efficiency', 'time'), 'metrics': None, 'pass': None}
# Keys flown only at their neutral value.
_NEUTRAL = {('vehicle', 'actuation'): 'torque', ('controller', 'output'): 'torque',
            ('faults', 'motor_efficiency'): 1.0}


def _check_flown(document):
    """Refuse a section or key of document a node campaign does not fly, naming it."""
    rule = ('is not flown by a campaign through nodes (fleet_sim in lockstep takes the '
            'vehicle, its sensors and its profiles; flown sections: ' + ', '.join(_FLOWN) + ')')
    for section, value in document.items():
        if section not in _FLOWN:
            raise ParameterError(str(section), value, rule)
        keys = _FLOWN[section]
        for key, given in (value.items() if isinstance(value, dict) else ()):
            neutral = _NEUTRAL.get((section, key), _NEUTRAL)
            if given == neutral:
                continue
            if neutral is not _NEUTRAL:
                raise ParameterError(f'{section}.{key}', given,
                                     f'must be {neutral!r} for a campaign through nodes: '
                                     f'{given!r} is not flown by fleet_sim in lockstep')
            if keys is not None and key not in keys:
                raise ParameterError(f'{section}.{key}', given,
                                     'is not flown by a campaign through nodes (flown: '
                                     + ', '.join(keys) + ')')


def check(config):
    """Refuse, before any block, a node campaign fleet_sim cannot fly, naming the key."""
    _check_flown(config.source)
    if config.vehicle.publish_decimation != 1:
        raise ParameterError('vehicle.publish_decimation', config.vehicle.publish_decimation,
                             'must be 1 for a campaign through nodes (fleet_sim in lockstep '
                             'offers every step)')
    if config.kind == 'node_class':
        _import_class(config.target)


def _import_class(target):
    """Import module:Class (the working directory on the path), or refuse it by name."""
    import importlib
    import os
    import sys
    name, _, attribute = target.partition(':')
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        module = importlib.import_module(name)
    except Exception as error:  # noqa: B902 the user's module: any failure is reported
        raise ParameterError('controller.target', target,
                             f'does not import: {type(error).__name__}: {error}') from None
    if not callable(getattr(module, attribute, None)):
        raise ParameterError('controller.target', target,
                             f'does not import: module {name} has no class {attribute}')


def identity(config):
    """Return what ``campaign.json`` stores of the node: kind and target."""
    return {'kind': config.kind, 'target': config.target}


def _row(cols, at):
    return {name: (values[at].item() if hasattr(values[at], 'item') else values[at])
            for name, values in cols.items()}


def fleet_parameters(config, rows):
    """Return fleet_sim's parameters {name: value} of runs rows (a list of row mappings)."""
    first = inputs(config, rows[0]).sim
    out = {'publish_clock': True, 'command_timeout': 0.0, 'publish_decimation': 1}
    for key in _SHARED:
        value = getattr(first, key)
        out[key] = list(value) if isinstance(value, tuple) else value
    for row in rows:
        given = inputs(config, row)
        name = vehicle_name(row['index'])
        for key in _OWN:
            value = getattr(given.sim, key)
            out[f'{name}.{key}'] = list(value) if isinstance(value, tuple) else value
        for channel, profile in (('attitude_setpoint', given.setpoint),
                                 ('disturbance', given.disturbance)):
            if profile is None:
                continue
            for key, value in profile.as_dict().items():
                out[f'{name}.{channel}.{key}'] = (list(value) if isinstance(value, tuple)
                                                  else value)
    return out


def controller_parameters(config, row):
    """Return a run's node parameters: attitude_controller's of its gains, stamped setpoints."""
    values = inputs(config, row).controller.as_dict()
    values = {k: (list(v) if isinstance(v, tuple) else v) for k, v in values.items()}
    values['setpoint_stamped'] = True
    return values


def _figures(config, row, done, j):
    """Return run row's figures from vehicle j of a flown fleet (NaN where it failed)."""
    steps, v = config.steps, config.vehicle
    step_time = float(row['setpoint.time'])
    target = runs.target_of(float(row['setpoint.roll']), float(row['setpoint.pitch']),
                            float(row['setpoint.yaw']))
    _, angle, _, _, _ = metrics.levels(target, config.settling_band)
    time_ns = np.arange(steps + 1, dtype=np.int64) * v.step_ns
    setpoint = np.array([_IDENTITY if k * v.step_ns / 1e9 < step_time else target
                         for k in range(steps + 1)])
    run = SimpleNamespace(time_ns=time_ns, attitude_setpoint=setpoint,
                          orientation=done['orientation'][:, :, j],
                          saturated=np.append(done['saturated'][:, j], False)[:, None])
    running = metrics.of_run(run, step_time, target, config.settling_band, config.transient)
    return {k: float(x) for k, x in metrics.finish(running, steps, v.step_ns, step_time,
                                                   angle).items()}


def _fleets(config, cols):
    """Return the positions of each fleet's runs: each model group in consecutive fleets."""
    _, _, groups = runs._plan(config, cols)
    out = []
    for rows in groups:
        rows = sorted(rows.tolist())
        out += [rows[at:at + config.fleet] for at in range(0, len(rows), config.fleet)]
    return sorted(out)


def evaluate_columns(config, cols, on_start=None):
    """
    Fly runs given by their parameters through the configuration's node; return cols.

    cols as :func:`.runs.columns` returns them; the figures (:data:`.runs.FIGURES`),
    ``controller_failed`` and ``failure`` are added. on_start(pids) is called as each
    fleet's controller processes start.
    """
    from ..ros import campaign_fleet
    n = len(cols['index'])
    figures = {name: np.full(n, np.nan) for name in metrics.FIELDS}
    for name in ('diverged', 'clamped', 'controller_failed'):
        figures[name] = np.zeros(n, dtype=bool)
    failure = np.array([''] * n, dtype=object)
    for positions in _fleets(config, cols):
        rows = [_row(cols, at) for at in positions]
        names = [vehicle_name(row['index']) for row in rows]
        done = campaign_fleet.fly(
            (config.kind, config.target), names, fleet_parameters(config, rows),
            [controller_parameters(config, row) for row in rows], config.steps,
            config.lockstep_timeout, config.startup_timeout, on_start=on_start)
        for j, (at, row) in enumerate(zip(positions, rows)):
            reason = done['failure'][j]
            if reason:
                failure[at] = reason
                figures['controller_failed'][at] = True
                continue
            for name, value in _figures(config, row, done, j).items():
                figures[name][at] = value
            figures['diverged'][at] = done['diverged'][j]
            figures['clamped'][at] = done['clamped'][j]
    figures['passed'] = runs.passed(config, figures)
    figures['margin'] = runs.margin(config, figures)
    cols.update(figures)
    cols['failure'] = failure
    return cols


def evaluate_block(config, block, on_start=None):
    """Return block's runs as {column: array}, flown through the configuration's node."""
    return evaluate_columns(config, runs.columns(config, block), on_start)


def replay(config, index, on_start=None):
    """Return run index's row again, flown alone (a fleet of one) through its node."""
    block = int(index) // config.block
    at = int(index) - block * config.block
    cols = runs.columns(config, block)
    alone = {name: values[at:at + 1] for name, values in cols.items()}
    return _row(evaluate_columns(config, alone, on_start), 0)
