"""
The reference cascade's gains of one vehicle, read from the campaign kernel's rows.

Free of ROS. A module of its own so that the kernel (:mod:`.batch`) and its passes
(:mod:`.rotor_loop`) share the one reader without importing each other.

Rows (24, N): attitude_gain, rate_gain, rate_integral_gain, rate_derivative_gain,
integral_limit, max_rate_setpoint, max_torque, inertia (3 rows each, the controller's).
"""

from ..physics import compiled

__all__ = ['gains_of']


def gains_of(gains, i):
    """Return vehicle i's controller gains from rows (24, N), as control_law takes them."""
    return ((gains[0, i], gains[1, i], gains[2, i]), (gains[3, i], gains[4, i], gains[5, i]),
            (gains[6, i], gains[7, i], gains[8, i]), (gains[9, i], gains[10, i], gains[11, i]),
            (gains[12, i], gains[13, i], gains[14, i]),
            (gains[15, i], gains[16, i], gains[17, i]),
            (gains[18, i], gains[19, i], gains[20, i]),
            (gains[21, i], gains[22, i], gains[23, i]))


compiled.jitable(gains_of)
