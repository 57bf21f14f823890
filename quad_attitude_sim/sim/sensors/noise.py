"""
What the IMU's sensors share: one sample's noise, and a 3-vector's noise for one or N sensors.

See :mod:`.` for the noise model, its order and its streams.
"""

import math

import numpy as np

from ..streams import generator, NormalStreams

__all__ = ['ZERO', 'gyro_sample']

# Samples per block of normals drawn at once (6 normals each).
_BLOCK = 1024
ZERO = (0.0, 0.0, 0.0)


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
        self.per_row = False

    def set_rows(self, noise_density, bias_random_walk, initial_bias):
        """
        Give each sensor figures of its own: N and B (n,) and the initial bias (3, n).

        From then on the figures are rows, each sensor exactly the single model of its
        own figures (it draws only while active, by its own current bias); N and B act at
        the next sample, the initial bias at the next :meth:`reset`.
        """
        n = self.bias.shape[1]
        self.noise_density = np.array(noise_density, dtype=float).reshape(n)
        self.bias_random_walk = np.array(bias_random_walk, dtype=float).reshape(n)
        self.initial_bias = np.array(initial_bias, dtype=float).reshape(3, n)
        self.per_row = True

    def active_rows(self):
        """Return (n,) whether each sensor's reading can differ from its truth now."""
        if not self.per_row:
            return np.full(self.bias.shape[1], self.active)
        return ((self.noise_density > 0.0) | (self.bias_random_walk > 0.0)
                | (self.bias != 0.0).any(axis=0))

    @property
    def active(self):
        """Return True when a measurement can differ from the truth (as the single model)."""
        if self.per_row:
            return bool(self.active_rows().any())
        return (self.noise_density > 0.0 or self.bias_random_walk > 0.0
                or any(self.initial_bias))

    def variance(self, dt):
        """Return the white noise's variance N^2 / dt (unit^2; (n,) with rows) dt s apart."""
        return self.noise_density * self.noise_density / dt

    def reset(self, index, seeds):
        """Restart sensors index (integers, no repeats) from seeds and the initial bias."""
        index = np.atleast_1d(np.asarray(index, dtype=np.int64))
        self._streams.seed(index, seeds)
        if self.per_row:
            self.bias[:, index] = self.initial_bias[:, index]
        else:
            self.bias[:, index] = np.array(self.initial_bias)[:, None]

    def _add(self, truth, dt, index):
        """Return the readings (3, k) of truths (3, k) of sensors index, dt s on."""
        truth = np.asarray(truth, dtype=float)
        if self.per_row:
            return self._add_rows(truth, dt, np.atleast_1d(np.asarray(index, dtype=np.int64)))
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

    def _add_rows(self, truth, dt, index):
        """_add with figures per row: the active sensors of index draw, the others read truth."""
        on = self.active_rows()[index]
        measured = truth.copy()
        if not on.any():
            return measured
        rows = index[on]
        normals = self._streams.draw(rows).T
        root = math.sqrt(dt)
        walk = self.bias_random_walk[rows] * root
        bias = self.bias[:, rows]
        moved = walk > 0.0
        if moved.any():
            # As the single model: a bias moves only where its walk is on.
            bias = np.where(moved, bias + walk * normals[3:6], bias)
            self.bias[:, rows] = bias
        white = self.noise_density[rows] / root
        measured[:, on] = truth[:, on] + bias + white * normals[0:3]
        return measured


def _rows(values):
    return tuple(np.asarray(v, dtype=float) for v in values)
