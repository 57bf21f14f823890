"""
The attitude estimator of N vehicles in the compiled closed loop: its sensors and its filter.

Free of ROS. Per vehicle, what :func:`.closed_loop.run_closed_loop` does with
``estimator=`` (an :class:`.estimator.AttitudeEstimator` fed what attitude_sim publishes on
imu/data_raw and imu/mag), with the same functions compiled (numba):

* :func:`read_chunk`, after each plant step: the accelerometer's and the magnetometer's
  readings, as :class:`..sim.simulator.Simulator` takes them. On published steps (every
  publish_decimation-th) each samples its truth (:func:`..sim.sensors.specific_force` at
  the pivot, :func:`..sim.sensors.magnetic_field`) with its noise and bias
  (:func:`..sim.sensors.gyro_sample`, the magnetometer's bias constant); a sensor whose
  noise and bias are zero reads its truth. Before the first published step each reads
  the truth of the current state (the simulator's current result); between published
  steps it holds its latest sample.
* :func:`filter_chunk`, at each sample before the controller: the filter's update
  (:func:`.estimator.filter_step`) on the gyro's reading (the truth while it is off) and
  those readings, dt = step_size. The first sample only sets the rates (gyro - bias), as
  the estimator's first update does, and so does every sample when step_size exceeds the
  estimator's max_update_interval (a restarted time base). With use_mag, a field whose
  horizontal part (in the estimate's world frame) is zero is not fused. The controller
  reads ``attitude`` (the estimate in the world frame ENU) and ``rates`` (rad/s, the
  gyro corrected by the bias estimate). With imu dropouts (the rotors' faults)
  :func:`filter_held_chunk` takes its place: a vehicle whose imu was dropped is not
  updated, and dt runs from its own last update, as the estimator's update has it.

For a controller outside the kernel (``controller.kind: python`` or ``policy``),
:func:`filter_rows` runs the filter over every vehicle before it, and the plant's sample
(:func:`.stepped.sample_rows`) reads the sensors as the kernel does.

The estimate's first value (the estimator's first sample, from the readings at t = 0, or
its initial_orientation) is set by the caller (:func:`first_estimate`), interpreted.

Rows: (3, N) and (4, N) as in :mod:`.batch`; ``normals`` (6 S, N) for S published
samples down a column, each sensor's stream as the single sensor draws it.
"""

from typing import NamedTuple

import numba
import numpy as np

from . import estimator
from ..physics import compiled, quaternion
from ..physics.compiled import row3, row4
from ..sim import sensors

__all__ = ['Estimation', 'example', 'filter_chunk', 'filter_held_chunk', 'filter_held_rows',
           'filter_rows', 'first_estimate', 'read_chunk']

IDENTITY = (0.0, 0.0, 0.0, 1.0)


class Estimation(NamedTuple):
    """The estimator's rows of N vehicles: its state, its parameters, its sensors."""

    q: np.ndarray              # (4, N) the estimate, ENU, advanced in place
    bias: np.ndarray           # (3, N) rad/s, the gyro bias estimate, advanced in place
    attitude: np.ndarray       # (4, N) written: the estimate in the world frame (ENU)
    rates: np.ndarray          # (3, N) rad/s written: the gyro's reading - bias
    gains: np.ndarray          # (2, N) k_P (1/s), k_I (1/s^2)
    heading: np.ndarray        # (N,) rad from east: pi/2 - the estimator's declination
    propagate: np.ndarray      # (N,) bool: step_size within max_update_interval
    use_mag: np.ndarray        # (N,) bool: fuse the magnetometer
    force: np.ndarray          # (3, N) m/s^2, the accelerometer's reading, written
    accel_bias: np.ndarray     # (3, N) m/s^2, its bias, advanced in place
    accel: np.ndarray          # (2, N) its noise density and bias random walk
    accel_active: np.ndarray   # (N,) bool: its noise or bias is on
    accel_normals: np.ndarray  # (6 S, N) its streams (0 rows when none is active)
    field_body: np.ndarray     # (3, N) T, the magnetometer's reading, written
    mag_bias: np.ndarray       # (3, N) T, its hard-iron bias
    mag_noise: np.ndarray      # (N,) T/sqrt(Hz), its noise density
    mag_active: np.ndarray     # (N,) bool: its noise or bias is on
    mag_normals: np.ndarray    # (6 S, N) its streams (0 rows when none is active)
    field: np.ndarray          # (3, N) T, the world field (ENU)
    gravity: np.ndarray        # (N,) m/s^2
    interval_ns: np.ndarray    # (N,) int64, max_update_interval in ns
    last_ns: np.ndarray        # (N,) int64 ns, the last update (-1: none), with dropouts


def _read_one(e, omega, q, i, sample, offset, dt):
    """Write vehicle i's accelerometer and magnetometer readings: a sample, or the truth."""
    q_i = row4(q, i)
    force = sensors.specific_force(q_i, row3(omega, i), row3(omega, i), None, e.gravity[i])
    field = sensors.magnetic_field(q_i, row3(e.field, i))
    if sample and e.accel_active[i]:
        force, new_bias = sensors.gyro_sample(
            force, row3(e.accel_bias, i),
            (e.accel_normals[offset, i], e.accel_normals[offset + 1, i],
             e.accel_normals[offset + 2, i], e.accel_normals[offset + 3, i],
             e.accel_normals[offset + 4, i], e.accel_normals[offset + 5, i]),
            dt, e.accel[0, i], e.accel[1, i])
        e.accel_bias[0, i], e.accel_bias[1, i], e.accel_bias[2, i] = new_bias
    if sample and e.mag_active[i]:
        field, _ = sensors.gyro_sample(
            field, row3(e.mag_bias, i),
            (e.mag_normals[offset, i], e.mag_normals[offset + 1, i],
             e.mag_normals[offset + 2, i], e.mag_normals[offset + 3, i],
             e.mag_normals[offset + 4, i], e.mag_normals[offset + 5, i]),
            dt, e.mag_noise[i], 0.0)
    e.force[0, i], e.force[1, i], e.force[2, i] = force
    e.field_body[0, i], e.field_body[1, i], e.field_body[2, i] = field


def read_chunk(e, state, sample):
    """
    After a step: the accelerometer's and magnetometer's readings of a sample's vehicles.

    e: an :class:`Estimation`; state: the plant's state after the step (omega, q; held
    when diverged); sample: a :class:`.batch.Sample`, whose vehicles first..last read.
    On a published step (sample.sampling) the readings are samples, from row offset of
    the normals, sample_dt s after the last; before the first one (offset 0) the truth.
    """
    sampling, offset = sample.sampling, sample.offset
    if not (sampling or not offset > 0):
        return
    omega, q, dt = state.omega, state.q, sample.sample_dt
    for k in range(sample.first, sample.last):
        _read_one(e, omega, q, numba.uint64(k), sampling, offset, dt)


def _update_one(e, rate, i, fresh, dt):
    """Fuse vehicle i's readings into its estimate (AttitudeEstimator.update's update)."""
    gyro = row3(rate, i)
    b = row3(e.bias, i)
    if fresh or not e.propagate[i]:
        r = (gyro[0] - b[0], gyro[1] - b[1], gyro[2] - b[2])
    else:
        q_i = row4(e.q, i)
        accel = row3(e.force, i)
        mag = row3(e.field_body, i)
        fuse = e.use_mag[i]
        if fuse:
            hx, hy, _ = quaternion.rotate(q_i, mag)
            fuse = not (hx == 0.0 and hy == 0.0)
        if fuse:
            new_q, b, r = estimator.filter_step(q_i, b, gyro, accel, mag, dt,
                                                (e.gains[0, i], e.gains[1, i]), e.heading[i])
        else:
            new_q, b, r = estimator.filter_step(q_i, b, gyro, accel, None, dt,
                                                (e.gains[0, i], e.gains[1, i]), e.heading[i])
        e.q[0, i], e.q[1, i], e.q[2, i], e.q[3, i] = new_q
        e.bias[0, i], e.bias[1, i], e.bias[2, i] = b
    e.rates[0, i], e.rates[1, i], e.rates[2, i] = r
    a = quaternion.multiply(IDENTITY, row4(e.q, i))
    e.attitude[0, i], e.attitude[1, i], e.attitude[2, i], e.attitude[3, i] = a


def filter_chunk(e, rate, fresh, dt, first, last):
    """
    Update the estimates of vehicles first..last at a sample; write attitude and rates.

    rate (3, N): the gyro's readings (rad/s); fresh: the first sample (no propagation);
    dt: s since the previous sample.
    """
    for k in range(first, last):
        _update_one(e, rate, numba.uint64(k), fresh, dt)


def filter_held_chunk(e, rate, time_ns, dropped, first, last):
    """
    Update the estimates of vehicles first..last whose imu arrived at time_ns (int ns).

    As :func:`filter_chunk`, on each vehicle's own time base (e.last_ns, -1 before its
    first update, and e.interval_ns): a vehicle whose imu was dropped (dropped (N,)
    bool) keeps its estimate, attitude and rates, as the estimator saw nothing; the
    next update's dt runs from its last one, which restarts the time base (no
    propagation) when later than max_update_interval.
    """
    for k in range(first, last):
        i = numba.uint64(k)
        if dropped[i]:
            continue
        previous = e.last_ns[i]
        fresh = previous < 0 or time_ns - previous > e.interval_ns[i]
        _update_one(e, rate, i, fresh, (time_ns - previous) / 1e9)
        e.last_ns[i] = time_ns


compiled.jitable(estimator._wrap, estimator.filter_step, sensors.specific_force,
                 sensors.magnetic_field, sensors.gyro_sample, _read_one, read_chunk,
                 _update_one, filter_chunk, filter_held_chunk)


@compiled.jit
def filter_rows(e, rate, fresh, dt):
    """Run :func:`filter_chunk` over every vehicle (a controller outside the kernel)."""
    filter_chunk(e, rate, fresh, dt, 0, rate.shape[1])


@compiled.jit
def filter_held_rows(e, rate, time_ns, dropped):
    """Run :func:`filter_held_chunk` over every vehicle (a controller outside the kernel)."""
    filter_held_chunk(e, rate, time_ns, dropped, 0, rate.shape[1])


def first_estimate(params, heading, accel, mag):
    """
    Return the estimate (ENU, [x, y, z, w]) an AttitudeEstimator starts from, interpreted.

    params: an :class:`.params.EstimatorParams` (world_frame 'enu'; its declination is not
    read); heading: pi/2 - the declination (rad); accel (m/s^2) and mag (T, or None
    without use_mag): the first sample's readings. As
    :meth:`.estimator.AttitudeEstimator.update` sets it at its first sample.
    """
    if not params.initialize_from_sample:
        return quaternion.multiply(quaternion.conjugate(estimator.FRAMES[params.world_frame]),
                                   quaternion.normalize_quaternion(params.initial_orientation))
    if mag is not None:
        hx, hy, _ = quaternion.rotate(estimator.initial_attitude(accel, None, heading), mag)
        if hx == 0.0 and hy == 0.0:
            mag = None
    return estimator.initial_attitude(accel, mag, heading)


def example(n=1, samples=0):
    """Return an :class:`Estimation` of n vehicles (its types: a kernel's signature)."""
    rows3, rows4 = np.zeros((3, n)), np.zeros((4, n))
    flags = np.zeros(n, dtype=np.bool_)
    return Estimation(rows4.copy(), rows3.copy(), rows4.copy(), rows3.copy(), np.zeros((2, n)),
                      np.zeros(n), flags.copy(), flags.copy(), rows3.copy(), rows3.copy(),
                      np.zeros((2, n)), flags.copy(), np.zeros((6 * samples, n)), rows3.copy(),
                      rows3.copy(), np.zeros(n), flags.copy(), np.zeros((6 * samples, n)),
                      rows3.copy(), np.ones(n), np.ones(n, dtype=np.int64),
                      np.full(n, -1, dtype=np.int64))
