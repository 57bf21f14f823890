"""The accelerometer: its parameters, one sensor and a bank of N (m/s^2), spawn key (1,)."""

from dataclasses import dataclass
import math

import numpy as np

from .noise import _Noise, _NoiseBank, _rows, ZERO
from ..rules import _non_negative, _scalar, _Section, _vector3, ParameterSpec
from ...physics import quaternion

__all__ = ['ACCELEROMETER', 'Accelerometer', 'AccelerometerBank', 'AccelerometerParams',
           'specific_force']

# The spawn key of the accelerometer's stream.
ACCELEROMETER = (1,)


@dataclass(frozen=True)
class AccelerometerParams(_Section):
    """The accelerometer of imu/data_raw (REP 145): gravity, the IMU's offset, its noise."""

    gravity: float
    imu_offset: tuple
    accelerometer_noise_density: float
    accelerometer_bias_random_walk: float
    accelerometer_bias: tuple

    SPECS = (
        ParameterSpec(
            'gravity', 9.80665,
            'Gravity g in m/s^2 acting on the pivot: the accelerometer of a body at rest reads '
            'R^T (0, 0, g), +g on z when level (REP 145). Finite and > 0.'),
        ParameterSpec(
            'imu_offset', [0.0, 0.0, 0.0],
            'Position r of the IMU relative to the fixed pivot in the body frame, in m; the '
            'accelerometer adds omega_dot x r + omega x (omega x r). Each finite.'),
        ParameterSpec(
            'accelerometer_noise_density', 0.0,
            'White noise density N_a of the accelerometer on imu/data_raw in m/s^2/sqrt(Hz): '
            'standard deviation N_a / sqrt(dt) per sample, dt the publish period. Finite and '
            '>= 0.'),
        ParameterSpec(
            'accelerometer_bias_random_walk', 0.0,
            'Accelerometer bias random walk B_a in m/s^3/sqrt(Hz): the bias moves by B_a sqrt(dt) '
            'times a standard normal per sample. Finite and >= 0.'),
        ParameterSpec(
            'accelerometer_bias', [0.0, 0.0, 0.0],
            'Accelerometer bias in m/s^2 at start and after reset. Each finite.'),
    )
    CHECKS = {
        'gravity': lambda v: _scalar('gravity', v, 'finite and > 0',
                                     lambda x: math.isfinite(x) and x > 0, 'm/s^2'),
        'imu_offset': lambda v: _vector3('imu_offset', v, 'finite', math.isfinite, 'm'),
        'accelerometer_noise_density': _non_negative('accelerometer_noise_density',
                                                     'm/s^2/sqrt(Hz)'),
        'accelerometer_bias_random_walk': _non_negative('accelerometer_bias_random_walk',
                                                        'm/s^3/sqrt(Hz)'),
        'accelerometer_bias': lambda v: _vector3('accelerometer_bias', v, 'finite', math.isfinite,
                                                 'm/s^2'),
    }

    @property
    def active(self):
        """Return True when the accelerometer's reading differs from its truth."""
        return (self.accelerometer_noise_density > 0.0
                or self.accelerometer_bias_random_walk > 0.0 or any(self.accelerometer_bias))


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

    def set_rows(self, noise_density, bias_random_walk, initial_bias, offset=None,
                 gravity=None):
        """Give each accelerometer its own figures; offset (3, n) m and gravity (n,) m/s^2 too."""
        super().set_rows(noise_density, bias_random_walk, initial_bias)
        n = self.bias.shape[1]
        self.offset = (np.broadcast_to(np.array(self.offset, dtype=float).reshape(3, -1), (3, n))
                       if offset is None else np.array(offset, dtype=float).reshape(3, n))
        self.gravity = np.array(self.gravity if gravity is None else gravity,
                                dtype=float) * np.ones(n)

    def truth(self, q, omega, omega_dot, index=None):
        """
        Return the true specific forces (3, k) m/s^2 of rows q (4, k), omega, omega_dot (3, k).

        At the pivot (offset zero) omega and omega_dot are not read (None will do).
        index: the accelerometers of the rows (all by default), with figures per row.
        """
        if self.per_row:
            return self._truth_rows(q, omega, omega_dot, index)
        offset = self.offset if self.offset != ZERO else None
        if offset is not None:
            omega, omega_dot = _rows(omega), _rows(omega_dot)
        return np.array(specific_force(_rows(q), omega, omega_dot, offset, self.gravity))

    def _truth_rows(self, q, omega, omega_dot, index):
        index = slice(None) if index is None else index
        gravity, offset = self.gravity[index], self.offset[:, index]
        plain = np.array(specific_force(_rows(q), None, None, None, gravity))
        at_pivot = ~offset.any(axis=0)
        if at_pivot.all():
            return plain
        # As the single model: the offset's terms only where the IMU is off the pivot.
        full = np.array(specific_force(_rows(q), _rows(omega), _rows(omega_dot), offset,
                                       gravity))
        return np.where(at_pivot, plain, full)

    def measure(self, q, omega, omega_dot, dt, index):
        """Return the readings (3, k) m/s^2 of accelerometers index at rows q, omega, omega_dot."""
        return self._add(self.truth(q, omega, omega_dot, index if self.per_row else None),
                         dt, index)


# The plug-in (:data:`..sensors.SENSORS`): one of the IMU's sensors, sampled with the others
# on published steps and published on imu, imu/data_raw and imu/mag.
NAME = 'accelerometer'
Params = AccelerometerParams
IMU = True


def model(params):
    """Return the accelerometer of one body for params (a SimParams), seeded with noise_seed."""
    return Accelerometer(params.accelerometer_noise_density,
                         params.accelerometer_bias_random_walk, params.accelerometer_bias,
                         params.noise_seed, params.imu_offset, params.gravity)


def bank(n, params):
    """Return the accelerometers of n bodies for params (seed each with reset)."""
    return AccelerometerBank(n, params.accelerometer_noise_density,
                             params.accelerometer_bias_random_walk, params.accelerometer_bias,
                             params.imu_offset, params.gravity)
