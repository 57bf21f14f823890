"""The magnetometer: its parameters, one sensor and a bank of N (T), spawn key (2,)."""

from dataclasses import dataclass
import math

import numpy as np

from .noise import _Noise, _NoiseBank, _rows, ZERO
from ..rules import _non_negative, _Section, _vector3, ParameterSpec
from ...physics import quaternion

__all__ = ['MAGNETIC_FIELD', 'MAGNETOMETER', 'Magnetometer', 'MagnetometerBank',
           'MagnetometerParams', 'magnetic_field']

# The default Earth field in the world frame (ENU), T: the World Magnetic Model WMM2025 at
# PX4 SITL's default home, Zurich (47.397742 N, 8.545594 E, 488 m), epoch 2025.0: X 21519.9,
# Y 1286.8, Z 43242.4 nT (north, east, down), so ENU = 1e-9 (Y, X, -Z); declination
# 3.422 deg east, inclination 63.50 deg, 48318 nT in all.
MAGNETIC_FIELD = (1.2868e-06, 2.15199e-05, -4.32424e-05)

# The spawn key of the magnetometer's stream.
MAGNETOMETER = (2,)


@dataclass(frozen=True)
class MagnetometerParams(_Section):
    """The magnetometer of imu/mag (REP 145): the world field, white noise, hard iron."""

    magnetic_field: tuple
    magnetometer_noise_density: float
    magnetometer_bias: tuple

    SPECS = (
        ParameterSpec(
            'magnetic_field', list(MAGNETIC_FIELD),
            'Earth magnetic field m_world in the world frame (ENU) in T; the magnetometer reads '
            'R^T m_world. Default: WMM2025 at Zurich, 47.3977 N 8.5456 E, 488 m, epoch 2025.0 '
            '(X 21519.9, Y 1286.8, Z 43242.4 nT north, east, down). Each finite.'),
        ParameterSpec(
            'magnetometer_noise_density', 0.0,
            'White noise density of the magnetometer on imu/mag in T/sqrt(Hz): standard '
            'deviation density / sqrt(dt) per sample. Finite and >= 0.'),
        ParameterSpec(
            'magnetometer_bias', [0.0, 0.0, 0.0],
            'Hard-iron bias of the magnetometer in T, added to every reading. Each finite.'),
    )
    CHECKS = {
        'magnetic_field': lambda v: _vector3('magnetic_field', v, 'finite', math.isfinite,
                                             'T, world frame ENU'),
        'magnetometer_noise_density': _non_negative('magnetometer_noise_density', 'T/sqrt(Hz)'),
        'magnetometer_bias': lambda v: _vector3('magnetometer_bias', v, 'finite', math.isfinite,
                                                'T'),
    }

    @property
    def active(self):
        """Return True when the magnetometer's reading differs from its truth."""
        return self.magnetometer_noise_density > 0.0 or any(self.magnetometer_bias)


def magnetic_field(q, field):
    """Return R(q)^T field: the world field (T, ENU) in the body frame (floats or arrays)."""
    return quaternion.rotate_inverse(q, field)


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


class MagnetometerBank(_NoiseBank):
    """N magnetometers, each exactly a :class:`Magnetometer` with its own seed, as rows."""

    key = MAGNETOMETER

    def __init__(self, n, noise_density=0.0, initial_bias=ZERO, field=ZERO, block=None):
        self.field = tuple(float(v) for v in field)
        super().__init__(n, noise_density, 0.0, initial_bias, block)

    def set_rows(self, noise_density, initial_bias, field):
        """Give each magnetometer its own N (n,), hard-iron bias (3, n) and field (3, n) T."""
        n = self.bias.shape[1]
        super().set_rows(noise_density, np.zeros(n), initial_bias)
        self.field = np.array(field, dtype=float).reshape(3, n)

    def truth(self, q, index=None):
        """Return the true fields (3, k) T of attitudes q (4, k) (of magnetometers index)."""
        if self.per_row:
            field = self.field[:, slice(None) if index is None else index]
            return np.array(magnetic_field(_rows(q), tuple(field)))
        return np.array(magnetic_field(_rows(q), self.field))

    def measure(self, q, dt, index):
        """Return the readings (3, k) T of magnetometers index at attitudes q (4, k), dt s on."""
        return self._add(self.truth(q, index if self.per_row else None), dt, index)


# The plug-in (:data:`..sensors.SENSORS`): one of the IMU's sensors, sampled with the others
# on published steps and published on imu, imu/data_raw and imu/mag.
NAME = 'magnetometer'
Params = MagnetometerParams
IMU = True


def model(params):
    """Return the magnetometer of one body for params (a SimParams), seeded with noise_seed."""
    return Magnetometer(params.magnetometer_noise_density, params.magnetometer_bias,
                        params.noise_seed, params.magnetic_field)


def bank(n, params):
    """Return the magnetometers of n bodies for params (seed each with reset)."""
    return MagnetometerBank(n, params.magnetometer_noise_density, params.magnetometer_bias,
                            params.magnetic_field)
