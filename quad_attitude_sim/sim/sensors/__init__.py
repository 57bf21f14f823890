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

from . import accelerometer, gyro, magnetometer, mocap
from .accelerometer import (ACCELEROMETER, Accelerometer, AccelerometerBank, AccelerometerParams,
                            specific_force)
from .gyro import Gyro, GyroBank, GyroParams
from .magnetometer import (MAGNETIC_FIELD, magnetic_field, MAGNETOMETER, Magnetometer,
                           MagnetometerBank, MagnetometerParams)
from .noise import gyro_sample, ZERO

__all__ = ['ACCELEROMETER', 'Accelerometer', 'AccelerometerBank', 'AccelerometerParams', 'Gyro',
           'GyroBank', 'GyroParams', 'MAGNETIC_FIELD', 'MAGNETOMETER', 'Magnetometer',
           'MagnetometerBank', 'MagnetometerParams', 'ZERO', 'gyro_sample', 'magnetic_field',
           'SENSORS', 'specific_force']

# Every sensor, each a module (its plug-in), in the order of their parameters. A module has
# NAME (its section's name and its key in StepResult.readings), Params (its parameter
# section, a rules._Section), and either IMU True (the IMU's sensors, sampled together on
# published steps) or the form of a sensor of its own: model(params), a sensor of one body
# whose sample(time_ns, orientation, angular_velocity) returns the reading of the step,
# on(params), whether it is on, bank(n, params), N of them as rows (reset(index, seeds),
# sample(time_ns, orientation, angular_velocity, index)), for the envs' observation its
# OBSERVATION values a body, each within +-OBSERVATION_BOUND, as observation(bank)'s
# (OBSERVATION, n) rows, and for a node its topic (TOPIC, MESSAGE, FRAME, fill).
SENSORS = (gyro, accelerometer, magnetometer, mocap)
