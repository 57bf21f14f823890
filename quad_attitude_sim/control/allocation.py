"""
Control allocation: a torque and a collective thrust into 4 rotor speeds, free of ROS.

The allocation works in u_i = w_i^2 ((rad/s)^2), in which the rotors' map is linear:
(T, tau) = A u with A = [k_f (1, 1, 1, 1); B] (:mod:`..sim.mixer`, healthy motors), and
the speed limits are the box u_min = w_min^2 <= u_i <= u_max = w_max^2. When the exact
inverse u = M (T, tau), M = A^-1, lies in that box (the demand is inside the rotors'
polytope) it is the allocation. Otherwise the rule is PX4's sequential desaturation with
airmode off (``ControlAllocationSequentialDesaturation::mixAirmodeDisabled`` and
``mixYaw``); PX4 runs it on every demand, which also cuts a roll and pitch mix that
only the yaw brings back inside the box, so the exact inverse is taken first here:

1. mix thrust, roll and pitch without yaw: u = M_T T + M_x tau_x + M_y tau_y;
2. lower the collective thrust where that unsaturates the rotors, never raise it: move
   u along -M_T by the desaturation gain, and only when that gain lowers the thrust;
3. then move along M_x (roll), then along M_y (pitch), each by its desaturation gain,
   which scales that axis down until the rotors fit (roll and pitch are kept over yaw);
4. add yaw, u += M_z tau_z, and move along M_z by its desaturation gain with u_max
   raised by 15 % of the range (yaw is given up first, but keeps some response at full
   thrust), roll and pitch untouched;
5. lower the thrust again, never raising it; last, clip u to [u_min, u_max].

The desaturation gain of a direction v (PX4's ``computeDesaturationGain``): for every
rotor outside its limits, k = (limit - u_i) / v_i; the gain is k_min + k_max of those
(each taken with 0), skipping rotors with |v_i| < 0.2 max|v| (weak effectiveness), and
each move is applied as that gain, then half the gain computed again
(``desaturateActuators``). The speeds are w_i = sqrt(u_i).

The arithmetic is :func:`allocate` and its helpers, on plain floats and 4-tuples
(``+ - * /`` and ``math.sqrt``), which :class:`Allocator` calls as they are and the
campaign kernel compiles, so a compiled allocation has the bits of the interpreted one.

Units: N (thrust), N m (torque), rad/s (speeds).
"""

import math
from typing import NamedTuple

__all__ = ['Allocation', 'Allocator', 'allocate']

# The yaw move's headroom above u_max, as a fraction of the range (PX4's mixYaw).
YAW_HEADROOM = 0.15
# A rotor whose entry of a direction is below this fraction of the direction's largest
# is not used to desaturate along it (PX4 skips |v_i| < 0.2 of its normalised columns).
WEAK = 0.2


class Allocation(NamedTuple):
    """One allocation: the speeds and what the healthy rotors give at them."""

    speeds: tuple       # 4 rotor speed commands, rad/s, rotors 1 to 4
    thrust: float       # N, the collective thrust at those speeds
    torque: tuple       # N m, the torque at those speeds
    cut: tuple          # per axis (x, y, z): the desaturation changed that torque
    thrust_lowered: bool  # the collective thrust was lowered to desaturate


class Allocator:
    """
    The inverse mixer with PX4's sequential desaturation (airmode off), for 4 rotors.

    rows: (thrust row, b_x, b_y, b_z) of healthy rotors (a :class:`~..sim.mixer.RotorModel`'s
    ``nominal``), 4 values each per w^2; min_speed, max_speed in rad/s.
    """

    def __init__(self, rows, min_speed, max_speed):
        import numpy as np
        self.rows = tuple(tuple(float(v) for v in row) for row in rows)
        inverse = np.linalg.inv(np.array(self.rows))
        # Columns of M: the u that one unit of thrust, tau_x, tau_y, tau_z asks for.
        self.columns = tuple(tuple(float(v) for v in inverse[:, k]) for k in range(4))
        self.low = float(min_speed) * float(min_speed)
        self.high = float(max_speed) * float(max_speed)

    @classmethod
    def of(cls, params):
        """Return the allocator of a parameter set holding the rotor parameters."""
        from ..sim import mixer
        geometry = mixer.geometry(params.rotor_geometry, params.rotor_arm_length,
                                  params.rotor_arm_angles, params.rotor_arm_lengths,
                                  params.rotor_spins)
        rows = mixer.rotor_model(geometry, params.thrust_coefficient,
                                 params.drag_coefficient).nominal
        return cls(rows, params.rotor_min_speed, params.rotor_max_speed)

    def forward(self, u):
        """Return (thrust N, torque N m) of the healthy rotors at u = w^2."""
        return forward(self.rows, u)

    def reach(self, direction, thrust):
        """
        Return the largest t >= 0 with t direction (N m) inside the rotors' polytope at thrust.

        The polytope: the torques the healthy rotors give at collective thrust (N) with
        every u_i in [u_min, u_max]; u(t) = M (thrust, t direction) is linear in t, so t
        is where the first rotor reaches a limit. 0.0 when thrust alone does not fit.
        """
        m_t, m_x, m_y, m_z = self.columns
        dx, dy, dz = direction
        largest = math.inf
        for a, b, c, d in zip(m_t, m_x, m_y, m_z):
            start = thrust * a
            slope = dx * b + dy * c + dz * d
            if start < self.low * (1.0 - 1e-12) or start > self.high * (1.0 + 1e-12):
                return 0.0
            if slope > 0.0:
                largest = min(largest, (self.high - start) / slope)
            elif slope < 0.0:
                largest = min(largest, (self.low - start) / slope)
        return max(largest, 0.0)

    def allocate(self, torque, thrust):
        """
        Return the :class:`Allocation` of torque (3 values, N m) at collective thrust (N).

        Inside the rotors' limits it is the exact inverse: the torque and the thrust come
        back to rounding. Outside them, PX4's sequential desaturation (module docstring).
        """
        speeds, achieved, achieved_torque, cut, lowered = allocate(
            self.rows, self.columns, self.low, self.high, tuple(torque), thrust)
        return Allocation(speeds, achieved, achieved_torque, cut, lowered)


# The arithmetic, on plain floats and 4-tuples (compiled as it is by the campaign kernel) --

def _dot(row, u):
    return row[0] * u[0] + row[1] * u[1] + row[2] * u[2] + row[3] * u[3]


def forward(rows, u):
    """Return (thrust N, torque N m) of rows (thrust row, b_x, b_y, b_z) at u = w^2."""
    t, bx, by, bz = rows
    return (_dot(t, u), (_dot(bx, u), _dot(by, u), _dot(bz, u)))


def _lesser(a, b):
    # Python's min(a, b): a unless b < a.
    return b if b < a else a


def _greater(a, b):
    # Python's max(a, b): a unless b > a.
    return b if b > a else a


def _rotor_gain(k_min, k_max, vi, ui, low, high, weak):
    """Fold one rotor into PX4's desaturation gain: (k_min, k_max)."""
    if abs(vi) < weak:
        return k_min, k_max
    if ui < low:
        k = (low - ui) / vi
        k_min, k_max = _lesser(k_min, k), _greater(k_max, k)
    if ui > high:
        k = (high - ui) / vi
        k_min, k_max = _lesser(k_min, k), _greater(k_max, k)
    return k_min, k_max


def _gain(v, u, low, high):
    """PX4's computeDesaturationGain of direction v at u (limits low, high)."""
    weak = WEAK * _greater(_greater(_greater(abs(v[0]), abs(v[1])), abs(v[2])), abs(v[3]))
    k_min, k_max = _rotor_gain(0.0, 0.0, v[0], u[0], low, high, weak)
    k_min, k_max = _rotor_gain(k_min, k_max, v[1], u[1], low, high, weak)
    k_min, k_max = _rotor_gain(k_min, k_max, v[2], u[2], low, high, weak)
    k_min, k_max = _rotor_gain(k_min, k_max, v[3], u[3], low, high, weak)
    return k_min + k_max


def _move(u, gain, v):
    return (u[0] + gain * v[0], u[1] + gain * v[1], u[2] + gain * v[2], u[3] + gain * v[3])


def _desaturate(u, v, low, high, increase_only):
    """Return (u moved along v as PX4's desaturateActuators, the total gain)."""
    gain = _gain(v, u, low, high)
    if increase_only and gain < 0.0:
        return u, 0.0
    u = _move(u, gain, v)
    again = 0.5 * _gain(v, u, low, high)
    return _move(u, again, v), gain + again


def _clip(x, low, high):
    # Python's min(max(x, low), high).
    return _lesser(_greater(x, low), high)


def _roots(u):
    return (math.sqrt(u[0]), math.sqrt(u[1]), math.sqrt(u[2]), math.sqrt(u[3]))


def allocate(rows, columns, low, high, torque, thrust):
    """
    Return (speeds, thrust, torque, cut, thrust_lowered) of torque (N m) at thrust (N).

    rows: (thrust row, b_x, b_y, b_z) of the healthy rotors; columns: the columns of
    their inverse (:attr:`Allocator.columns`); low, high: w_min^2, w_max^2. The
    :class:`Allocation`'s fields as a tuple (module docstring).
    """
    tx, ty, tz = torque
    m_t, m_x, m_y, m_z = columns
    u = (thrust * m_t[0] + tx * m_x[0] + ty * m_y[0], thrust * m_t[1] + tx * m_x[1] + ty * m_y[1],
         thrust * m_t[2] + tx * m_x[2] + ty * m_y[2], thrust * m_t[3] + tx * m_x[3] + ty * m_y[3])
    exact = _move(u, tz, m_z)
    if (exact[0] >= low and exact[1] >= low and exact[2] >= low and exact[3] >= low
            and exact[0] <= high and exact[1] <= high and exact[2] <= high
            and exact[3] <= high):
        speeds = _roots(exact)
        achieved, achieved_torque = forward(rows, (speeds[0] * speeds[0], speeds[1] * speeds[1],
                                                   speeds[2] * speeds[2], speeds[3] * speeds[3]))
        return speeds, achieved, achieved_torque, (False, False, False), False
    down = (-m_t[0], -m_t[1], -m_t[2], -m_t[3])
    u, lowered = _desaturate(u, down, low, high, True)
    u, roll = _desaturate(u, m_x, low, high, False)
    u, pitch = _desaturate(u, m_y, low, high, False)
    u = _move(u, tz, m_z)
    u, yaw = _desaturate(u, m_z, low, high + YAW_HEADROOM * (high - low), False)
    u, lowered_again = _desaturate(u, down, low, high, True)
    clipped = (_clip(u[0], low, high), _clip(u[1], low, high), _clip(u[2], low, high),
               _clip(u[3], low, high))
    outside = (clipped[0] != u[0] or clipped[1] != u[1] or clipped[2] != u[2]
               or clipped[3] != u[3])
    speeds = _roots(clipped)
    achieved, achieved_torque = forward(rows, (speeds[0] * speeds[0], speeds[1] * speeds[1],
                                               speeds[2] * speeds[2], speeds[3] * speeds[3]))
    cut = (roll != 0.0 or outside, pitch != 0.0 or outside, yaw != 0.0 or outside)
    return speeds, achieved, achieved_torque, cut, lowered != 0.0 or lowered_again != 0.0
