"""
Torque and disturbance profiles: pure functions of time, free of ROS.

A profile is a torque vector (N m, body frame) as a function of time t (s). It
is described by a small mapping (a dict or a YAML block) whose ``profile`` key
names its kind and whose other keys are its values, e.g.::

    profile: gust
    torque: [0.0, 0.1, 0.0]   # N m
    start: 0.5                # s
    end: 0.6                  # s

:func:`from_dict` validates such a mapping and returns a :class:`Profile`;
a broken rule raises :class:`~.params.ParameterError` naming the key, the
value and the rule. A profile is a callable ``profile(t) -> (x, y, z)`` for
scalar t, so it can be given to :func:`.rigid_body.simulate` as ``torque``
(evaluated at the RK4 stage times), and :meth:`Profile.sample` gives an
array for many times. The study tool and the scenario node both build their
inputs from these.

Kinds (keys and defaults in :data:`KINDS`):

* ``zero``: no torque.
* ``constant``: ``torque`` for all t.
* ``sinusoid``: ``amplitude_i sin(2 pi frequency_i t + phase_i)`` per axis;
  the defaults are the study's phase-shifted excitation (0.05 N m, 1 Hz,
  phases 0, 2 pi / 3, 4 pi / 3).
* ``step``: zero before ``time``, ``torque`` from ``time`` on (t >= time).
* ``gust``: ``torque`` on the window start <= t < end, zero outside; the
  defaults are the study's gust, [0, 0.1, 0] N m from 0.5 s to 0.6 s.

* ``turbulence``: a first-order Gauss-Markov (Ornstein-Uhlenbeck) torque per
  axis, x' = -x / tau_c + sigma sqrt(2 / tau_c) w(t): stationary standard
  deviation ``sigma`` (N m), ``correlation_time`` tau_c (s), autocorrelation
  exp(-|lag| / tau_c). It is sampled every ``sample_time`` s with the exact
  discretisation x_{k+1} = phi x_k + sigma sqrt(1 - phi^2) n_k, phi =
  exp(-sample_time / tau_c), n_k standard normals from a numpy Generator seeded
  with ``seed``, and x_0 drawn from the stationary law; the torque at t is
  x_k for k = floor(t / sample_time) (held in between). The exact recursion
  keeps sigma and the autocorrelation at every sample time chosen, with no
  discretisation error. A profile is a function of t alone (the same t gives
  the same torque, whatever was asked before), so RK4 stage times, a batch and
  a scenario node at any rate all see one realisation per seed.

Attitude setpoint kinds (for ``attitude_setpoint``, a quaternion [x, y, z, w]
as a function of t, body relative to world; :data:`ATTITUDE_KINDS`):

* ``attitude_steps``: level (the identity) before ``times[0]``, then from
  ``times[i]`` on (t >= times[i]) the attitude of ``roll[i]``, ``pitch[i]``,
  ``yaw[i]`` (rad, about the fixed x, y, z axes, REP 103). The lists have one
  entry per step; times strictly increase.

Fault schedules (:class:`FaultSchedule`): motor efficiencies, stuck gyro axes and imu
dropouts at given times, as the simulator parameters of each time; the closed loop
applies them offline and the scenario node sets them on attitude_sim.

Why the gust's window is half-open although the study writes 0.5 <= t <= 0.6:
RK4 samples the torque at stage times, and the step that ends at t = end and
the step that starts there both sample that instant. On a step grid through
the window's edges a half-open window gives RK4 the impulse torque * (end -
start) exactly; a closed one adds h/3 to the duration (h = 0.01 s: +3.3 % on
the study's gust). The half-open window also reproduces the published gust
figure (omega_y = 3.38 rad/s at 0.6 s, peak 3.67 rad/s near 1.4 s, 3.50 rad/s
at 2 s), which the closed window misses by about 0.15 rad/s. ``step`` follows
the same convention (torque from ``time`` on, t >= time).
"""

from dataclasses import dataclass
import math
from numbers import Integral, Real

import numpy as np

from .params import ParameterError
from ..physics.quaternion import from_euler

__all__ = ['ATTITUDE_KINDS', 'FAULTS', 'FaultSchedule', 'KINDS', 'Profile', 'TORQUE_KINDS',
           'TurbulenceBank', 'from_dict', 'from_yaml', 'describe_vector',
           'gauss_markov_coefficients', 'gauss_markov_next']

ZERO = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Key:
    """One value of a profile kind: its default, unit, and what it must be."""

    default: object
    unit: str
    rule: str          # the rule as the error message states it
    vector: bool       # 3 numbers [x, y, z] or one number
    sequence: bool = False  # a list of one or more numbers, one per step


def _finite(v):
    return math.isfinite(v)


def _non_negative(v):
    return math.isfinite(v) and v >= 0.0


def _positive(v):
    return math.isfinite(v) and v > 0.0


_RULES = {'finite': _finite, 'finite and >= 0': _non_negative, 'finite and > 0': _positive}
# Values that are integers, not floats (a seed).
_INTEGER = 'an integer >= 0'

KINDS = {
    'zero': {},
    'constant': {
        'torque': Key([0.0, 0.0, 0.0], 'N m', 'finite', True),
    },
    'sinusoid': {
        'amplitude': Key([0.05, 0.05, 0.05], 'N m', 'finite and >= 0', True),
        'frequency': Key([1.0, 1.0, 1.0], 'Hz', 'finite and >= 0', True),
        'phase': Key([0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0], 'rad', 'finite', True),
    },
    'step': {
        'torque': Key([0.1, 0.0, 0.0], 'N m', 'finite', True),
        'time': Key(0.0, 's', 'finite', False),
    },
    'gust': {
        'torque': Key([0.0, 0.1, 0.0], 'N m', 'finite', True),
        'start': Key(0.5, 's', 'finite', False),
        'end': Key(0.6, 's', 'finite', False),
    },
    'turbulence': {
        'sigma': Key([0.01, 0.01, 0.01], 'N m', 'finite and >= 0', True),
        'correlation_time': Key([0.2, 0.2, 0.2], 's', 'finite and > 0', True),
        'sample_time': Key(0.01, 's', 'finite and > 0', False),
        'seed': Key(0, '', _INTEGER, False),
    },
    'attitude_steps': {
        'times': Key([0.0], 's', 'finite', False, sequence=True),
        'roll': Key([0.0], 'rad', 'finite', False, sequence=True),
        'pitch': Key([0.0], 'rad', 'finite', False, sequence=True),
        'yaw': Key([0.0], 'rad', 'finite', False, sequence=True),
    },
}
# What each kind's value is: a torque (N m, 3 values) or an attitude (quaternion, 4).
ATTITUDE_KINDS = ('attitude_steps',)
TORQUE_KINDS = tuple(kind for kind in KINDS if kind not in ATTITUDE_KINDS)
IDENTITY = (0.0, 0.0, 0.0, 1.0)


def _is_number(value):
    return isinstance(value, Real) and not isinstance(value, bool)


def _check(name, key, value):
    """Return value as a float or a tuple of floats, or raise naming the rule."""
    if key.rule == _INTEGER:
        if not isinstance(value, Integral) or isinstance(value, bool) or value < 0:
            raise ParameterError(name, value, f'must be {_INTEGER}')
        return int(value)
    check = _RULES[key.rule]
    if key.sequence:
        if (isinstance(value, (str, bytes)) or not hasattr(value, '__len__') or not value
                or not all(_is_number(v) for v in value)):
            raise ParameterError(name, value if not hasattr(value, '__len__') else list(value),
                                 f'must be a list of one or more numbers ({key.unit})')
        result = tuple(float(v) for v in value)
        if not all(check(v) for v in result):
            raise ParameterError(name, list(value),
                                 f'each element must be {key.rule} ({key.unit})')
        return result
    if key.vector:
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
            raise ParameterError(name, value, f'must be a list of 3 numbers ({key.unit})')
        if len(value) != 3:
            raise ParameterError(name, list(value),
                                 f'must have exactly 3 elements [x, y, z], got {len(value)}')
        if not all(_is_number(v) for v in value):
            raise ParameterError(name, list(value), f'must be a list of 3 numbers ({key.unit})')
        result = tuple(float(v) for v in value)
        if not all(check(v) for v in result):
            raise ParameterError(name, list(value),
                                 f'each element must be {key.rule} ({key.unit})')
        return result
    if not _is_number(value):
        raise ParameterError(name, value, f'must be a number ({key.unit})')
    if not check(float(value)):
        raise ParameterError(name, value, f'must be {key.rule} ({key.unit})')
    return float(value)


class Profile:
    """
    A validated torque profile: call it with t (s) to get (x, y, z) in N m.

    Build one with :func:`from_dict`. ``kind`` is the profile's name and
    ``values`` its validated values by key (floats, or 3-tuples of floats).
    """

    def __init__(self, kind, values):
        self.kind = kind
        self.values = dict(values)
        v = self.values
        if kind == 'zero':
            self._at = self._zero
        elif kind == 'constant':
            self._at = self._constant
        elif kind == 'sinusoid':
            self._omega = tuple(2.0 * math.pi * f for f in v['frequency'])
            self._at = self._sinusoid
        elif kind == 'step':
            self._at = self._step
        elif kind == 'gust':
            self._at = self._gust
        elif kind == 'turbulence':
            self._at = _GaussMarkov(v['sigma'], v['correlation_time'], v['sample_time'],
                                    v['seed']).at
        else:
            self._attitudes = tuple(from_euler(r, p, y) for r, p, y in
                                    zip(v['roll'], v['pitch'], v['yaw']))
            self._at = self._attitude_steps
        self.width = 4 if kind in ATTITUDE_KINDS else 3

    def _zero(self, t):
        return ZERO

    def _constant(self, t):
        return self.values['torque']

    def _sinusoid(self, t):
        a, p = self.values['amplitude'], self.values['phase']
        w = self._omega
        return (a[0] * math.sin(w[0] * t + p[0]),
                a[1] * math.sin(w[1] * t + p[1]),
                a[2] * math.sin(w[2] * t + p[2]))

    def _step(self, t):
        return self.values['torque'] if t >= self.values['time'] else ZERO

    def _gust(self, t):
        v = self.values
        return v['torque'] if v['start'] <= t < v['end'] else ZERO

    def _attitude_steps(self, t):
        attitude = IDENTITY
        for start, q in zip(self.values['times'], self._attitudes):
            if t < start:
                break
            attitude = q
        return attitude

    def __call__(self, t):
        """Return the value at time t (s): a torque (3 floats, N m) or a quaternion (4)."""
        return self._at(float(t))

    def sample(self, times):
        """Return the value at each of the given times (s) as an array of shape (n, width)."""
        return np.array([self._at(float(t)) for t in np.asarray(times, dtype=float).ravel()],
                        dtype=float).reshape(-1, self.width)

    def step_times(self):
        """Return the times (s) at which the value jumps: steps, gust edges; else ()."""
        v = self.values
        if self.kind == 'attitude_steps':
            return v['times']
        if self.kind == 'step':
            return (v['time'],)
        if self.kind == 'gust':
            return (v['start'], v['end'])
        return ()

    def as_dict(self):
        """Return the describing mapping (``profile`` and every value, lists for vectors)."""
        out = {'profile': self.kind}
        out.update({k: (list(v) if isinstance(v, tuple) else v) for k, v in self.values.items()})
        return out

    def describe(self):
        """Return a one-line human description with units, for titles and summaries."""
        v = self.values
        if self.kind == 'zero':
            return 'zero torque'
        if self.kind == 'constant':
            return f'constant {describe_vector(v["torque"])} N m'
        if self.kind == 'step':
            return f'step to {describe_vector(v["torque"])} N m at t = {v["time"]:g} s'
        if self.kind == 'gust':
            return (f'gust {describe_vector(v["torque"])} N m on '
                    f'{v["start"]:g} <= t < {v["end"]:g} s')
        if self.kind == 'turbulence':
            return (f'turbulence sigma = {_same_or_list(v["sigma"])} N m, correlation time '
                    f'{_same_or_list(v["correlation_time"])} s, sampled every '
                    f'{v["sample_time"]:g} s, seed {v["seed"]}')
        if self.kind == 'attitude_steps':
            return 'attitude steps (roll, pitch, yaw in degrees) ' + ', '.join(
                f'at {t:g} s to ({math.degrees(r):.4g}, {math.degrees(p):.4g}, '
                f'{math.degrees(y):.4g})'
                for t, r, p, y in zip(v['times'], v['roll'], v['pitch'], v['yaw']))
        return (f'sinusoid A = {_same_or_list(v["amplitude"])} N m, '
                f'f = {_same_or_list(v["frequency"])} Hz, '
                f'phases {", ".join(_phase(p) for p in v["phase"])}')

    def __eq__(self, other):
        return isinstance(other, Profile) and self.as_dict() == other.as_dict()

    def __repr__(self):
        return f'Profile({self.as_dict()!r})'


def gauss_markov_coefficients(sigma, correlation_time, sample_time):
    """Return (phi, kick) per axis of x_{k+1} = phi x_k + kick n_k, the exact recursion."""
    phi = tuple(math.exp(-sample_time / tc) for tc in correlation_time)
    # sigma sqrt(1 - phi^2), with expm1 so a short sample_time keeps its digits.
    kick = tuple(s * math.sqrt(-math.expm1(-2.0 * sample_time / tc))
                 for s, tc in zip(sigma, correlation_time))
    return phi, kick


def gauss_markov_next(x, phi, kick, normals):
    """Return x_{k+1} = phi x_k + kick n_k per axis (3 floats each): the exact recursion."""
    return (phi[0] * x[0] + kick[0] * normals[0],
            phi[1] * x[1] + kick[1] * normals[1],
            phi[2] * x[2] + kick[2] * normals[2])


class _GaussMarkov:
    """
    An Ornstein-Uhlenbeck path per axis on the grid k * sample_time, as a function of t.

    The path is made in chunks of _CHUNK samples, in order, from one seeded
    Generator; only the current chunk is kept. A time before the current chunk
    starts the path again from the seed, so the value at t never depends on the
    order of the calls.
    """

    _CHUNK = 4096
    # Slack so that t = k * sample_time computed in floating point (a hair below the
    # grid point) still counts as sample k.
    _SLACK = 1e-6

    def __init__(self, sigma, correlation_time, sample_time, seed):
        self._sigma = sigma
        self._dt = sample_time
        self._seed = seed
        self._phi, self._kick = gauss_markov_coefficients(sigma, correlation_time,
                                                          sample_time)
        self._restart()

    def _restart(self):
        self._rng = np.random.default_rng(self._seed)
        n = self._rng.standard_normal(3)
        self._first = 0
        self._values = [tuple(float(s * z) for s, z in zip(self._sigma, n))]

    def _extend(self):
        phi, kick = self._phi, self._kick
        x = self._values[-1]
        values = [x]
        for n in self._rng.standard_normal((self._CHUNK, 3)).tolist():
            x = gauss_markov_next(x, phi, kick, n)
            values.append(x)
        self._first += len(self._values) - 1
        self._values = values

    def at(self, t):
        k = max(0, math.floor(t / self._dt + self._SLACK))
        if k < self._first:
            self._restart()
        while k >= self._first + len(self._values):
            self._extend()
        return self._values[k - self._first]


class TurbulenceBank:
    """
    N turbulence torques as rows, path i bit for bit the ``turbulence`` profile with seed i.

    sigma (3 values, N m), correlation_time (3 values, s) and sample_time (s) are
    shared, as the profile's values. After :meth:`reset`, ``torque`` (3, N) holds
    each path's x_0 (drawn from the stationary law with the path's first 3
    normals, as the profile does); each :meth:`advance` moves the given paths to
    their next sample, x_{k+1} = phi x_k + sigma sqrt(1 - phi^2) n_k, with the
    profile's coefficients and operations. So after k advances path i holds the
    profile's value at t = k sample_time, the torque of its step k.
    """

    def __init__(self, n, sigma, correlation_time, sample_time, block=None):
        from .streams import NormalStreams
        self.sigma = tuple(float(v) for v in sigma)
        phi, kick = gauss_markov_coefficients(self.sigma, correlation_time, sample_time)
        self._phi = np.array(phi)[:, None]
        self._kick = np.array(kick)[:, None]
        self.torque = np.zeros((3, int(n)))
        self._streams = NormalStreams(n, 3, block)

    def reset(self, index, seeds):
        """Restart paths index (integers, no repeats) from seeds: x_0 into torque."""
        index = np.atleast_1d(np.asarray(index, dtype=np.int64))
        self._streams.seed(index, seeds)
        self.torque[:, index] = np.array(self.sigma)[:, None] * self._streams.draw(index).T

    def advance(self, index):
        """Move paths index (integers, no repeats) one sample on."""
        normals = self._streams.draw(index).T
        rows = self._streams.select(index)
        self.torque[:, rows] = self._phi * self.torque[:, rows] + self._kick * normals


def describe_vector(vector):
    """Format 3 numbers as [x, y, z] with %g."""
    return '[' + ', '.join(f'{c:g}' for c in vector) + ']'


def _same_or_list(vector):
    return f'{vector[0]:g}' if len(set(vector)) == 1 else describe_vector(vector)


def _phase(p):
    # Multiples of pi/3 (the study's phases) read better as fractions of pi.
    thirds = p / (math.pi / 3.0)
    n = round(thirds)
    if abs(thirds - n) > 1e-12:
        return f'{p:g} rad'
    if n == 0:
        return '0'
    g = math.gcd(n, 3)
    num, den = n // g, 3 // g
    top = 'pi' if num == 1 else f'{num}pi'
    return top if den == 1 else f'{top}/{den}'


def from_dict(description, prefix='', kinds=None):
    """
    Validate a profile description and return a :class:`Profile`.

    description: a mapping with ``profile`` (a kind of :data:`KINDS`, or of
    kinds when given, e.g. :data:`TORQUE_KINDS`) and that kind's values; a
    missing value takes its default. prefix is put before each key in error
    messages (e.g. ``'torque_cmd.'`` in the scenario node). Raises
    :class:`~.params.ParameterError` for an unknown kind, an unknown key or a
    value that breaks its rule.
    """
    if not hasattr(description, 'get'):
        raise ParameterError(prefix.rstrip('.') or 'profile', description,
                             'must be a mapping with a "profile" key')
    kind = description.get('profile', None)
    known = tuple(KINDS) if kinds is None else tuple(kinds)
    if kind not in known:
        raise ParameterError(prefix + 'profile', kind,
                             f'unknown profile; known: {", ".join(known)}')
    keys = KINDS[kind]
    for name in description:
        if name != 'profile' and name not in keys:
            raise ParameterError(
                prefix + str(name), description[name],
                f"not a value of profile '{kind}'; it takes: "
                f"{', '.join(keys) or 'no values'}")
    values = {name: _check(prefix + name, key, description.get(name, key.default))
              for name, key in keys.items()}
    if kind == 'gust' and not values['end'] > values['start']:
        raise ParameterError(prefix + 'end', values['end'],
                             f'must be > start ({values["start"]!r} s)')
    if kind == 'attitude_steps':
        times = values['times']
        for name in ('roll', 'pitch', 'yaw'):
            if len(values[name]) != len(times):
                raise ParameterError(prefix + name, list(values[name]),
                                     f'must have one value per entry of times ({len(times)})')
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ParameterError(prefix + 'times', list(times), 'must strictly increase (s)')
    return Profile(kind, values)


def from_yaml(text, prefix=''):
    """Parse a YAML block (a mapping as in this module's docstring) into a :class:`Profile`."""
    import yaml
    try:
        description = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ParameterError(prefix.rstrip('.') or 'profile', text,
                             f'is not valid YAML: {str(error).splitlines()[0]}') from None
    return from_dict(description, prefix)


# Fault schedules -------------------------------------------------------------------------

# The simulator parameters a fault schedule sets, and their healthy values.
FAULTS = {'motor_efficiency': (1.0, 1.0, 1.0, 1.0), 'gyro_stuck_axes': '', 'imu_dropout': 0.0}
# The keys of each fault's schedule (lists of one entry per event).
FAULT_KEYS = {'motor_efficiency': ('times', 'motors', 'values'),
              'gyro_stuck_axes': ('times', 'values'), 'imu_dropout': ('times', 'values')}


class FaultSchedule:
    """
    Faults over time, a function of t alone: ``schedule(t)`` -> {parameter: value}.

    events: {fault: {key: list}} with the keys of :data:`FAULT_KEYS`, one entry per event
    and ``times`` (s, from the start, non-decreasing):

    * ``motor_efficiency``: at times[i] rotor motors[i] (1 to 4) gets efficiency values[i]
      (in [0, 1]); the others keep theirs (healthy, 1.0, before any event);
    * ``gyro_stuck_axes``: from times[i] the stuck axes are values[i] ('' none, 'y', ...);
    * ``imu_dropout``: from times[i] a dropout of values[i] s: the parameter is values[i]
      on [times[i], times[i] + values[i]) and 0.0 otherwise (a dropout must end before
      the next starts), so that each dropout is a change of the value that starts it.

    The mapping holds the faults the schedule names, with their healthy values before
    their first event. Build one with :meth:`from_dict`; it validates as the simulator's
    parameters do and raises :class:`~.params.ParameterError` naming the key.
    """

    def __init__(self, events):
        self.events = events

    @classmethod
    def from_dict(cls, description, prefix='faults.'):
        """Validate {fault: {key: list}} and return a :class:`FaultSchedule`."""
        from .params import validate
        if not hasattr(description, 'items'):
            raise ParameterError(prefix.rstrip('.'), description,
                                 f'must be a mapping of {", ".join(FAULTS)}')
        events = {}
        for fault, block in description.items():
            name = f'{prefix}{fault}'
            if fault not in FAULTS:
                raise ParameterError(name, block, f'unknown fault; known: {", ".join(FAULTS)}')
            keys = FAULT_KEYS[fault]
            if not hasattr(block, 'items') or set(block) != set(keys):
                raise ParameterError(name, block, f'must give {", ".join(keys)} (lists of one '
                                     'entry per event)')
            lists = {key: list(block[key]) if hasattr(block[key], '__len__')
                     and not isinstance(block[key], (str, bytes)) else block[key]
                     for key in keys}
            for key, value in lists.items():
                if not isinstance(value, list) or len(value) != len(lists['times']):
                    raise ParameterError(f'{name}.{key}', value, 'must be a list with one '
                                         'entry per entry of times')
            times = [_check(f'{name}.times', Key(0.0, 's', 'finite and >= 0', False), t)
                     for t in lists['times']]
            if any(b < a for a, b in zip(times, times[1:])):
                raise ParameterError(f'{name}.times', times, 'must not decrease (s)')
            entries = []
            for i, t in enumerate(times):
                value = lists['values'][i]
                if fault == 'motor_efficiency':
                    motor = lists['motors'][i]
                    if isinstance(motor, bool) or motor not in (1, 2, 3, 4):
                        raise ParameterError(f'{name}.motors', lists['motors'],
                                             'each must be a rotor number 1 to 4')
                    efficiency = [1.0] * 4
                    efficiency[motor - 1] = value
                    checked = validate({'actuation': 'motors', 'motor_efficiency': efficiency})
                    entries.append((t, motor - 1, checked.motor_efficiency[motor - 1]))
                    continue
                try:
                    checked = getattr(validate({fault: value}), fault)
                except ParameterError as error:
                    raise ParameterError(f'{name}.values', lists['values'], error.rule) from None
                if fault == 'imu_dropout' and entries and t < entries[-1][0] + entries[-1][1]:
                    raise ParameterError(f'{name}.times', times, 'each dropout must end before '
                                         'the next starts (times[i] >= times[i-1] + '
                                         'values[i-1])')
                entries.append((t, checked))
            events[fault] = tuple(entries)
        return cls(events)

    def __call__(self, t):
        """Return {parameter: value} of the faults at time t (s)."""
        state = {}
        for fault, entries in self.events.items():
            if fault == 'motor_efficiency':
                efficiency = list(FAULTS[fault])
                for start, motor, value in entries:
                    if t >= start:
                        efficiency[motor] = value
                state[fault] = tuple(efficiency)
            elif fault == 'imu_dropout':
                state[fault] = next((d for start, d in entries if start <= t < start + d), 0.0)
            else:
                state[fault] = next((v for start, v in reversed(entries) if t >= start),
                                    FAULTS[fault])
        return state

    def times(self):
        """Return when some fault changes: the sorted times in s."""
        found = set()
        for fault, entries in self.events.items():
            for entry in entries:
                found.add(entry[0])
                if fault == 'imu_dropout':
                    found.add(entry[0] + entry[1])
        return tuple(sorted(found))

    def as_dict(self):
        """Return the describing mapping, as :meth:`from_dict` takes it."""
        out = {}
        for fault, entries in self.events.items():
            if fault == 'motor_efficiency':
                out[fault] = {'times': [e[0] for e in entries],
                              'motors': [e[1] + 1 for e in entries],
                              'values': [e[2] for e in entries]}
            else:
                out[fault] = {'times': [e[0] for e in entries], 'values': [e[1] for e in entries]}
        return out

    def describe(self):
        """Return a one-line description of the events, with units."""
        parts = []
        for fault, entries in self.events.items():
            for entry in entries:
                if fault == 'motor_efficiency':
                    parts.append(f'at {entry[0]:g} s motor {entry[1] + 1} at '
                                 f'{100.0 * entry[2]:g} %')
                elif fault == 'imu_dropout':
                    parts.append(f'at {entry[0]:g} s no imu for {entry[1]:g} s')
                else:
                    parts.append(f'at {entry[0]:g} s gyro axes stuck: {entry[1] or "none"}')
        return '; '.join(parts) or 'no faults'
