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

from .allocation import Allocator
from ..physics import quaternion
from ..physics.quaternion import normalize_quaternion

__all__ = ['AttitudeController']

ZERO = (0.0, 0.0, 0.0)


def _limit(value, bound):
    if value > bound:
        return bound
    if value < -bound:
        return -bound
    return value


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
        norm = math.hypot(qx, qy, qz, qw)
        if norm == 0.0:
            raise ValueError('orientation quaternion is zero')
        time_ns = int(time_ns)
        p = self._params
        last = self._last_time_ns
        if last is not None and time_ns == last:
            return self.torque
        fresh = (last is None or time_ns < last
                 or time_ns - last > p.max_update_interval_ns)
        dt = 0.0 if fresh else (time_ns - last) / 1e9

        bx, by, bz = p.max_rate_setpoint
        if p.mode == 'attitude':
            # q_e = conj(q) (x) q_sp, the rotation to the setpoint in the body frame, as a
            # rotation vector (the shorter way round).
            error = quaternion.shortest(quaternion.multiply(
                (-qx / norm, -qy / norm, -qz / norm, qw / norm), self._attitude_setpoint))
            scale = quaternion.rotation_scale(error)
            ex, ey, ez, _ = error
            kx, ky, kz = p.attitude_gain
            rx = _limit(kx * scale * ex, bx)
            ry = _limit(ky * scale * ey, by)
            rz = _limit(kz * scale * ez, bz)
        else:
            sx, sy, sz = self._rate_setpoint
            rx, ry, rz = _limit(sx, bx), _limit(sy, by), _limit(sz, bz)

        px, py, pz = p.rate_gain
        torque = [px * (rx - wx), py * (ry - wy), pz * (rz - wz)]
        if p.feed_forward:
            jx, jy, jz = p.inertia
            torque[0] += wy * (jz * wz) - wz * (jy * wy)
            torque[1] += wz * (jx * wx) - wx * (jz * wz)
            torque[2] += wx * (jy * wy) - wy * (jx * wx)
        if not fresh:
            dx, dy, dz = p.rate_derivative_gain
            lx, ly, lz = self._last_omega
            torque[0] -= dx * (wx - lx) / dt
            torque[1] -= dy * (wy - ly) / dt
            torque[2] -= dz * (wz - lz) / dt

        integral = list(self.integral)
        out = [0.0, 0.0, 0.0]
        saturated = [False, False, False]
        errors = (rx - wx, ry - wy, rz - wz)
        held_integral = [0.0, 0.0, 0.0]
        growth = [0.0, 0.0, 0.0]
        for i in range(3):
            limit = p.max_torque[i]
            bound = p.integral_limit[i]
            held = held_integral[i] = _limit(integral[i], bound)
            new = held
            if not fresh:
                grow = growth[i] = p.rate_integral_gain[i] * errors[i] * dt
                new = _limit(held + grow, bound)
                if p.anti_windup:
                    total = torque[i] + new
                    if (total > limit and grow > 0.0) or (total < -limit and grow < 0.0):
                        new = held
            integral[i] = new
            total = torque[i] + new
            out[i] = _limit(total, limit)
            saturated[i] = out[i] != total
        if self._allocator is not None:
            self._allocate(torque, out, integral, held_integral, growth, saturated)

        self._last_time_ns = time_ns
        self._last_omega = (wx, wy, wz)
        self.integral = tuple(integral)
        self.rate_command = (rx, ry, rz)
        self.torque = tuple(out)
        self.saturated = tuple(saturated)
        return self.torque

    def _allocate(self, torque, out, integral, held, growth, saturated):
        """
        Allocate out (N m) and hover_thrust to rotor speeds; the lists are updated in place.

        With anti_windup, an axis whose torque the desaturation cut in the direction its
        integral grows keeps the integral it had (conditional integration against the
        rotors' limits, as against max_torque), and the torque is allocated again.
        """
        p = self._params
        allocation = self._allocator.allocate(tuple(out), p.hover_thrust)
        if p.anti_windup:
            again = False
            for i in range(3):
                short = out[i] - allocation.torque[i]
                if allocation.cut[i] and integral[i] != held[i] and (
                        (growth[i] > 0.0 and short > 0.0) or (growth[i] < 0.0 and short < 0.0)):
                    integral[i] = held[i]
                    total = torque[i] + held[i]
                    out[i] = _limit(total, p.max_torque[i])
                    saturated[i] = out[i] != total
                    again = True
            if again:
                allocation = self._allocator.allocate(tuple(out), p.hover_thrust)
        self.allocation = allocation
        self.motor_commands = allocation.speeds
        for i in range(3):
            saturated[i] = saturated[i] or allocation.cut[i]
