"""
The gyro model behind ``imu.angular_velocity``: white noise and a bias random walk.

Free of ROS. Units: rates in rad/s, the white-noise density N in rad/s/sqrt(Hz),
the bias random walk B in rad/s^2/sqrt(Hz) (the same as rad/s/sqrt(s)), sample
intervals dt in s.

Each sample of interval dt (the time since the previous sample), per axis, in
this order::

    bias     = bias + B sqrt(dt) n_b           # the random walk moves first
    measured = (omega + bias) + (N / sqrt(dt)) n_w

with n_b, n_w independent standard normals. This is the discretisation of the
Gazebo IMU plugins (RotorS, PX4 SITL: sigma_g_d = N / sqrt(dt), and a bias of
infinite correlation time, whose step is B sqrt(dt)), bias first as there. The
white noise's variance N^2 / dt is what ``angular_velocity_covariance``
carries (REP 145).

The normals come from one numpy Generator seeded with ``seed``, six per sample
(n_w x, y, z, then n_b x, y, z), drawn in blocks so that a sample costs no numpy
call; the stream is the same whichever of N and B are on, so turning one on
never changes the other's draws. :meth:`Gyro.reset` re-seeds the stream and
restores the initial bias, so a seeded run repeats bit for bit.

:class:`GyroBank` is N such gyros as rows, one numpy pass per sample for all of them
(the Gymnasium vector env, a fleet); gyro i is bit for bit a :class:`Gyro` seeded with
seed i (the same stream, the same operations).
"""

import math

import numpy as np

from .streams import NormalStreams

__all__ = ['Gyro', 'GyroBank', 'gyro_sample']

# Samples per block of normals drawn at once (6 normals each).
_BLOCK = 1024


def gyro_sample(omega, bias, normals, dt, noise_density, bias_random_walk):
    """
    Return (measured, bias): one sample of an active gyro, dt s after its last (rad/s).

    omega: the true rate, bias: the bias before the sample (3 floats each, rad/s);
    normals: 6 standard normals (n_w x, y, z, then n_b x, y, z); noise_density N
    (rad/s/sqrt(Hz)), bias_random_walk B (rad/s^2/sqrt(Hz)). The bias walks first, then
    white noise is added (the module docstring's order). Plain floats, so the campaign
    kernel compiles it as it is.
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


class Gyro:
    """A rate gyro: truth + bias (a random walk) + white noise, one sample per call."""

    def __init__(self, noise_density=0.0, bias_random_walk=0.0, initial_bias=(0.0, 0.0, 0.0),
                 seed=0):
        self.noise_density = float(noise_density)
        self.bias_random_walk = float(bias_random_walk)
        self.initial_bias = tuple(float(b) for b in initial_bias)
        self.seed = int(seed)
        self.reset()

    def reset(self):
        """Restart the random stream from the seed and the bias from its initial value."""
        self._rng = np.random.default_rng(self.seed)
        self._normals = iter(())
        self.bias = self.initial_bias
        self.samples = 0

    @property
    def active(self):
        """Return True when a measurement can differ from the truth."""
        return (self.noise_density > 0.0 or self.bias_random_walk > 0.0
                or self.bias != (0.0, 0.0, 0.0))

    def variance(self, dt):
        """Return the white noise's variance N^2 / dt in (rad/s)^2 for samples dt s apart."""
        return self.noise_density * self.noise_density / dt

    def _draw(self):
        # Six standard normals, taken from a block drawn in one numpy call.
        row = next(self._normals, None)
        if row is None:
            self._normals = iter(self._rng.standard_normal((_BLOCK, 6)).tolist())
            row = next(self._normals)
        return row

    def measure(self, omega, dt):
        """
        Return the measured rate (rad/s, 3 floats) of true rate omega, dt s after the last.

        The bias walks first, then white noise is added (see the module docstring).
        With N = B = 0 and a zero bias no normals are drawn and omega comes back as is.
        """
        if not self.active:
            return tuple(omega)
        normals = self._draw()
        self.samples += 1
        measured, self.bias = gyro_sample(omega, self.bias, normals, dt, self.noise_density,
                                          self.bias_random_walk)
        return measured


class GyroBank:
    """
    N rate gyros, each exactly a :class:`Gyro` with its own seed, sampled as rows.

    noise_density N (rad/s/sqrt(Hz)), bias_random_walk B (rad/s^2/sqrt(Hz)) and
    initial_bias (3 values, rad/s) are shared; each gyro has its own stream
    (:meth:`reset` seeds it) and bias, ``bias`` (3, N) rad/s.
    """

    def __init__(self, n, noise_density=0.0, bias_random_walk=0.0,
                 initial_bias=(0.0, 0.0, 0.0), block=None):
        self.noise_density = float(noise_density)
        self.bias_random_walk = float(bias_random_walk)
        self.initial_bias = tuple(float(b) for b in initial_bias)
        self.bias = np.array(np.broadcast_to(np.array(self.initial_bias)[:, None], (3, int(n))))
        self._streams = NormalStreams(n, 6, block)

    @property
    def active(self):
        """Return True when a measurement can differ from the truth (as :class:`Gyro`)."""
        return (self.noise_density > 0.0 or self.bias_random_walk > 0.0
                or any(self.initial_bias))

    def reset(self, index, seeds):
        """Restart gyros index (integers, no repeats) from seeds and the initial bias."""
        index = np.atleast_1d(np.asarray(index, dtype=np.int64))
        self._streams.seed(index, seeds)
        self.bias[:, index] = np.array(self.initial_bias)[:, None]

    def measure(self, omega, dt, index):
        """
        Return the readings (3, k) rad/s of true rates omega (3, k) of gyros index, dt s on.

        :meth:`Gyro.measure` for each: the bias walks first, then white noise is
        added, with the same operations; omega itself (a copy) when not active.
        """
        omega = np.asarray(omega, dtype=float)
        if not self.active:
            return omega.copy()
        normals = self._streams.draw(index).T
        root = math.sqrt(dt)
        walk = self.bias_random_walk * root
        rows = self._streams.select(index)
        bias = self.bias[:, rows]
        if walk > 0.0:
            bias = bias + walk * normals[3:6]
            self.bias[:, rows] = bias
        white = self.noise_density / root
        return omega + bias + white * normals[0:3]
