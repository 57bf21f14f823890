"""
Unit quaternions [x, y, z, w] for attitudes: the product, the rate, the norm, the error.

The one home of quaternion arithmetic in the package. q is the rotation of the body
frame relative to the world frame (body to world), Hamilton product, scalar last (as in
geometry_msgs/Quaternion), and q' = 0.5 q (x) (0, omega) with omega in the body frame.
Euler angles are REP 103's roll, pitch, yaw about the fixed x, y, z axes (the same as
intrinsic z-y'-x'': q = q_z(yaw) q_y(pitch) q_x(roll)), in rad.

Each function takes one quaternion as 4 floats. :func:`multiply`, :func:`conjugate`,
:func:`rotate` and :func:`rotate_inverse` also take 4 numpy arrays (one per component),
so a batch runs the same operations element by element; :func:`multiply_arrays` is the
product of (..., 4) arrays. The functions used by the compiled kernel (:func:`rate`,
:func:`normalize`, :func:`multiply`, :func:`conjugate`, :func:`error_vector`,
:func:`shortest`, :func:`rotation_scale`, :func:`rotation_vector`, :func:`rotate`,
:func:`rotate_inverse`) use only ``+ - * /``, ``math.sqrt``,
``math.atan2`` and :func:`.primitives.hypot4`, so they give the same bits compiled.
"""

import math

import numpy as np

from .primitives import hypot4

__all__ = ['IDENTITY', 'conjugate', 'error_vector', 'from_euler', 'multiply', 'multiply_arrays',
           'normalize', 'normalize_quaternion', 'rate', 'rotate', 'rotate_inverse',
           'rotation_angle', 'rotation_scale', 'rotation_vector', 'shortest', 'to_euler',
           'to_euler_array']

IDENTITY = (0.0, 0.0, 0.0, 1.0)


def multiply(a, b):
    """Return the Hamilton product a (x) b of two quaternions [x, y, z, w]."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def multiply_arrays(a, b):
    """Return the Hamilton products of quaternion arrays a, b of shape (..., 4)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.stack(multiply(np.moveaxis(a, -1, 0), np.moveaxis(b, -1, 0)), axis=-1)


def conjugate(q):
    """Return the conjugate [-x, -y, -z, w]: the inverse rotation of a unit quaternion."""
    x, y, z, w = q
    return (-x, -y, -z, w)


def rate(qx, qy, qz, qw, wx, wy, wz):
    """Return q' = 0.5 q (x) (0, omega) for q = [x, y, z, w] and omega (rad/s, body frame)."""
    return (0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy + qz * wx - qx * wz),
            0.5 * (qw * wz + qx * wy - qy * wx),
            -0.5 * (qx * wx + qy * wy + qz * wz))


def normalize(qx, qy, qz, qw):
    """Return q = [x, y, z, w] scaled to unit length; NaNs if q is zero or not finite."""
    norm = hypot4(qx, qy, qz, qw)
    if not 0.0 < norm < math.inf:
        return (math.nan, math.nan, math.nan, math.nan)
    return (qx / norm, qy / norm, qz / norm, qw / norm)


def normalize_quaternion(q):
    """Return q = [x, y, z, w] (a sequence) scaled to unit length: :func:`normalize`."""
    x, y, z, w = q
    return normalize(x, y, z, w)


def rotate(q, v):
    """
    Return R(q) v: the body-frame vector v expressed in the world frame (q body to world).

    v' = q (x) (0, v) (x) q^*, as t = 2 (vec(q) x v), v' = v + w t + vec(q) x t.
    """
    x, y, z, w = q
    vx, vy, vz = v
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


def rotate_inverse(q, v):
    """Return R(q)^T v: the world-frame vector v expressed in the body frame."""
    x, y, z, w = q
    return rotate((-x, -y, -z, w), v)


def error_vector(q, setpoint):
    """
    Return e = 2 sign(w_e) vec(q_e), q_e = setpoint^* (x) q: the rotation from setpoint to q.

    sign(w_e) is +1 at 0, so e is the shorter of the two rotations; |e| = 2 sin(angle / 2)
    <= 2, and e is the rotation vector in rad to second order in the angle.
    """
    ex, ey, ez, ew = multiply(conjugate(setpoint), q)
    sign = -2.0 if ew < 0.0 else 2.0
    return (sign * ex, sign * ey, sign * ez)


def shortest(q):
    """
    Return q or -q, whichever has w >= 0: the same rotation, turning by at most pi.

    At exactly pi (w = 0) q itself is returned.
    """
    x, y, z, w = q
    if w < 0.0:
        return (-x, -y, -z, -w)
    return (x, y, z, w)


def rotation_scale(q):
    """
    Return angle / |vec(q)| for a unit q = [x, y, z, w] with w >= 0, 0 when vec(q) is zero.

    vec(q) times it is q's rotation vector (rad); the angle is 2 atan2(|vec(q)|, w).
    """
    x, y, z, w = q
    s = math.sqrt(x * x + y * y + z * z)
    if s == 0.0:
        return 0.0
    return 2.0 * math.atan2(s, w) / s


def rotation_vector(q):
    """Return the rotation vector (axis times angle, rad) of the shortest rotation of q."""
    x, y, z, w = shortest(q)
    scale = rotation_scale((x, y, z, w))
    if scale == 0.0:
        return (0.0, 0.0, 0.0)
    return (scale * x, scale * y, scale * z)


def rotation_angle(a, b):
    """Return the angle in rad, in [0, pi], of the shortest rotation from attitude a to b."""
    x, y, z, w = multiply(conjugate(a), b)
    return 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))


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
