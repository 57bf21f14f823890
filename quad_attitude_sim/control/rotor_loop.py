"""
The rotors and the faults in the campaign kernel: the passes of :func:`.batch.closed_loop_rows`.

Free of ROS. With ``actuation: motors`` the kernel's vehicles fly as
:func:`.closed_loop.run_closed_loop` flies a :class:`~..sim.simulator.Simulator` with the
rotors and an :class:`.controller.AttitudeController` with ``output: motors``, under a
:class:`~..sim.profiles.FaultSchedule`, with the very functions compiled:

1. :func:`control_chunk`, the controller's update of each vehicle whose imu reached it:
   the rate loop (:func:`.controller.rate_command`, :func:`.controller.rate_control`)
   on the rate it reads (the gyro's, or the estimator's rates) and the allocation of
   its torque and hover thrust to 4 rotor speeds with the anti-windup against the
   rotors' limits (:func:`.controller.allocate_command`), on the vehicle's own timing
   (an imu dropout leaves the command held, and the next update's dt runs from the
   last one);
2. :func:`fault_chunk`, at t_k before the step: a motor's efficiency fault that starts
   at sample k (its faulted mixer rows take the place of the healthy ones);
3. the plant step with the rotors, the package's one (:func:`..sim.batch.plant_chunk`
   with the plant's :class:`~..sim.batch.Rotors`), then the gyro's pass of
   :mod:`.batch`, with the sensor faults (:class:`SensorFaults`: stuck axes that hold
   the reading of t_k from their sample on, and whether the imu of t_{k+1} is dropped).

The rows are a :class:`Rotors` record, the kernel's ``rotors`` argument, and a
:class:`SensorFaults` record, its ``faults`` argument (each None when off, so that their
branches are compiled out of the other signatures; the faults, with the controller's
clock, come with the rotors, and may come without them: :mod:`.batch`).

Rows: (4, N) rotor values rad/s; (12, N) mixer rows b_x, b_y, b_z (N m s^2); (N,) per
vehicle; steps (N,) int64 sample indices (:data:`NEVER` for a fault that never starts).
"""

from typing import NamedTuple

import numba
import numpy as np

from . import allocation, controller
from .gains_rows import gains_of
from ..physics import compiled
from ..physics.compiled import quaternion_of, row3
from ..sim import batch as plant_batch

__all__ = ['ALLOCATION', 'NEVER', 'Rotors', 'SensorFaults', 'allocation_row', 'control_chunk',
           'example', 'fault_chunk', 'faults_example']

# A fault step of a run whose fault never starts.
NEVER = np.iinfo(np.int64).max
# Values of the allocation row: rows (16), columns (16), u_min, u_max, hover thrust.
ALLOCATION = 35


class SensorFaults(NamedTuple):
    """The gyro's and the imu's faults of N vehicles: stuck axes and a dropout (module doc)."""

    stuck_axes: np.ndarray      # (3, N) bool, the gyro axes that stick
    stuck_step: np.ndarray      # (N,) int64, the sample at which they stick
    stuck: np.ndarray           # (3, N) rad/s, the reading they hold
    drop_first: np.ndarray      # (N,) int64, the first step k whose imu of t_{k+1} may drop
    drop_end: np.ndarray        # (N,) int64, the step at which the dropout's value ends
    drop_until: np.ndarray      # (N,) int64 ns, the dropout's end as attitude_sim sets it
    dropped: np.ndarray         # (N,) bool, the imu of the coming sample is dropped
    last_update: np.ndarray     # (N,) int64 ns, the controller's last update (-1: none)


class Rotors(NamedTuple):
    """The rotors' rows of N vehicles and the motor fault (module docstring for the shapes)."""

    plant: plant_batch.Rotors   # the plant's rotors: state, ranges, mixer in force, thrust
    command: np.ndarray         # (4, N) rad/s, the speed commands held over the step
    faulted_mixer: np.ndarray   # (12, N) the mixer with the motor fault
    faulted_thrust: np.ndarray  # (4, N) e_i k_f with the motor fault
    motor_step: np.ndarray      # (N,) int64, the sample at which the motor fault starts
    allocation: np.ndarray      # (ALLOCATION,) the controller's allocation (allocation_row)


def allocation_row(allocator, hover_thrust):
    """Return the (ALLOCATION,) row of an :class:`.allocation.Allocator` at hover_thrust N."""
    return np.array([v for row in allocator.rows for v in row]
                    + [v for column in allocator.columns for v in column]
                    + [allocator.low, allocator.high, hover_thrust], dtype=float)


def _allocator_of(a):
    """Return (rows, columns, low, high, hover thrust) of an allocation row."""
    rows = ((a[0], a[1], a[2], a[3]), (a[4], a[5], a[6], a[7]), (a[8], a[9], a[10], a[11]),
            (a[12], a[13], a[14], a[15]))
    columns = ((a[16], a[17], a[18], a[19]), (a[20], a[21], a[22], a[23]),
               (a[24], a[25], a[26], a[27]), (a[28], a[29], a[30], a[31]))
    return rows, columns, a[32], a[33], a[34]


def control_chunk(time_ns, law, rate, loop, rotors, faults, first, last):
    """
    Update the controller of vehicles first..last whose imu arrived; write their commands.

    As :meth:`.controller.AttitudeController.update` with ``output: motors``, at time_ns,
    on the closed loop's rows (:mod:`.batch`): the attitude error and its rotation scale
    (loop.scratch), and rate (3, N), the rate the controller reads (rad/s: the gyro's
    reading, or the estimator's rates). Writes the torque (N m), integral, last rate,
    cut and the rotors' speed commands, and the update's time (faults.last_update:
    faults, a :class:`SensorFaults`, comes with the rotors); a vehicle whose imu was
    dropped keeps all of them, as the controller saw nothing.
    """
    rows, columns, low, high, hover = _allocator_of(rotors.allocation)
    gains, feed_forward, anti_windup = law.gains, law.feed_forward, law.anti_windup
    scratch, cut = loop.scratch, loop.flags[1]
    last_omega, integral = scratch[16:19], scratch[19:22]
    error, scale, torque = scratch[25:29], scratch[29], scratch[30:33]
    last_update, command = faults.last_update, rotors.command
    for k in range(first, last):
        i = numba.uint64(k)
        if faults.dropped[i]:
            continue
        previous = last_update[i]
        if previous < 0:
            fresh, dt = True, 0.0
        else:
            fresh, dt = controller.update_timing(time_ns, previous, law.max_interval_ns)
        g = gains_of(gains, i)
        command_rate = controller.rate_command(quaternion_of(error, i), scale[i], g[0], g[5])
        omega_i, last_i, integral_i = row3(rate, i), row3(last_omega, i), row3(integral, i)
        out, new_integral, saturated = controller.rate_control(
            (fresh, dt), command_rate, omega_i, (last_i, integral_i), g,
            (feed_forward, anti_windup))
        out, new_integral, saturated, allocated = controller.allocate_command(
            (rows, columns, low, high, hover), (fresh, dt), command_rate, omega_i,
            (last_i, integral_i), (out, new_integral, saturated), g, (feed_forward, anti_windup))
        torque[0, i], torque[1, i], torque[2, i] = out
        integral[0, i], integral[1, i], integral[2, i] = new_integral
        last_omega[0, i], last_omega[1, i], last_omega[2, i] = omega_i
        cut[i] = saturated[0] or saturated[1] or saturated[2]
        speeds = allocated[0]
        command[0, i], command[1, i], command[2, i], command[3, i] = speeds
        last_update[i] = time_ns


def fault_chunk(k, rotors, first, last):
    """Start the motor fault of sample k of vehicles first..last: its faulted mixer rows."""
    mixer, thrust_row = rotors.plant.mixer, rotors.plant.thrust_row
    for j in range(first, last):
        i = numba.uint64(j)
        if rotors.motor_step[i] == k:
            for r in range(12):
                mixer[r, i] = rotors.faulted_mixer[r, i]
            for r in range(4):
                thrust_row[r, i] = rotors.faulted_thrust[r, i]


compiled.jitable(allocation._dot, allocation.forward, allocation._lesser, allocation._greater,
                 allocation._rotor_gain, allocation._gain, allocation._move,
                 allocation._desaturate, allocation._clip, allocation._roots,
                 allocation.allocate, controller._rewind, controller.allocate_command,
                 controller.update_timing, controller.rate_command, controller.rate_control,
                 controller.rate_torque, controller._axis_output, _allocator_of,
                 control_chunk, fault_chunk)


def example(n=1):
    """Return a :class:`Rotors` of n healthy vehicles, for a signature (nothing runs)."""
    one = np.ones(n)
    plant = plant_batch.Rotors(np.zeros((4, n)), one.copy(), one.copy(), np.zeros(n),
                               one.copy(), np.zeros((12, n)), np.zeros((4, n)),
                               np.zeros((4, n)), np.zeros(n), np.zeros(n, dtype=np.bool_))
    return Rotors(plant, np.zeros((4, n)), np.zeros((12, n)), np.zeros((4, n)),
                  np.full(n, NEVER, dtype=np.int64), np.zeros(ALLOCATION))


def faults_example(n=1):
    """Return a :class:`SensorFaults` of n vehicles without a fault, for a signature."""
    never = np.full(n, NEVER, dtype=np.int64)
    return SensorFaults(np.zeros((3, n), dtype=np.bool_), never.copy(), np.zeros((3, n)),
                        never.copy(), never.copy(), never.copy(), np.zeros(n, dtype=np.bool_),
                        np.full(n, -1, dtype=np.int64))
