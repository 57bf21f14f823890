"""
The attitude control law: a cascade of an attitude P loop and a rate PID, free of ROS.

The shape is PX4's ``mc_att_control`` / ``mc_rate_control`` split and the
Crazyflie firmware's ``controller_pid``:

1. Attitude P (mode ``attitude``): the error rotation q_e = q^* (x) q_sp takes
   the body from its measured attitude q to the setpoint q_sp, expressed in the
   body frame. Its rotation vector (axis times angle, the shortest of the two
   rotations q_e and -q_e, so at most pi) times ``attitude_gain`` is the rate
   setpoint, limited per axis to ``max_rate_setpoint``. In mode ``rate`` the
   rate setpoint is the one set by :meth:`AttitudeController.set_rate_setpoint`,
   limited the same way.
2. Rate PID on e = rate setpoint - omega: P = ``rate_gain`` e; I integrates
   ``rate_integral_gain`` e dt and is held within ``integral_limit`` (N m); D =
   -``rate_derivative_gain`` d(omega)/dt, on the measurement, so a setpoint step
   gives no derivative kick.
3. Optional gyroscopic feed-forward omega x (J omega) (``feed_forward``, with
   ``inertia``), which cancels the coupling term of Euler's equations.
4. The sum saturated per axis to ``max_torque``. With ``anti_windup`` the
   integral of an axis stops growing while that axis saturates in the direction
   it would grow (conditional integration).
5. With ``output: motors``, the torque and ``hover_thrust`` allocated to 4 rotor
   speeds (:class:`~.allocation.Allocator`: the inverse mixer and PX4's sequential
   desaturation with airmode off); an axis the desaturation cut counts as saturated.

Time is the caller's integer nanoseconds (a message stamp, or
:class:`~.simulator.Simulator` time), and dt comes from the integer difference
to the previous update: stamps exactly step_size apart give the same dt, to
the bit, offline and over DDS. The first update after construction or
:meth:`~AttitudeController.reset` has no previous time, so it adds no integral
and no derivative (P and feed-forward only); so does an update whose stamp goes
back or comes more than ``max_update_interval`` after the previous one (the
time base restarted, e.g. the simulator was reset), which keeps the integral.
An update at the same time as the previous one is a repeat (the same state
offered twice): it returns the previous torque and changes nothing.

Units: quaternions [x, y, z, w] (body relative to world), rad/s, N m, s.
"""

import math

from .allocation import allocate, Allocation, Allocator
from ..physics import quaternion
from ..physics.limits import clip
from ..physics.primitives import hypot4
from ..physics.quaternion import normalize_quaternion

__all__ = ['AttitudeController', 'allocate_command', 'attitude_error', 'control_law', 'gains',
           'rate_command', 'rate_control', 'rate_torque', 'update_timing']

ZERO = (0.0, 0.0, 0.0)


# The control law, one vehicle, plain floats and tuples -----------------------------------
#
# AttitudeController calls these functions as they are; the campaign kernel
# (:mod:`.batch`) compiles the very same functions for N vehicles, so vehicle i of a
# batch gets the bits of an AttitudeController. Arithmetic is ``+ - * /``,
# ``math.sqrt``, ``math.atan2`` and :func:`.primitives.hypot4` only.

def gains(params):
    """
    Return the gains and limits of a :class:`~.params.ControllerParams` as control_law takes them.

    (attitude_gain, rate_gain, rate_integral_gain, rate_derivative_gain, integral_limit,
    max_rate_setpoint, max_torque, inertia), each 3 floats in the parameters' units.
    """
    return (params.attitude_gain, params.rate_gain, params.rate_integral_gain,
            params.rate_derivative_gain, params.integral_limit, params.max_rate_setpoint,
            params.max_torque, params.inertia)


def update_timing(time_ns, last_time_ns, max_interval_ns):
    """
    Return (fresh, dt in s) of an update at time_ns after the one at last_time_ns (ns).

    fresh (no integral, no derivative, dt = 0.0) when the stamp goes back or comes more
    than max_interval_ns after the last one; otherwise dt is the integer difference in s.
    """
    if time_ns < last_time_ns or time_ns - last_time_ns > max_interval_ns:
        return True, 0.0
    return False, (time_ns - last_time_ns) / 1e9


def _axis_output(torque, integral, gain, error, timing, bound, limit, anti_windup):
    """Return (output, integral, saturated) of one axis: the integral step and saturation."""
    fresh, dt = timing
    held = clip(integral, bound)
    new = held
    if not fresh:
        grow = gain * error * dt
        new = clip(held + grow, bound)
        if anti_windup:
            total = torque + new
            if (total > limit and grow > 0.0) or (total < -limit and grow < 0.0):
                new = held
    total = torque + new
    out = clip(total, limit)
    return out, new, out != total


def attitude_error(orientation, norm, attitude_setpoint):
    """
    Return q_e = conj(q / norm) (x) q_sp, the shorter way round (w >= 0).

    The rotation from the measured attitude q (norm = hypot4(q), the caller's) to the
    setpoint, in the body frame.
    """
    qx, qy, qz, qw = orientation
    return quaternion.shortest(quaternion.multiply(
        (-qx / norm, -qy / norm, -qz / norm, qw / norm), attitude_setpoint))


def rate_command(error, scale, attitude_gain, max_rate):
    """
    Return the attitude loop's rate setpoint (rad/s): the gain times q_e's rotation vector.

    error: q_e from :func:`attitude_error`; scale: its
    :func:`~..physics.quaternion.rotation_scale`; limited per axis to max_rate.
    """
    ex, ey, ez, _ = error
    kx, ky, kz = attitude_gain
    return (clip(kx * scale * ex, max_rate[0]), clip(ky * scale * ey, max_rate[1]),
            clip(kz * scale * ez, max_rate[2]))


def rate_torque(fresh, dt, command, omega, last_omega, gains, feed_forward):
    """
    Return the rate loop's torque before the integral (N m, 3 floats).

    The arguments as in :func:`control_law`: P on command - omega, the gyroscopic
    feed-forward, D on the measured rate (not when fresh).
    """
    rx, ry, rz = command
    wx, wy, wz = omega
    rate_gain, derivative_gain, inertia = gains[1], gains[3], gains[7]
    px, py, pz = rate_gain
    tx = px * (rx - wx)
    ty = py * (ry - wy)
    tz = pz * (rz - wz)
    if feed_forward:
        jx, jy, jz = inertia
        tx += wy * (jz * wz) - wz * (jy * wy)
        ty += wz * (jx * wx) - wx * (jz * wz)
        tz += wx * (jy * wy) - wy * (jx * wx)
    if not fresh:
        dx, dy, dz = derivative_gain
        lx, ly, lz = last_omega
        tx -= dx * (wx - lx) / dt
        ty -= dy * (wy - ly) / dt
        tz -= dz * (wz - lz) / dt
    return tx, ty, tz


def rate_control(timing, command, omega, memory, gains, switches):
    """
    Return (torque, integral, saturated) of the rate PID following command (rad/s).

    The arguments as in :func:`control_law`: :func:`rate_torque`, then the integral
    and saturation per axis.
    """
    fresh, dt = timing
    last_omega, integral = memory
    feed_forward, anti_windup = switches
    rx, ry, rz = command
    wx, wy, wz = omega
    integral_gain, integral_limit, max_torque = gains[2], gains[4], gains[6]
    tx, ty, tz = rate_torque(fresh, dt, command, omega, last_omega, gains, feed_forward)
    ox, ix, cut_x = _axis_output(tx, integral[0], integral_gain[0], rx - wx, timing,
                                 integral_limit[0], max_torque[0], anti_windup)
    oy, iy, cut_y = _axis_output(ty, integral[1], integral_gain[1], ry - wy, timing,
                                 integral_limit[1], max_torque[1], anti_windup)
    oz, iz, cut_z = _axis_output(tz, integral[2], integral_gain[2], rz - wz, timing,
                                 integral_limit[2], max_torque[2], anti_windup)
    return (ox, oy, oz), (ix, iy, iz), (cut_x, cut_y, cut_z)


def control_law(timing, orientation, omega, memory, setpoint, gains, switches):
    """
    Return (torque, integral, rate_command, saturated) of one update of the cascade.

    timing: (fresh, dt) from :func:`update_timing` (fresh for the first update);
    orientation: the measured quaternion [x, y, z, w] (finite, non-zero; normalised
    here); omega: the measured rate (rad/s); memory: (last_omega, integral), the
    measured rate at the last update (rad/s; not read when fresh) and the rate integral
    (N m) after it; setpoint: (attitude_mode, attitude_setpoint, rate_setpoint), a
    unit quaternion and rad/s, the rate setpoint used when attitude_mode is False;
    gains: as :func:`gains` returns them; switches: (feed_forward, anti_windup),
    booleans. Returns 3-tuples: the torque command (N m), the new integral (N m), the
    limited rate setpoint the rate loop followed (rad/s) and whether each axis was
    saturated. The law is the module docstring's: :func:`attitude_error`,
    :func:`rate_command` (or the rate setpoint, limited) and :func:`rate_control`.
    """
    attitude_mode, attitude_setpoint, rate_setpoint = setpoint
    max_rate = gains[5]
    if attitude_mode:
        qx, qy, qz, qw = orientation
        error = attitude_error(orientation, hypot4(qx, qy, qz, qw), attitude_setpoint)
        command = rate_command(error, quaternion.rotation_scale(error), gains[0], max_rate)
    else:
        sx, sy, sz = rate_setpoint
        command = (clip(sx, max_rate[0]), clip(sy, max_rate[1]), clip(sz, max_rate[2]))
    torque, new_integral, saturated = rate_control(timing, command, omega, memory, gains,
                                                   switches)
    return torque, new_integral, command, saturated


def _finite(values):
    for v in values:
        if not math.isfinite(v):
            return False
    return True


def _numbers(values, count, what):
    """Return values as a tuple of count finite floats, or raise ValueError naming what."""
    try:
        result = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f'{what} must be {count} numbers, got {values!r}') from None
    if len(result) != count:
        raise ValueError(f'{what} must be {count} numbers, got {len(result)}: {values!r}')
    if not _finite(result):
        raise ValueError(f'{what} must be finite, got {list(result)}')
    return result


class AttitudeController:
    """
    The cascade attitude P / rate PID controller for one body; plain floats, no I/O.

    params is a validated :class:`~.params.ControllerParams`. The setpoints start
    at its ``initial_attitude_setpoint`` (normalised) and ``initial_rate_setpoint``.
    After each :meth:`update`, ``rate_command`` (rad/s, the limited rate setpoint
    the rate loop followed), ``integral`` (N m), ``saturated`` (per axis) and
    ``torque`` (N m, what update returned) describe that update; with ``output:
    motors`` also ``motor_commands`` (4 rotor speeds, rad/s) and ``allocation`` (the
    :class:`~.allocation.Allocation` they came from).
    """

    def __init__(self, params):
        self._params = params
        self._allocator = Allocator.of(params) if params.output == 'motors' else None
        self._attitude_setpoint = normalize_quaternion(params.initial_attitude_setpoint)
        self._rate_setpoint = tuple(params.initial_rate_setpoint)
        self.reset()

    @property
    def params(self):
        """Return the validated parameter set in use (a :class:`~.params.ControllerParams`)."""
        return self._params

    @params.setter
    def params(self, params):
        # A whole validated set at once, used from the next update on; the integral and
        # the derivative memory stay (a smaller integral_limit bounds it at that update).
        self._params = params
        self._allocator = Allocator.of(params) if params.output == 'motors' else None

    @property
    def last_time_ns(self):
        """Return the time (ns) of the last update, or None before the first one."""
        return self._last_time_ns

    @property
    def attitude_setpoint(self):
        """Return the attitude setpoint, a unit quaternion [x, y, z, w]."""
        return self._attitude_setpoint

    @property
    def rate_setpoint(self):
        """Return the rate setpoint of rate mode in rad/s (before max_rate_setpoint)."""
        return self._rate_setpoint

    def reset(self):
        """Clear the integral and the derivative memory; the setpoints stay."""
        self._last_time_ns = None
        self._last_omega = None
        self.integral = ZERO
        self.rate_command = ZERO
        self.saturated = (False, False, False)
        self.torque = ZERO
        self.motor_commands = ()
        self.allocation = None

    def set_attitude_setpoint(self, q):
        """
        Set the attitude setpoint q = [x, y, z, w] (body relative to world), normalised.

        Raises ValueError, changing nothing, unless q is 4 finite numbers, not all zero.
        """
        values = _numbers(q, 4, 'attitude setpoint [x, y, z, w]')
        if math.hypot(*values) == 0.0:
            raise ValueError('attitude setpoint [x, y, z, w] must not be all zero')
        normalised = normalize_quaternion(values)
        if not _finite(normalised):   # a norm that overflows, e.g. components near 1e308
            raise ValueError(f'attitude setpoint {list(values)} cannot be normalised')
        self._attitude_setpoint = normalised

    def set_rate_setpoint(self, omega):
        """Set the rate setpoint in rad/s (body frame); raises ValueError unless 3 finite."""
        self._rate_setpoint = _numbers(omega, 3, 'rate setpoint [x, y, z] (rad/s)')

    def update(self, time_ns, orientation, angular_velocity):
        """
        Return the torque command (3 floats, N m) for the measured state at time_ns.

        time_ns: integer nanoseconds; orientation: quaternion [x, y, z, w], body
        relative to world (normalised here); angular_velocity: rad/s, body frame.
        Raises ValueError, changing nothing, for a non-finite or zero input.
        """
        qx, qy, qz, qw = orientation
        wx, wy, wz = angular_velocity
        if not _finite((qx, qy, qz, qw, wx, wy, wz)):
            raise ValueError(f'non-finite state: orientation {list(orientation)}, angular '
                             f'velocity {list(angular_velocity)}')
        if qx == 0.0 and qy == 0.0 and qz == 0.0 and qw == 0.0:
            raise ValueError('orientation quaternion is zero')
        time_ns = int(time_ns)
        p = self._params
        last = self._last_time_ns
        if last is not None and time_ns == last:
            return self.torque
        if last is None:
            fresh, dt, last_omega = True, 0.0, (wx, wy, wz)
        else:
            fresh, dt = update_timing(time_ns, last, p.max_update_interval_ns)
            last_omega = self._last_omega
        memory = (last_omega, self.integral)
        switches = (p.feed_forward, p.anti_windup)
        torque, integral, command, saturated = control_law(
            (fresh, dt), (qx, qy, qz, qw), (wx, wy, wz), memory,
            (p.mode == 'attitude', self._attitude_setpoint, self._rate_setpoint), gains(p),
            switches)
        if self._allocator is not None:
            torque, integral, saturated = self._allocate(
                (fresh, dt), command, (wx, wy, wz), memory, (torque, integral, saturated),
                switches)
        self._last_time_ns = time_ns
        self._last_omega = (wx, wy, wz)
        self.integral = integral
        self.rate_command = command
        self.saturated = saturated
        self.torque = torque
        return torque

    def _allocate(self, timing, command, omega, memory, result, switches):
        """
        Return (torque, integral, saturated) after allocating result's torque (N m).

        :func:`allocate_command` with this update's values; sets motor_commands and
        allocation.
        """
        p, a = self._params, self._allocator
        out, integral, saturated, allocation = allocate_command(
            (a.rows, a.columns, a.low, a.high, p.hover_thrust), timing, command, omega,
            memory, result, gains(p), switches)
        self.allocation = Allocation(*allocation)
        self.motor_commands = self.allocation.speeds
        return out, integral, saturated


def _rewind(axis, previous, growth, short, cut, pre, limit, max_torque):
    """
    Return (out, integral, saturated, again) of one axis after an allocation.

    axis: the axis's (out, integral, saturated) before it. The axis keeps its previous
    integral (clipped to limit) when the desaturation cut its torque (short = out -
    allocated) in the direction its integral grew (growth), and its torque is the
    pre-integral torque pre plus that integral, saturated again.
    """
    out, integral, saturated = axis
    held = clip(previous, limit)
    if cut and integral != held and ((growth > 0.0 and short > 0.0)
                                     or (growth < 0.0 and short < 0.0)):
        total = pre + held
        out = clip(total, max_torque)
        return out, held, out != total, True
    return out, integral, saturated, False


def allocate_command(allocator, timing, command, omega, memory, result, gains, switches):
    """
    Return (torque, integral, saturated, allocation) of one update's allocation.

    allocator: (rows, columns, low, high, hover_thrust), the
    :class:`~.allocation.Allocator`'s and the hover thrust in N. The other arguments
    are :func:`control_law`'s inputs of this update (command the rate setpoint, memory
    the last rate and the integral before it) and result its (out, integral,
    saturated), out the torque in N m. With anti_windup, an axis whose torque the
    desaturation cut in the direction its integral grew keeps the integral it had
    (conditional integration against the rotors' limits, as against max_torque), and the
    torque is allocated again; the axes the desaturation cut count as saturated.
    allocation: the :func:`~.allocation.allocate` tuple (speeds, thrust, torque, cut,
    thrust_lowered).
    """
    rows, columns, low, high, hover_thrust = allocator
    fresh, dt = timing
    last_omega, previous_integral = memory
    feed_forward, anti_windup = switches
    out, integral, saturated = result
    allocation = allocate(rows, columns, low, high, out, hover_thrust)
    if anti_windup and not fresh:
        pre = rate_torque(fresh, dt, command, omega, last_omega, gains, feed_forward)
        integral_gain, limit, max_torque = gains[2], gains[4], gains[6]
        achieved, cut = allocation[2], allocation[3]
        ox, ix, sx, ax = _rewind(
            (out[0], integral[0], saturated[0]), previous_integral[0],
            integral_gain[0] * (command[0] - omega[0]) * dt, out[0] - achieved[0], cut[0],
            pre[0], limit[0], max_torque[0])
        oy, iy, sy, ay = _rewind(
            (out[1], integral[1], saturated[1]), previous_integral[1],
            integral_gain[1] * (command[1] - omega[1]) * dt, out[1] - achieved[1], cut[1],
            pre[1], limit[1], max_torque[1])
        oz, iz, sz, az = _rewind(
            (out[2], integral[2], saturated[2]), previous_integral[2],
            integral_gain[2] * (command[2] - omega[2]) * dt, out[2] - achieved[2], cut[2],
            pre[2], limit[2], max_torque[2])
        out, integral, saturated = (ox, oy, oz), (ix, iy, iz), (sx, sy, sz)
        if ax or ay or az:
            allocation = allocate(rows, columns, low, high, out, hover_thrust)
    cut = allocation[3]
    return out, integral, (saturated[0] or cut[0], saturated[1] or cut[1],
                           saturated[2] or cut[2]), allocation
