"""
The rotors and the faults in the campaign kernel: the passes of :func:`.batch.closed_loop_rows`.

Free of ROS. With ``actuation: motors`` the kernel's vehicles fly as
:func:`.closed_loop.run_closed_loop` flies a :class:`~..sim.simulator.Simulator` with the
rotors and an :class:`.controller.AttitudeController` with ``output: motors``, under a
:class:`~..sim.profiles.FaultSchedule`, with the very functions compiled:

1. :func:`control_chunk`, the controller's update of each vehicle whose imu reached it:
   the rate loop (:func:`.controller.rate_command`, :func:`.controller.rate_control`)
   and the allocation of its torque and hover thrust to 4 rotor speeds with the
   anti-windup against the rotors' limits (:func:`.controller.allocate_command`), on
   the vehicle's own timing (an imu dropout leaves the command held, and the next
   update's dt runs from the last one);
2. :func:`fault_chunk`, at t_k before the step: the faults that start at sample k,
   a motor's efficiency (its faulted mixer rows take the place of the healthy ones)
   and stuck gyro axes (they hold the reading of t_k);
3. :func:`step_chunk`, the plant step with the rotors, the compiled one of
   :class:`~..sim.batch.BatchPlant` (:func:`..sim.batch._rotor_chunk` and
   :func:`..sim.batch._rotor_redo`), then the gyro's reading with its stuck axes held,
   and whether the imu of t_{k+1} is dropped.

The rows are a :class:`Rotors` of arrays, the kernel's one ``rotors`` argument (None
without the rotors, so that their branches are compiled out of the other signatures).

Rows: (4, N) rotor values rad/s; (12, N) mixer rows b_x, b_y, b_z (N m s^2); (N,) per
vehicle; steps (N,) int64 sample indices (:data:`NEVER` for a fault that never starts).
"""

from typing import NamedTuple

import numba
import numpy as np

from . import allocation, controller
from ..physics import compiled
from ..physics.compiled import quaternion_of, row3
from ..sim import batch as plant_batch, sensors

__all__ = ['ALLOCATION', 'NEVER', 'Rotors', 'allocation_row', 'control_chunk', 'example',
           'fault_chunk', 'step_chunk']

# A fault step of a run whose fault never starts.
NEVER = np.iinfo(np.int64).max
# Values of the allocation row: rows (16), columns (16), u_min, u_max, hover thrust.
ALLOCATION = 35


class Rotors(NamedTuple):
    """The rotors' and the faults' rows of N vehicles (module docstring for the shapes)."""

    speeds: np.ndarray          # (4, N) rad/s, the rotors' state, advanced in place
    command: np.ndarray         # (4, N) rad/s, the speed commands held over the step
    up: np.ndarray              # (N,) s, the time constant spinning up
    down: np.ndarray            # (N,) s, spinning down
    low: np.ndarray             # (N,) rad/s, the plant's speed range
    high: np.ndarray            # (N,) rad/s
    mixer: np.ndarray           # (12, N) the mixer in force (healthy, then faulted)
    gyroscopic: np.ndarray      # (4, N) J_r s_i, kg m^2
    thrust_row: np.ndarray      # (4, N) e_i k_f in force, N s^2
    faulted_mixer: np.ndarray   # (12, N) the mixer with the motor fault
    faulted_thrust: np.ndarray  # (4, N) e_i k_f with the motor fault
    motor_step: np.ndarray      # (N,) int64, the sample at which the motor fault starts
    stuck_axes: np.ndarray      # (3, N) bool, the gyro axes that stick
    stuck_step: np.ndarray      # (N,) int64, the sample at which they stick
    stuck: np.ndarray           # (3, N) rad/s, the reading they hold
    drop_first: np.ndarray      # (N,) int64, the first step k whose imu of t_{k+1} may drop
    drop_end: np.ndarray        # (N,) int64, the step at which the dropout's value ends
    drop_until: np.ndarray      # (N,) int64 ns, the dropout's end as attitude_sim sets it
    last_update: np.ndarray     # (N,) int64 ns, the controller's last update (-1: none)
    dropped: np.ndarray         # (N,) bool, the imu of the coming sample is dropped
    allocation: np.ndarray      # (ALLOCATION,) the controller's allocation (allocation_row)
    applied: np.ndarray         # (3, N) scratch: the rotors' torque, N m
    acceleration: np.ndarray    # (3, N) scratch, rad/s^2
    energy: np.ndarray          # (N,) scratch, J
    saturated: np.ndarray       # (N,) bool scratch: a speed command was clamped
    thrust: np.ndarray          # (N,) scratch, N
    redo: np.ndarray            # (N,) scratch: the vehicles the one-pass step left


def allocation_row(allocator, hover_thrust):
    """Return the (ALLOCATION,) row of an :class:`.allocation.Allocator` at hover_thrust N."""
    return np.array([v for row in allocator.rows for v in row]
                    + [v for column in allocator.columns for v in column]
                    + [allocator.low, allocator.high, hover_thrust], dtype=float)


def _gains_of(gains, i):
    """Return vehicle i's controller gains from rows (24, N), as control_law takes them."""
    return (_triple(gains, 0, i), _triple(gains, 3, i), _triple(gains, 6, i),
            _triple(gains, 9, i), _triple(gains, 12, i), _triple(gains, 15, i),
            _triple(gains, 18, i), _triple(gains, 21, i))


def _triple(rows, r, i):
    return (rows[r, i], rows[r + 1, i], rows[r + 2, i])


def _allocator_of(a):
    """Return (rows, columns, low, high, hover thrust) of an allocation row."""
    rows = ((a[0], a[1], a[2], a[3]), (a[4], a[5], a[6], a[7]), (a[8], a[9], a[10], a[11]),
            (a[12], a[13], a[14], a[15]))
    columns = ((a[16], a[17], a[18], a[19]), (a[20], a[21], a[22], a[23]),
               (a[24], a[25], a[26], a[27]), (a[28], a[29], a[30], a[31]))
    return rows, columns, a[32], a[33], a[34]


def control_chunk(time_ns, max_interval_ns, error, scale, gains, feed_forward, anti_windup,
                  measured, last_omega, integral, torque, cut, rotors, first, last):
    """
    Update the controller of vehicles first..last whose imu arrived; write their commands.

    As :meth:`.controller.AttitudeController.update` with ``output: motors``: error and
    scale the attitude error and its rotation scale; measured the rate read (rad/s).
    Writes torque (N m), integral, last_omega, cut and the rotors' speed commands; a
    vehicle whose imu was dropped keeps all of them, as the controller saw nothing.
    """
    rows, columns, low, high, hover = _allocator_of(rotors.allocation)
    dropped, last_update, command = rotors.dropped, rotors.last_update, rotors.command
    for k in range(first, last):
        i = numba.uint64(k)
        if dropped[i]:
            continue
        previous = last_update[i]
        if previous < 0:
            fresh, dt = True, 0.0
        else:
            fresh, dt = controller.update_timing(time_ns, previous, max_interval_ns)
        g = _gains_of(gains, i)
        rate = controller.rate_command(quaternion_of(error, i), scale[i], g[0], g[5])
        omega_i, last_i, integral_i = row3(measured, i), row3(last_omega, i), row3(integral, i)
        out, new_integral, saturated = controller.rate_control(
            fresh, dt, rate, omega_i, last_i, integral_i, g, feed_forward, anti_windup)
        out, new_integral, saturated, allocated = controller.allocate_command(
            rows, columns, low, high, hover, fresh, dt, rate, omega_i, last_i, out,
            new_integral, saturated, integral_i, g, feed_forward, anti_windup)
        torque[0, i], torque[1, i], torque[2, i] = out
        integral[0, i], integral[1, i], integral[2, i] = new_integral
        last_omega[0, i], last_omega[1, i], last_omega[2, i] = omega_i
        cut[i] = saturated[0] or saturated[1] or saturated[2]
        speeds = allocated[0]
        command[0, i], command[1, i], command[2, i], command[3, i] = speeds
        last_update[i] = time_ns


def fault_chunk(k, measured, rotors, first, last):
    """Start the faults of sample k of vehicles first..last: a motor's, stuck gyro axes."""
    for j in range(first, last):
        i = numba.uint64(j)
        if rotors.motor_step[i] == k:
            for r in range(12):
                rotors.mixer[r, i] = rotors.faulted_mixer[r, i]
            for r in range(4):
                rotors.thrust_row[r, i] = rotors.faulted_thrust[r, i]
        if rotors.stuck_step[i] == k:
            for c in range(3):
                rotors.stuck[c, i] = measured[c, i]


def _read_chunk(k, step_ns, omega, step_clamped, clamped, gyro_on, gyro_normals, gyro, bias,
                gyro_active, sampling, offset, sample_dt, measured, rotors, first, last):
    """After the step to t_{k+1}: the clamp's flag, the gyro's reading, stuck axes, dropout."""
    now_ns = (k + 1) * step_ns
    for j in range(first, last):
        i = numba.uint64(j)
        if step_clamped[i]:
            clamped[i] = True
        if gyro_on and gyro_active[i]:
            if sampling:
                reading, new_bias = sensors.gyro_sample(
                    row3(omega, i), row3(bias, i),
                    (gyro_normals[offset, i], gyro_normals[offset + 1, i],
                     gyro_normals[offset + 2, i], gyro_normals[offset + 3, i],
                     gyro_normals[offset + 4, i], gyro_normals[offset + 5, i]),
                    sample_dt, gyro[0, i], gyro[1, i])
                measured[0, i], measured[1, i], measured[2, i] = reading
                bias[0, i], bias[1, i], bias[2, i] = new_bias
        else:
            measured[0, i], measured[1, i], measured[2, i] = omega[0, i], omega[1, i], \
                omega[2, i]
        if rotors.stuck_step[i] <= k:
            for c in range(3):
                if rotors.stuck_axes[c, i]:
                    measured[c, i] = rotors.stuck[c, i]
        rotors.dropped[i] = (rotors.drop_first[i] <= k < rotors.drop_end[i]
                             and now_ns <= rotors.drop_until[i])


def step_chunk(k, step_ns, h, omega, q, inertia, tensor, limit, disturbance, step_clamped,
               diverged, clamped, gyro_on, gyro_normals, gyro, bias, gyro_active, sampling,
               offset, sample_dt, measured, rotors, first, last):
    """
    Take step k of vehicles first..last with their rotors, then read their gyros.

    The plant step of :class:`~..sim.batch.BatchPlant` with the rotors (the divergence
    hold included), then :func:`_read_chunk`.
    """
    r = rotors
    plant_batch._rotor_chunk(omega, q, r.command, disturbance, inertia, tensor, limit, h,
                             r.applied, r.acceleration, r.energy, r.saturated, step_clamped,
                             diverged, r.speeds, r.up, r.down, r.low, r.high, r.mixer,
                             r.gyroscopic, r.thrust_row, r.thrust, r.redo, first, last)
    plant_batch._rotor_redo(omega, q, r.command, disturbance, inertia, tensor, limit, h,
                            r.applied, r.acceleration, r.energy, step_clamped, diverged,
                            r.speeds, r.up, r.down, r.low, r.high, r.mixer, r.gyroscopic,
                            r.thrust_row, r.thrust, r.redo, first, last)
    _read_chunk(k, step_ns, omega, step_clamped, clamped, gyro_on, gyro_normals, gyro, bias,
                gyro_active, sampling, offset, sample_dt, measured, rotors, first, last)


compiled.jitable(allocation._dot, allocation.forward, allocation._lesser, allocation._greater,
                 allocation._rotor_gain, allocation._gain, allocation._move,
                 allocation._desaturate, allocation._clip, allocation._roots,
                 allocation.allocate, controller._rewind, controller.allocate_command,
                 controller.update_timing, controller.rate_command, controller.rate_control,
                 controller.rate_torque, controller._axis_output, sensors.gyro_sample,
                 _gains_of, _triple, _allocator_of, control_chunk, fault_chunk, _read_chunk,
                 step_chunk)


def example(n=1):
    """Return a :class:`Rotors` of n healthy vehicles, for a signature (nothing runs)."""
    one = np.ones(n)
    never = np.full(n, NEVER, dtype=np.int64)
    return Rotors(
        np.zeros((4, n)), np.zeros((4, n)), one.copy(), one.copy(), np.zeros(n), one.copy(),
        np.zeros((12, n)), np.zeros((4, n)), np.zeros((4, n)), np.zeros((12, n)),
        np.zeros((4, n)), never.copy(), np.zeros((3, n), dtype=np.bool_), never.copy(),
        np.zeros((3, n)), never.copy(), never.copy(), never.copy(),
        np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=np.bool_), np.zeros(ALLOCATION),
        np.zeros((3, n)), np.zeros((3, n)), np.zeros(n), np.zeros(n, dtype=np.bool_),
        np.zeros(n), np.zeros(n))
