"""
Unit quaternions [x, y, z, w] for attitudes: products, Euler angles, angles; free of ROS.

The convention is the simulator's (:mod:`.rigid_body`): q is the rotation of the
body frame relative to the world frame, Hamilton product, scalar last (as in
geometry_msgs/Quaternion), and q' = 0.5 q (x) (0, omega) with omega in the
body frame. Euler angles are REP 103's roll, pitch, yaw about the fixed x, y, z
axes (the same as intrinsic z-y'-x'': q = q_z(yaw) q_y(pitch) q_x(roll)), in
rad. One body, plain floats; the batch forms take arrays of shape (n, 4).
"""

import math

import numpy as np

from .rigid_body import normalize_quaternion

__all__ = ['conjugate', 'from_euler', 'multiply', 'normalize_quaternion', 'rotation_angle',
           'rotation_vector', 'to_euler', 'to_euler_array']

IDENTITY = (0.0, 0.0, 0.0, 1.0)


def multiply(a, b):
    """Return the Hamilton product a (x) b of two quaternions [x, y, z, w]."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def conjugate(q):
    """Return the conjugate [-x, -y, -z, w]: the inverse rotation of a unit quaternion."""
    x, y, z, w = q
    return (-x, -y, -z, w)


def from_euler(roll, pitch, yaw):
    """Return the unit quaternion of roll, pitch, yaw (rad) about the fixed x, y, z axes."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def to_euler(q):
    """Return (roll, pitch, yaw) in rad of a unit quaternion; pitch in [-pi/2, pi/2]."""
    x, y, z, w = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def to_euler_array(q):
    """Return roll, pitch, yaw (rad) as an (n, 3) array for quaternions of shape (n, 4)."""
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=1)


def rotation_vector(q):
    """
    Return the rotation vector (axis times angle, rad) of the shortest rotation q.

    q and -q are the same rotation; the one with w >= 0 turns by at most pi, so
    that is the one taken (at exactly pi, w = 0, the vector part's direction).
    """
    x, y, z, w = q
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    s = math.sqrt(x * x + y * y + z * z)
    if s == 0.0:
        return (0.0, 0.0, 0.0)
    scale = 2.0 * math.atan2(s, w) / s
    return (scale * x, scale * y, scale * z)


def rotation_angle(a, b):
    """Return the angle in rad, in [0, pi], of the shortest rotation from attitude a to b."""
    x, y, z, w = multiply(conjugate(a), b)
    return 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))
