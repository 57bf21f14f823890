"""
The campaign kernel's sample without its controller: N vehicles advanced one sample per call.

Free of ROS. For a controller that is not compiled into the kernel (a user's numpy
class, ``controller.kind: python``), :func:`sample_rows` does what one sample k of
:func:`.batch.closed_loop_rows` does after the controller's update, with the same
compiled passes of :mod:`.batch`: the run's figures (:func:`.metrics.sample`), then for
k < n the disturbance, the plant step with the command held, the quaternion's
renormalisation, the divergence hold and the gyro's sample. The caller runs its
controller between two calls on the state the rows hold, so a vehicle's plant, gyro,
disturbance and figures are those of the reference kernel given the same commands. With
the rotors (``output: motors``) the controller's commands are the 4 rotor speeds, which
go to the rotors' plant step as they are.

Rows and units as in :mod:`.batch`; the records' rows (the state, the loop's scratch,
flags and figures, the gyro's bias) persist between calls.
"""

from . import batch
from ..physics import compiled

__all__ = ['CUT', 'MEASURED', 'TORQUE', 'sample_rows']

# Scratch rows of the measured rate (the gyro's latest reading), the controller's torque
# command, and the flag row of its cut, as closed_loop_rows has them.
MEASURED = slice(13, 16)
TORQUE = slice(30, 33)
CUT = 1


@compiled.jit
def sample_rows(start, sample, rows, tensor, lag, rotors, faults, estimator):
    """
    Start the loops of N vehicles (start), or take sample k's body after the controller.

    start: set the loop's state before sample 0 (the figures' levels, axis and angle,
    the measured rate) and return. Otherwise :func:`.batch.after_control` of sample (a
    :class:`.batch.Sample`; its first and last are ignored): fold sample k into the
    figures with the controller's saturation (loop.flags[1]), and for k < run.steps the
    disturbance, the plant step under the controller's torque (loop.scratch[30:33], N m)
    and the gyro's reading when sampling. rows (a :class:`.batch.Rows`) and the models
    are :func:`.batch.closed_loop_rows`'s; the records' rows persist between calls.
    rotors (:class:`.rotor_loop.Rotors`, None without them): the command is the rotor
    speeds (rotors.command, rad/s, the controller's own, no allocation), and the motor
    fault starts before the step; faults (:class:`.rotor_loop.SensorFaults`, or None):
    the gyro's reading holds its stuck axes, and faults.dropped flags the next sample's
    dropout. estimator: its sensors read after the gyro; its filter is
    :func:`.estimation_kernel.filter_rows`, before the controller.
    """
    run, state, disturbance, loop = rows.run, rows.state, rows.disturbance, rows.loop
    n = state.omega.shape[1]
    for first in range(0, n, batch.CHUNK):
        last = min(first + batch.CHUNK, n)
        if start:
            batch.start_chunk(run, state, disturbance, loop, first, last)
        else:
            batch.after_control(batch.chunk_of(sample, first, last), rows, tensor, lag,
                                rotors, faults, estimator)
