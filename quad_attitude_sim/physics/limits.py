"""
Per-axis limits of the plant: torque saturation and the rate clamp, one rule for all paths.

A value is limited to [-bound, +bound] by comparisons only, so NaN stays NaN (a diverged
state stays visible downstream) and an infinite bound is no limit, to the bit. The
interpreted path calls these functions as they are; the compiled kernels compile them.
"""

import numpy as np

__all__ = ['clamp', 'clip']


def clip(value, bound):
    """Return value limited to [-bound, +bound] (bound >= 0); NaN stays NaN."""
    if value > bound:
        return bound
    if value < -bound:
        return -bound
    return value


def clamp(vector, limit):
    """
    Clamp each axis of vector to [-limit_i, +limit_i]: 3 values, or arrays (..., 3).

    Used for torque saturation (limit = max_torque, N m) and for the rate clamp
    applied after each step (limit = max_angular_velocity, rad/s). limit is 3
    values, or None for no clamp. NaN stays NaN. One body gives a tuple.
    """
    if limit is None:
        return vector if _is_array(vector) else tuple(vector)
    if _is_array(vector) or _is_array(limit):
        bound = np.asarray(limit, dtype=float)
        # np.clip's rule is clip's: the value or the bound, NaN kept.
        return np.clip(vector, -bound, bound)
    vx, vy, vz = vector
    lx, ly, lz = limit
    return (clip(vx, lx), clip(vy, ly), clip(vz, lz))


def _is_array(value):
    return isinstance(value, np.ndarray) and value.ndim > 1
