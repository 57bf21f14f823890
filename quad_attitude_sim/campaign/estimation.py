"""
A campaign's ``estimator:`` section: the attitude estimator, its sensors and the field, sampled.

With the section the controller flies on the estimate of attitude_estimator's filter
(:class:`..control.estimator.AttitudeEstimator`), fed the gyro, the accelerometer and the
magnetometer as attitude_sim publishes them; without it (every campaign before it) the
controller reads the true attitude, and nothing here runs. The keys (SI units)::

    estimator:
      gain, bias_gain, max_update_interval    sampled: the estimator's k_P (1/s), k_I
                                               (1/s^2) and max_update_interval (s)
      declination                              sampled (rad): the estimator's; by default
                                               each run's magnetic_field.declination
      use_mag, initialize_from_sample, initial_orientation, world_frame ('enu' only): fixed
      accelerometer: {noise_density, bias_random_walk, bias}   sampled, m/s^2 units
      magnetometer: {noise_density, bias}                      sampled, T units
      magnetic_field: {declination, inclination, strength}     sampled: rad, rad, T

The field's ENU vector (attitude_sim's ``magnetic_field``) of a declination D (east of
true north), an inclination I (positive down) and a strength B is :func:`field_enu`:
east B cos I sin D, north B cos I cos D, up -B sin I. Defaults: the estimator's own
(``config/attitude_estimator.yaml``), the sensor noise of ``config/imu_adis16448.yaml``
(zero biases, as there) and attitude_sim's default field (WMM2025 at Zurich).
"""

import math

import numpy as np

from ..control import estimation_kernel
from ..control import params as control_params
from ..physics import quaternion
from ..sim import sensors
from ..sim.params import ParameterError
from ..sim.streams import generator

__all__ = ['DEFAULTS', 'FIELD_DEFAULTS', 'derive', 'estimator_of', 'field_enu', 'parse',
           'rows', 'sim_changes']

# The estimator's sampled parameters, their defaults as the node's (declination: None, the
# run's field).
_DEFAULT = control_params.estimator_defaults()
SAMPLED = {'gain': _DEFAULT.gain, 'bias_gain': _DEFAULT.bias_gain, 'declination': None,
           'max_update_interval': _DEFAULT.max_update_interval}
FIXED = ('use_mag', 'initialize_from_sample', 'initial_orientation', 'world_frame')
# The sensors' noise of config/imu_adis16448.yaml (a test reads that file), zero biases.
DEFAULTS = {
    'accelerometer': {'noise_density': 4.0e-03, 'bias_random_walk': 6.0e-03,
                      'bias': [0.0, 0.0, 0.0]},
    'magnetometer': {'noise_density': 4.0e-08, 'bias': [0.0, 0.0, 0.0]},
}
_EAST, _NORTH, _UP = sensors.MAGNETIC_FIELD
# attitude_sim's default field as declination, inclination and strength (rad, rad, T).
FIELD_DEFAULTS = {'declination': math.atan2(_EAST, _NORTH),
                  'inclination': math.atan2(-_UP, math.hypot(_EAST, _NORTH)),
                  'strength': math.sqrt(_EAST * _EAST + _NORTH * _NORTH + _UP * _UP)}
_UNITS = {'accelerometer': ('m/s^2/sqrt(Hz)', 'm/s^3/sqrt(Hz)', 'm/s^2'),
          'magnetometer': ('T/sqrt(Hz)', None, 'T')}


def field_enu(declination, inclination, strength):
    """
    Return the ENU field (east, north, up) in T of a declination, inclination (rad), strength.

    Declination D east of true north, inclination I below the horizontal, strength B
    (T): (B cos I sin D, B cos I cos D, -B sin I). Floats or numpy arrays.
    """
    horizontal = strength * np.cos(inclination)
    return (horizontal * np.sin(declination), horizontal * np.cos(declination),
            -strength * np.sin(inclination))


def parse(section, sampled, h):
    """
    Validate the ``estimator`` section; add its sampled values to sampled; return the fixed.

    section: the mapping, or None (no estimator: nothing is added, None returned). h: the
    step size (s). Returns an :class:`..control.params.EstimatorParams` of the fixed values
    (the sampled ones at their defaults). Raises ParameterError naming the dotted key.
    """
    if section is None:
        return None
    from .draws import _check_support, _described, _mapping, _non_negative, _vector
    from .draws import distribution
    section = _mapping('estimator', section, tuple(SAMPLED) + FIXED + (
        'accelerometer', 'magnetometer', 'magnetic_field'))
    fixed = {key: section[key] for key in FIXED if key in section}
    if fixed.get('world_frame', 'enu') != 'enu':
        raise ParameterError('estimator.world_frame', fixed['world_frame'],
                             "must be 'enu': the controller's world frame")
    try:
        params = control_params.validate_estimator(fixed)
    except ParameterError as error:
        raise ParameterError(f'estimator.{error.name}', error.value, error.rule) from None
    for key, default in SAMPLED.items():
        if default is None and key not in section:
            continue
        name = f'estimator.{key}'
        dist = distribution(name, section.get(key, default))
        for lo, hi in dist.support():
            for value in (lo, hi):
                try:
                    control_params.validate_estimator({key: value})
                except ParameterError as error:
                    raise ParameterError(name, _described(dist),
                                         f'can draw {value!r}: {error.rule}') from None
        sampled[name] = dist
    for sensor, keys in (('accelerometer', ('noise_density', 'bias_random_walk', 'bias')),
                         ('magnetometer', ('noise_density', 'bias'))):
        given = _mapping(f'estimator.{sensor}', section.get(sensor, {}), keys)
        for key, unit in zip(keys, _UNITS[sensor]):
            value = given.get(key, DEFAULTS[sensor][key])
            if key == 'bias':
                for axis, dist in _vector(f'estimator.{sensor}.bias', value).items():
                    sampled[f'{sensor}_bias.' + axis.rsplit('.', 1)[1]] = dist
                continue
            dist = distribution(f'estimator.{sensor}.{key}', value)
            _check_support(f'estimator.{sensor}.{key}', dist, f'[0, inf) {unit}',
                           _non_negative)
            sampled[f'{sensor}_{key}'] = dist
    field = _mapping('estimator.magnetic_field', section.get('magnetic_field', {}),
                     tuple(FIELD_DEFAULTS))
    rules = {'declination': ('[-pi, pi] rad', lambda v: abs(v) <= math.pi),
             'inclination': ('[-pi / 2, pi / 2] rad', lambda v: abs(v) <= 0.5 * math.pi),
             'strength': ('(0, inf) T', lambda v: v > 0.0)}
    for key, default in FIELD_DEFAULTS.items():
        name = f'estimator.magnetic_field.{key}'
        dist = distribution(name, field.get(key, default))
        _check_support(name, dist, rules[key][0], rules[key][1])
        sampled[f'magnetic_field.{key}'] = dist
    return params


def derive(config, out):
    """Add what the runs take to out: the ENU field and the estimator's declination."""
    if getattr(config, 'estimator', None) is None:
        return out
    east, north, up = field_enu(out['magnetic_field.declination'],
                                out['magnetic_field.inclination'],
                                out['magnetic_field.strength'])
    out['magnetic_field.x'], out['magnetic_field.y'], out['magnetic_field.z'] = east, north, up
    if 'estimator.declination' not in config.sampled:
        out['estimator.declination'] = np.array(out['magnetic_field.declination'], float)
    return out


def _vector(cols, name, rows):
    return np.ascontiguousarray(np.array([cols[f'{name}.{a}'][rows] for a in 'xyz']))


# Sensors per block of the streams' transpose.
_BLOCK = 256


def _streams(seeds, active, key, samples):
    """Return the normals (6 samples, n) of the active sensors, each its own stream."""
    if not active.any():
        return np.zeros((0, len(active)))
    which = np.flatnonzero(active)
    streams = np.empty((len(which), 6 * samples))
    for j, seed in enumerate(seeds[which].tolist()):
        generator(seed, key).standard_normal(out=streams[j])
    everyone = len(which) == len(active)
    normals = (np.empty if everyone else np.zeros)((6 * samples, len(active)))
    # The transpose a block of streams at a time: each block's rows stay in the cache.
    for start in range(0, len(which), _BLOCK):
        columns = slice(start, start + _BLOCK) if everyone else which[start:start + _BLOCK]
        normals[:, columns] = streams[start:start + _BLOCK].T
    return normals


def rows(config, cols, at, steps):
    """
    Return the :class:`..control.estimation_kernel.Estimation` of the runs at positions at.

    None without an estimator. The estimate starts as the estimator's first sample sets
    it, from the readings of the state at t = 0 (level, the truths: no sample yet).
    """
    params = config.estimator
    if params is None:
        return None
    n = len(at)
    v = config.vehicle

    def take(name):
        return np.ascontiguousarray(np.asarray(cols[name], dtype=float)[at])

    samples = steps // v.publish_decimation
    seeds = np.asarray(cols['noise_seed'])[at]
    accel = np.ascontiguousarray(np.array([take('accelerometer_noise_density'),
                                           take('accelerometer_bias_random_walk')]))
    accel_bias = _vector(cols, 'accelerometer_bias', at)
    accel_active = (accel[0] > 0.0) | (accel[1] > 0.0) | (accel_bias != 0.0).any(axis=0)
    mag_noise = take('magnetometer_noise_density')
    mag_bias = _vector(cols, 'magnetometer_bias', at)
    mag_active = (mag_noise > 0.0) | (mag_bias != 0.0).any(axis=0)
    field = _vector(cols, 'magnetic_field', at)
    gravity = np.full(n, float(v.gravity))
    declination = take('estimator.declination')
    interval_ns = np.array([round(x * 1e9) for x in take('estimator.max_update_interval')])
    # The readings at t = 0: the truths of the initial state (the identity).
    level = quaternion.normalize_quaternion(quaternion.IDENTITY)
    q0 = tuple(np.full(n, c) for c in level)
    force = np.ascontiguousarray(np.array(sensors.specific_force(q0, None, None, None,
                                                                 gravity)))
    field_body = np.ascontiguousarray(np.array(sensors.magnetic_field(q0, tuple(field))))
    heading = 0.5 * math.pi - declination
    q = np.empty((4, n))
    for j in range(n):
        q[:, j] = estimation_kernel.first_estimate(
            params, float(heading[j]), tuple(force[:, j].tolist()),
            tuple(field_body[:, j].tolist()) if params.use_mag else None)
    return estimation_kernel.Estimation(
        q=q, bias=np.zeros((3, n)), attitude=np.empty((4, n)), rates=np.empty((3, n)),
        gains=np.ascontiguousarray(np.array([take('estimator.gain'),
                                             take('estimator.bias_gain')])),
        heading=heading, propagate=~(v.step_ns > interval_ns),
        use_mag=np.full(n, bool(params.use_mag)), force=force, accel_bias=accel_bias,
        accel=accel, accel_active=accel_active,
        accel_normals=_streams(seeds, accel_active, sensors.ACCELEROMETER, samples),
        field_body=field_body, mag_bias=mag_bias, mag_noise=mag_noise, mag_active=mag_active,
        mag_normals=_streams(seeds, mag_active, sensors.MAGNETOMETER, samples), field=field,
        gravity=gravity, interval_ns=interval_ns.astype(np.int64),
        last_ns=np.full(n, -1, dtype=np.int64))


def sim_changes(config, row):
    """Return attitude_sim's parameters of a run's sensors and field, from its row."""
    if config.estimator is None:
        return {}
    return {
        'accelerometer_noise_density': float(row['accelerometer_noise_density']),
        'accelerometer_bias_random_walk': float(row['accelerometer_bias_random_walk']),
        'accelerometer_bias': [float(row[f'accelerometer_bias.{a}']) for a in 'xyz'],
        'magnetometer_noise_density': float(row['magnetometer_noise_density']),
        'magnetometer_bias': [float(row[f'magnetometer_bias.{a}']) for a in 'xyz'],
        'magnetic_field': [float(row[f'magnetic_field.{a}']) for a in 'xyz']}


def estimator_of(config, row):
    """Return a run's :class:`..control.params.EstimatorParams` from its row, or None."""
    if config.estimator is None:
        return None
    return config.estimator.with_changes(**{
        key: float(row[f'estimator.{key}']) for key in SAMPLED})
