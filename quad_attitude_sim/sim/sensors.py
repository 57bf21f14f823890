"""
The IMU's models: the gyro, the accelerometer and the magnetometer, free of ROS.

Units: rates in rad/s, specific force in m/s^2, the magnetic field in T, sample
intervals dt in s. Vectors are 3 floats in the body frame (x forward, y left, z up);
q is the attitude [x, y, z, w], body to world (ENU), so R(q)^T maps world to body.

The truths (plain functions of one body's state, floats or numpy arrays alike):

* the gyro: the body rate omega;
* the accelerometer (:func:`specific_force`): the body turns about a fixed pivot, so
  the specific force at an IMU at offset r from the pivot is
  ``f = R^T (0, 0, g) + omega_dot x r + omega x (omega x r)``, +g on z when level;
* the magnetometer (:func:`magnetic_field`): ``m = R^T m_world``, m_world in ENU.

Noise, per axis, for each sample of interval dt (the time since the previous sample),
in this order::

    bias     = bias + B sqrt(dt) n_b           # the random walk moves first
    measured = (truth + bias) + (N / sqrt(dt)) n_w

with n_b, n_w independent standard normals. This is the discretisation of the
Gazebo IMU plugins (RotorS, PX4 SITL: sigma_d = N / sqrt(dt), and a bias of infinite
correlation time, whose step is B sqrt(dt)), bias first as there. The white noise's
variance N^2 / dt is what the messages' covariances carry (REP 145). The
magnetometer's bias is a constant hard-iron offset (B = 0).

Each sensor draws from one numpy Generator of its own (:func:`.streams.generator`):
the gyro from ``default_rng(seed)``, the accelerometer from ``SeedSequence(seed,
spawn_key=(1,))``, the magnetometer from ``(2,)``, so no stream overlaps another
sensor's or another seed's. Six normals per sample (n_w x, y, z, then n_b x, y, z),
drawn in blocks so that a sample costs no numpy call; the stream is the same
whichever of N and B are on, so turning one on never changes the other's draws.
``reset`` re-seeds the stream and restores the initial bias, so a seeded run
repeats bit for bit. A sensor whose N, B and bias are zero draws nothing and reads
its truth.

The banks (:class:`GyroBank`, :class:`AccelerometerBank`, :class:`MagnetometerBank`)
are N such sensors as rows, one numpy pass per sample for all of them (the Gymnasium
vector env, a fleet); sensor i is bit for bit the single sensor seeded with seed i
(the same stream, the same operations: the truths are the same functions on rows).
"""

import math

import numpy as np

from .streams import generator, NormalStreams
from ..physics import quaternion

__all__ = ['ACCELEROMETER', 'Accelerometer', 'AccelerometerBank', 'Gyro', 'GyroBank',
           'MAGNETOMETER', 'Magnetometer', 'MagnetometerBank', 'gyro_sample', 'magnetic_field',
           'specific_force']

# Samples per block of normals drawn at once (6 normals each).
_BLOCK = 1024
ZERO = (0.0, 0.0, 0.0)
# The spawn keys of the sensors' streams (the gyro's is the seed's own stream).
ACCELEROMETER = (1,)
MAGNETOMETER = (2,)


def gyro_sample(omega, bias, normals, dt, noise_density, bias_random_walk):
    """
    Return (measured, bias): one sample of an active gyro, dt s after its last (rad/s).

    omega: the true rate, bias: the bias before the sample (3 floats each, rad/s);
    normals: 6 standard normals (n_w x, y, z, then n_b x, y, z); noise_density N
    (rad/s/sqrt(Hz)), bias_random_walk B (rad/s^2/sqrt(Hz)). The bias walks first, then
    white noise is added (the module docstring's order). Plain floats, so the campaign
    kernel compiles it as it is. The accelerometer and magnetometer draw through it too,
    in their own units (omega their true reading, N and B theirs).
    """
    wx, wy, wz = normals[0], normals[1], normals[2]
    bx, by, bz = normals[3], normals[4], normals[5]
    root = math.sqrt(dt)
    walk = bias_random_walk * root
    b = bias
    if walk > 0.0:
        b = (b[0] + walk * bx, b[1] + walk * by, b[2] + walk * bz)
    white = noise_density / root
    return (omega[0] + b[0] + white * wx,
            omega[1] + b[1] + white * wy,
            omega[2] + b[2] + white * wz), b


def specific_force(q, omega, omega_dot, offset, gravity):
    """
    Return the specific force (m/s^2, body frame) at an IMU on a body about a fixed pivot.

    q: attitude [x, y, z, w] body to world; omega (rad/s), omega_dot (rad/s^2): the body's
    rate and angular acceleration; offset: the IMU's position r (m, body frame) from the
    pivot, or None at the pivot; gravity: g in m/s^2. f = R^T (0, 0, g) + omega_dot x r +
    omega x (omega x r). Each value a float, or a numpy array (one body per element).
    """
    fx, fy, fz = quaternion.rotate_inverse(q, (0.0, 0.0, gravity))
    if offset is None:
        return (fx, fy, fz)
    rx, ry, rz = offset
    wx, wy, wz = omega
    ax, ay, az = omega_dot
    cx, cy, cz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
    return (fx + (ay * rz - az * ry) + (wy * cz - wz * cy),
            fy + (az * rx - ax * rz) + (wz * cx - wx * cz),
            fz + (ax * ry - ay * rx) + (wx * cy - wy * cx))


def magnetic_field(q, field):
    """Return R(q)^T field: the world field (T, ENU) in the body frame (floats or arrays)."""
    return quaternion.rotate_inverse(q, field)


class _Noise:
    """White noise and a bias random walk on a 3-vector, one sample per call."""

    key = ()

    def __init__(self, noise_density=0.0, bias_random_walk=0.0, initial_bias=ZERO, seed=0):
        self.noise_density = float(noise_density)
        self.bias_random_walk = float(bias_random_walk)
        self.initial_bias = tuple(float(b) for b in initial_bias)
        self.seed = int(seed)
        self.reset()

    def reset(self):
        """Restart the random stream from the seed and the bias from its initial value."""
        self._rng = generator(self.seed, self.key)
        self._normals = iter(())
        self.bias = self.initial_bias
        self.samples = 0

    @property
    def active(self):
        """Return True when a measurement can differ from the truth."""
        return (self.noise_density > 0.0 or self.bias_random_walk > 0.0
                or self.bias != ZERO)

    def variance(self, dt):
        """Return the white noise's variance N^2 / dt (unit^2) for samples dt s apart."""
        return self.noise_density * self.noise_density / dt

    def _draw(self):
        # Six standard normals, taken from a block drawn in one numpy call.
        row = next(self._normals, None)
        if row is None:
            self._normals = iter(self._rng.standard_normal((_BLOCK, 6)).tolist())
            row = next(self._normals)
        return row

    def _add(self, truth, dt):
        """Return truth with the bias (walked first) and white noise of a sample dt s on."""
        if not self.active:
            return tuple(truth)
        normals = self._draw()
        self.samples += 1
        measured, self.bias = gyro_sample(truth, self.bias, normals, dt, self.noise_density,
                                          self.bias_random_walk)
        return measured


class Gyro(_Noise):
    """A rate gyro: truth + bias (a random walk) + white noise, one sample per call."""

    def measure(self, omega, dt):
        """
        Return the measured rate (rad/s, 3 floats) of true rate omega, dt s after the last.

        The bias walks first, then white noise is added (see the module docstring).
        With N = B = 0 and a zero bias no normals are drawn and omega comes back as is.
        """
        return self._add(omega, dt)


class Accelerometer(_Noise):
    """
    An accelerometer on a body about a fixed pivot: specific force + bias + white noise.

    noise_density N in m/s^2/sqrt(Hz), bias_random_walk B in m/s^3/sqrt(Hz), initial_bias
    in m/s^2; offset: the IMU's position (m, body frame) from the pivot; gravity in m/s^2.
    """

    key = ACCELEROMETER

    def __init__(self, noise_density=0.0, bias_random_walk=0.0, initial_bias=ZERO, seed=0,
                 offset=ZERO, gravity=9.80665):
        self.offset = tuple(float(v) for v in offset)
        self.gravity = float(gravity)
        super().__init__(noise_density, bias_random_walk, initial_bias, seed)

    def truth(self, q, omega, omega_dot):
        """Return the true specific force (m/s^2) of attitude q, rate and angular acceleration."""
        return specific_force(q, omega, omega_dot,
                              self.offset if self.offset != ZERO else None, self.gravity)

    def measure(self, q, omega, omega_dot, dt):
        """Return the reading (m/s^2, 3 floats) of the state q, omega, omega_dot, dt s on."""
        return self._add(self.truth(q, omega, omega_dot), dt)


class Magnetometer(_Noise):
    """
    A magnetometer: R^T m_world + a hard-iron bias + white noise (N in T/sqrt(Hz)).

    field: m_world in T, world frame (ENU); initial_bias: the hard-iron bias in T.
    """

    key = MAGNETOMETER

    def __init__(self, noise_density=0.0, initial_bias=ZERO, seed=0, field=ZERO):
        self.field = tuple(float(v) for v in field)
        super().__init__(noise_density, 0.0, initial_bias, seed)

    def truth(self, q):
        """Return the true field (T, body frame) at attitude q."""
        return magnetic_field(q, self.field)

    def measure(self, q, dt):
        """Return the reading (T, 3 floats) at attitude q, dt s after the last."""
        return self._add(self.truth(q), dt)


class _NoiseBank:
    """N noise models of one kind as rows, each exactly the single one with its own seed."""

    key = ()

    def __init__(self, n, noise_density=0.0, bias_random_walk=0.0, initial_bias=ZERO,
                 block=None):
        self.noise_density = float(noise_density)
        self.bias_random_walk = float(bias_random_walk)
        self.initial_bias = tuple(float(b) for b in initial_bias)
        self.bias = np.array(np.broadcast_to(np.array(self.initial_bias)[:, None], (3, int(n))))
        self._streams = NormalStreams(n, 6, block, self.key)

    @property
    def active(self):
        """Return True when a measurement can differ from the truth (as the single model)."""
        return (self.noise_density > 0.0 or self.bias_random_walk > 0.0
                or any(self.initial_bias))

    def variance(self, dt):
        """Return the white noise's variance N^2 / dt (unit^2) for samples dt s apart."""
        return self.noise_density * self.noise_density / dt

    def reset(self, index, seeds):
        """Restart sensors index (integers, no repeats) from seeds and the initial bias."""
        index = np.atleast_1d(np.asarray(index, dtype=np.int64))
        self._streams.seed(index, seeds)
        self.bias[:, index] = np.array(self.initial_bias)[:, None]

    def _add(self, truth, dt, index):
        """Return the readings (3, k) of truths (3, k) of sensors index, dt s on."""
        truth = np.asarray(truth, dtype=float)
        if not self.active:
            return truth.copy()
        normals = self._streams.draw(index).T
        root = math.sqrt(dt)
        walk = self.bias_random_walk * root
        rows = self._streams.select(index)
        bias = self.bias[:, rows]
        if walk > 0.0:
            bias = bias + walk * normals[3:6]
            self.bias[:, rows] = bias
        white = self.noise_density / root
        return truth + bias + white * normals[0:3]


class GyroBank(_NoiseBank):
    """
    N rate gyros, each exactly a :class:`Gyro` with its own seed, sampled as rows.

    noise_density N (rad/s/sqrt(Hz)), bias_random_walk B (rad/s^2/sqrt(Hz)) and
    initial_bias (3 values, rad/s) are shared; each gyro has its own stream
    (:meth:`reset` seeds it) and bias, ``bias`` (3, N) rad/s.
    """

    def measure(self, omega, dt, index):
        """
        Return the readings (3, k) rad/s of true rates omega (3, k) of gyros index, dt s on.

        :meth:`Gyro.measure` for each: the bias walks first, then white noise is
        added, with the same operations; omega itself (a copy) when not active.
        """
        return self._add(omega, dt, index)


def _rows(values):
    return tuple(np.asarray(v, dtype=float) for v in values)


class AccelerometerBank(_NoiseBank):
    """
    N accelerometers, each exactly an :class:`Accelerometer` with its own seed, as rows.

    The noise, the offset (m) and gravity (m/s^2) are shared; ``bias`` (3, N) m/s^2.
    """

    key = ACCELEROMETER

    def __init__(self, n, noise_density=0.0, bias_random_walk=0.0, initial_bias=ZERO,
                 offset=ZERO, gravity=9.80665, block=None):
        self.offset = tuple(float(v) for v in offset)
        self.gravity = float(gravity)
        super().__init__(n, noise_density, bias_random_walk, initial_bias, block)

    def truth(self, q, omega, omega_dot):
        """
        Return the true specific forces (3, k) m/s^2 of rows q (4, k), omega, omega_dot (3, k).

        At the pivot (offset zero) omega and omega_dot are not read (None will do).
        """
        offset = self.offset if self.offset != ZERO else None
        if offset is not None:
            omega, omega_dot = _rows(omega), _rows(omega_dot)
        return np.array(specific_force(_rows(q), omega, omega_dot, offset, self.gravity))

    def measure(self, q, omega, omega_dot, dt, index):
        """Return the readings (3, k) m/s^2 of accelerometers index at rows q, omega, omega_dot."""
        return self._add(self.truth(q, omega, omega_dot), dt, index)


class MagnetometerBank(_NoiseBank):
    """N magnetometers, each exactly a :class:`Magnetometer` with its own seed, as rows."""

    key = MAGNETOMETER

    def __init__(self, n, noise_density=0.0, initial_bias=ZERO, field=ZERO, block=None):
        self.field = tuple(float(v) for v in field)
        super().__init__(n, noise_density, 0.0, initial_bias, block)

    def truth(self, q):
        """Return the true fields (3, k) T of attitudes q (4, k)."""
        return np.array(magnetic_field(_rows(q), self.field))

    def measure(self, q, dt, index):
        """Return the readings (3, k) T of magnetometers index at attitudes q (4, k), dt s on."""
        return self._add(self.truth(q), dt, index)
