"""
Euler's rotational equations and the one RK4 step of a rigid body, free of ROS and numba.

Units: angular velocity ``omega`` in rad/s (body frame, x forward, y left, z up),
inertia in kg m^2, torque in N m, time in s, energy in J, angular momentum in N m s.
Quaternions are [x, y, z, w], body relative to world (:mod:`.quaternion`).

:func:`step_body` is the plant's RK4 step, written once: omega, the attitude
quaternion and every model that is on (the full inertia tensor, the actuator lag),
one body, plain floats. The interpreted path (:class:`~..sim.simulator.Simulator`,
:func:`rk4_step`, :func:`rk4_step_attitude`) calls it as it is; :mod:`.compiled` compiles the
very same function with numba and runs it over N bodies, so a batch gives the bits
of N single bodies. Its arithmetic is ``+ - * /`` only, in a fixed order, which
CPython and LLVM round alike (no ``**``, no fused multiply-add).

The rest of the module is the formulas around the step (the energy, the momentum,
the angular acceleration) for one body or, with numpy arrays of shape (N, 3), for N.
"""

import math
from typing import NamedTuple

import numpy as np

from . import quaternion

__all__ = [
    'InertiaTensor',
    'PrincipalInertia',
    'angular_acceleration',
    'angular_acceleration_model',
    'angular_momentum',
    'angular_momentum_tensor',
    'euler_rates',
    'is_finite',
    'kinetic_energy',
    'kinetic_energy_tensor',
    'principal',
    'rk4_step',
    'rk4_step_attitude',
    'rotor_rates',
    'rotor_torque',
    'step_body',
]


class PrincipalInertia(NamedTuple):
    """
    Principal moments (kg m^2) and the coupling coefficients of Euler's equations.

    cx = jy - jz, cy = jz - jx, cz = jx - jy. Build it with :meth:`of`; its fields,
    as a plain tuple, are the ``inertia`` argument of :func:`step_body`.
    """

    jx: float
    jy: float
    jz: float
    cx: float
    cy: float
    cz: float

    @classmethod
    def of(cls, inertia):
        """Return the model of principal moments [J_x, J_y, J_z] in kg m^2."""
        jx, jy, jz = (float(v) for v in inertia)
        return cls(jx, jy, jz, jy - jz, jz - jx, jx - jy)

    @classmethod
    def batch(cls, inertia):
        """Return the models of N bodies, inertia (N, 3) kg m^2: each field an (N,) array."""
        jx, jy, jz = _batch_columns('inertia', inertia)
        return cls(jx, jy, jz, jy - jz, jz - jx, jx - jy)


def principal(inertia):
    """Return (jx, jy, jz, cx, cy, cz) of principal moments [J_x, J_y, J_z] (kg m^2)."""
    jx, jy, jz = inertia
    return (jx, jy, jz, jy - jz, jz - jx, jx - jy)


class InertiaTensor(NamedTuple):
    """
    A symmetric inertia tensor J (kg m^2) and its LDL^T factorisation, made once.

    jxx, jyy, jzz are the diagonal (the ``inertia`` parameter), jxy, jxz, jyz the
    off-diagonal elements (``inertia_products``): the tensor's own entries, so
    J = [[jxx, jxy, jxz], [jxy, jyy, jyz], [jxz, jyz, jzz]] (not the product
    integrals of x y dm, which enter the tensor with a minus sign). J = L D L^T
    with L unit lower triangular (below the diagonal lyx, lzx, lzy) and
    D = diag(dx, dy, dz). :meth:`of` computes, in this order::

        dx  = jxx
        lyx = jxy / dx
        lzx = jxz / dx
        dy  = jyy - lyx * jxy
        ezy = jyz - lzx * jxy
        lzy = ezy / dy
        dz  = (jzz - lzx * jxz) - lzy * ezy

    J is positive definite exactly when dx, dy and dz are > 0 (Sylvester); :meth:`of`
    raises ValueError otherwise. Every step solves against this factor
    (:func:`euler_rates`); J is never inverted. Its fields, as a plain tuple, are the
    ``tensor`` argument of :func:`step_body`.
    """

    jxx: float
    jyy: float
    jzz: float
    jxy: float
    jxz: float
    jyz: float
    dx: float
    dy: float
    dz: float
    lyx: float
    lzx: float
    lzy: float

    @classmethod
    def of(cls, inertia, products):
        """Factorise J from its diagonal [J_xx, J_yy, J_zz] and [J_xy, J_xz, J_yz] (kg m^2)."""
        jxx, jyy, jzz = (float(v) for v in inertia)
        jxy, jxz, jyz = (float(v) for v in products)
        dx = jxx
        if not dx > 0.0:
            raise ValueError(f'inertia tensor not positive definite: pivot d_x = {dx!r}')
        lyx = jxy / dx
        lzx = jxz / dx
        dy = jyy - lyx * jxy
        if not dy > 0.0:
            raise ValueError(f'inertia tensor not positive definite: pivot d_y = {dy!r}')
        ezy = jyz - lzx * jxy
        lzy = ezy / dy
        dz = jzz - lzx * jxz - lzy * ezy
        if not dz > 0.0:
            raise ValueError(f'inertia tensor not positive definite: pivot d_z = {dz!r}')
        return cls(jxx, jyy, jzz, jxy, jxz, jyz, dx, dy, dz, lyx, lzx, lzy)

    @classmethod
    def batch(cls, inertia, products):
        """
        Factorise N tensors, inertia and products (N, 3) or (3,) kg m^2: fields (N,) arrays.

        The operations of :meth:`of`, in its order, element by element (numpy's
        IEEE arithmetic), so body i's fields are bit for bit ``of(inertia[i],
        products[i])``'s. ValueError names the first body and pivot that is not > 0.
        """
        shape = np.broadcast_shapes(np.shape(inertia), np.shape(products))
        jxx, jyy, jzz = _batch_columns('inertia', np.broadcast_to(inertia, shape))
        jxy, jxz, jyz = _batch_columns('inertia_products', np.broadcast_to(products, shape))
        with np.errstate(all='ignore'):
            dx = jxx
            lyx = jxy / dx
            lzx = jxz / dx
            dy = jyy - lyx * jxy
            ezy = jyz - lzx * jxy
            lzy = ezy / dy
            dz = jzz - lzx * jxz - lzy * ezy
        for name, pivot in (('d_x', dx), ('d_y', dy), ('d_z', dz)):
            bad = np.flatnonzero(~(pivot > 0.0))
            if bad.size:
                raise ValueError(f'inertia tensor of body {bad[0]} not positive definite: '
                                 f'pivot {name} = {pivot[bad[0]]!r}')
        return cls(jxx, jyy, jzz, jxy, jxz, jyz, dx, dy, dz, lyx, lzx, lzy)

    def matrix(self):
        """Return J as 3 rows of 3 floats, kg m^2."""
        return ((self.jxx, self.jxy, self.jxz),
                (self.jxy, self.jyy, self.jyz),
                (self.jxz, self.jyz, self.jzz))


def _batch_columns(name, value):
    """Return the 3 columns of (N, 3) (or (3,)) values as C-contiguous (N,) float arrays."""
    array = np.asarray(value, dtype=float)
    if array.shape[-1:] != (3,) or array.ndim > 2:
        raise ValueError(f'{name} must have shape (N, 3) or (3,), got {array.shape}')
    return tuple(np.ascontiguousarray(c) for c in np.atleast_2d(array).T)


# The one RK4 step --------------------------------------------------------------------

def euler_rates(wx, wy, wz, tx, ty, tz, inertia, tensor):
    """
    Return omega' (rad/s^2) under torque t (N m): Euler's equations, the study's eq. (1).

    tensor None: principal axes, inertia = (jx, jy, jz, cx, cy, cz) (:func:`principal`),
    a_x = (t_x + cx w_y w_z) / j_x and cyclically. Otherwise tensor is the 12 fields of
    an :class:`InertiaTensor` and J omega' = tau - omega x (J omega) is solved against
    its factor, in this order::

        hx = (jxx * wx + jxy * wy) + jxz * wz          # h = J omega, row by row
        hy = (jxy * wx + jyy * wy) + jyz * wz
        hz = (jxz * wx + jyz * wy) + jzz * wz
        rx = tx - (wy * hz - wz * hy)                  # r = tau - omega x h
        ry = ty - (wz * hx - wx * hz)
        rz = tz - (wx * hy - wy * hx)
        ry = ry - lyx * rx                             # L y = r (y_x = r_x)
        rz = (rz - lzx * rx) - lzy * ry
        az = rz / dz                                   # D z = y, then L^T a = z
        ay = ry / dy - lzy * az
        ax = (rx / dx - lyx * ay) - lzx * az

    The components may be floats or numpy arrays of one shape.
    """
    if tensor is None:
        jx, jy, jz, cx, cy, cz = inertia
        return ((tx + cx * wy * wz) / jx,
                (ty + cy * wz * wx) / jy,
                (tz + cz * wx * wy) / jz)
    jxx, jyy, jzz, jxy, jxz, jyz, dx, dy, dz, lyx, lzx, lzy = tensor
    hx = jxx * wx + jxy * wy + jxz * wz
    hy = jxy * wx + jyy * wy + jyz * wz
    hz = jxz * wx + jyz * wy + jzz * wz
    rx = tx - (wy * hz - wz * hy)
    ry = ty - (wz * hx - wx * hz)
    rz = tz - (wx * hy - wy * hx)
    ry = ry - lyx * rx
    rz = rz - lzx * rx - lzy * ry
    az = rz / dz
    ay = ry / dy - lzy * az
    ax = rx / dx - lyx * ay - lzx * az
    return ax, ay, az


def rotor_rates(speeds, commands, time_constants):
    """Return each rotor's w' = (w_c - w) / T (rad/s^2) of 4 speeds towards 4 commands."""
    w1, w2, w3, w4 = speeds
    c1, c2, c3, c4 = commands
    t1, t2, t3, t4 = time_constants
    return ((c1 - w1) / t1, (c2 - w2) / t2, (c3 - w3) / t3, (c4 - w4) / t4)


def rotor_torque(wx, wy, wz, speeds, mixer, gyroscopic):
    """
    Return the torque (N m) of 4 rotors at speeds w (rad/s) on a body turning at omega.

    mixer: rows (b_x, b_y, b_z) of 4 coefficients each, rotor i's torque per w_i^2
    (N m s^2): sum_i b_i w_i^2, in rotor order. gyroscopic: J_r s_i per rotor (kg m^2,
    s_i = +1 for a rotor spinning counter-clockwise seen from above): the rotors' angular
    momentum is h_r = (sum_i J_r s_i w_i) z, and its torque on the body -omega x h_r.
    """
    w1, w2, w3, w4 = speeds
    q1, q2, q3, q4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    bx, by, bz = mixer
    g1, g2, g3, g4 = gyroscopic
    spin = g1 * w1 + g2 * w2 + g3 * w3 + g4 * w4
    return ((bx[0] * q1 + bx[1] * q2 + bx[2] * q3 + bx[3] * q4) - spin * wy,
            (by[0] * q1 + by[1] * q2 + by[2] * q3 + by[3] * q4) + spin * wx,
            bz[0] * q1 + bz[1] * q2 + bz[2] * q3 + bz[3] * q4)


def _stage_rotors(wx, wy, wz, speeds, model):
    """
    Return (rotor rates, torque on the body (N m)) at one RK4 stage of the rotors.

    wx, wy, wz: the stage's rates (rad/s); speeds: the stage's 4 rotor speeds (rad/s);
    model: (commands, time_constants, mixer, gyroscopic, d), the rotors argument of
    :func:`step_body` after its speeds.
    """
    commands, time_constants, mixer, gyroscopic, d = model
    tx, ty, tz = rotor_torque(wx, wy, wz, speeds, mixer, gyroscopic)
    return (rotor_rates(speeds, commands, time_constants),
            (tx + d[0], ty + d[1], tz + d[2]))


def _advance4(values, rates, step):
    """Return values + step * rates for 4 values (an RK4 stage of the rotor speeds)."""
    return (values[0] + step * rates[0], values[1] + step * rates[1],
            values[2] + step * rates[2], values[3] + step * rates[3])


def step_body(omega, q, torques, h, inertia, tensor, lag, rotors):
    """
    Advance one body by one classical RK4 step of h s; return (omega, q, lag, rotors).

    The study's equations (5)-(9) for the state (omega, q, tau_a), each part there only
    when its model is on:

    * omega (3 floats, rad/s) under :func:`euler_rates` with ``inertia`` (the 6 values
      of :func:`principal`) or ``tensor`` (the 12 fields of an :class:`InertiaTensor`,
      None for principal axes);
    * q (4 floats [x, y, z, w], or None for no attitude) under q' = 0.5 q (x) (0, omega)
      (:func:`.quaternion.rate`), from omega's own stage values; returned not
      normalised (None when q is None);
    * the actuator lag, ``lag`` = (u_x, u_y, u_z, T, d_x, d_y, d_z), or None: the applied
      torque tau_a = u (N m) follows tau_a' = (s - tau_a) / T (T in s) towards the
      command s, and the torque on the body is tau_a + d, d (N m) held and not lagged;
      tau_a is returned (None when lag is None). Without the lag the torque on the body
      is s itself.

    torques: (torque_start, torque_mid, torque_end), 3 floats each (N m), s at t, t + h/2
    and t + h; a zero-order hold passes one triple three times. The stages, per axis::

        a1 = f(w);             w2 = w + (h/2) a1;  a2 = f(w2);  w3 = w + (h/2) a2
        a3 = f(w3);            w4 = w + h a3;      a4 = f(w4)
        w' = w + (h/6) (((a1 + 2 a2) + 2 a3) + a4)

    with h/2 = 0.5 * h and h/6 = h / 6.0 taken once and 2 a as 2.0 * a; with the lag,
    g_k = (s_k - u_k) / T (a division) and u_k advance the same way beside w_k, and f
    takes u_k + d; the rotor speeds advance the same way. The quaternion's stages b_k are
    taken at (q + c b_{k-1}, w_k).
    """
    wx, wy, wz = omega
    torque_start, torque_mid, torque_end = torques
    half = 0.5 * h
    if rotors is not None:
        r1, commands, time_constants, mixer, gyroscopic, disturbance = rotors
        model = (commands, time_constants, mixer, gyroscopic, disturbance)
        k1, (tx, ty, tz) = _stage_rotors(wx, wy, wz, r1, model)
    elif lag is None:
        tx, ty, tz = torque_start
    else:
        ux, uy, uz, time_constant, dx, dy, dz = lag
        sx, sy, sz = torque_start
        g1x = (sx - ux) / time_constant
        g1y = (sy - uy) / time_constant
        g1z = (sz - uz) / time_constant
        tx, ty, tz = ux + dx, uy + dy, uz + dz
    a1x, a1y, a1z = euler_rates(wx, wy, wz, tx, ty, tz, inertia, tensor)
    w2x, w2y, w2z = wx + half * a1x, wy + half * a1y, wz + half * a1z
    if rotors is not None:
        r2 = _advance4(r1, k1, half)
        k2, (tx, ty, tz) = _stage_rotors(w2x, w2y, w2z, r2, model)
    elif lag is None:
        tx, ty, tz = torque_mid
    else:
        sx, sy, sz = torque_mid
        u2x, u2y, u2z = ux + half * g1x, uy + half * g1y, uz + half * g1z
        g2x = (sx - u2x) / time_constant
        g2y = (sy - u2y) / time_constant
        g2z = (sz - u2z) / time_constant
        tx, ty, tz = u2x + dx, u2y + dy, u2z + dz
    a2x, a2y, a2z = euler_rates(w2x, w2y, w2z, tx, ty, tz, inertia, tensor)
    w3x, w3y, w3z = wx + half * a2x, wy + half * a2y, wz + half * a2z
    if rotors is not None:
        r3 = _advance4(r1, k2, half)
        k3, (tx, ty, tz) = _stage_rotors(w3x, w3y, w3z, r3, model)
    elif lag is not None:
        u3x, u3y, u3z = ux + half * g2x, uy + half * g2y, uz + half * g2z
        g3x = (sx - u3x) / time_constant
        g3y = (sy - u3y) / time_constant
        g3z = (sz - u3z) / time_constant
        tx, ty, tz = u3x + dx, u3y + dy, u3z + dz
    a3x, a3y, a3z = euler_rates(w3x, w3y, w3z, tx, ty, tz, inertia, tensor)
    w4x, w4y, w4z = wx + h * a3x, wy + h * a3y, wz + h * a3z
    if rotors is not None:
        r4 = _advance4(r1, k3, h)
        k4, (tx, ty, tz) = _stage_rotors(w4x, w4y, w4z, r4, model)
    elif lag is None:
        tx, ty, tz = torque_end
    else:
        sx, sy, sz = torque_end
        u4x, u4y, u4z = ux + h * g3x, uy + h * g3y, uz + h * g3z
        g4x = (sx - u4x) / time_constant
        g4y = (sy - u4y) / time_constant
        g4z = (sz - u4z) / time_constant
        tx, ty, tz = u4x + dx, u4y + dy, u4z + dz
    a4x, a4y, a4z = euler_rates(w4x, w4y, w4z, tx, ty, tz, inertia, tensor)
    sixth = h / 6.0
    new_omega = (wx + sixth * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
                 wy + sixth * (a1y + 2.0 * a2y + 2.0 * a3y + a4y),
                 wz + sixth * (a1z + 2.0 * a2z + 2.0 * a3z + a4z))
    # An off model's result is its own None argument: a compiled step then has no value
    # that is None on some paths only (numba removes the branch of a None argument).
    if q is None:
        new_q = q
    else:
        qx, qy, qz, qw = q
        b1x, b1y, b1z, b1w = quaternion.rate(qx, qy, qz, qw, wx, wy, wz)
        b2x, b2y, b2z, b2w = quaternion.rate(qx + half * b1x, qy + half * b1y,
                                             qz + half * b1z, qw + half * b1w, w2x, w2y, w2z)
        b3x, b3y, b3z, b3w = quaternion.rate(qx + half * b2x, qy + half * b2y,
                                             qz + half * b2z, qw + half * b2w, w3x, w3y, w3z)
        b4x, b4y, b4z, b4w = quaternion.rate(qx + h * b3x, qy + h * b3y, qz + h * b3z,
                                             qw + h * b3w, w4x, w4y, w4z)
        new_q = (qx + sixth * (b1x + 2.0 * b2x + 2.0 * b3x + b4x),
                 qy + sixth * (b1y + 2.0 * b2y + 2.0 * b3y + b4y),
                 qz + sixth * (b1z + 2.0 * b2z + 2.0 * b3z + b4z),
                 qw + sixth * (b1w + 2.0 * b2w + 2.0 * b3w + b4w))
    if lag is None:
        new_lag = lag
    else:
        new_lag = (ux + sixth * (g1x + 2.0 * g2x + 2.0 * g3x + g4x),
                   uy + sixth * (g1y + 2.0 * g2y + 2.0 * g3y + g4y),
                   uz + sixth * (g1z + 2.0 * g2z + 2.0 * g3z + g4z), time_constant, dx, dy, dz)
    if rotors is None:
        new_rotors = rotors
    else:
        new_rotors = ((r1[0] + sixth * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
                       r1[1] + sixth * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
                       r1[2] + sixth * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
                       r1[3] + sixth * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])),
                      commands, time_constants, mixer, gyroscopic, disturbance)
    return new_omega, new_q, new_lag, new_rotors


# The step for one body, by model ------------------------------------------------------

def rk4_step(omega, inertia, torque, h):
    """
    Advance omega (rad/s) by one RK4 step of h seconds, torque (N m) held over the step.

    inertia: principal moments [J_x, J_y, J_z] (kg m^2). This is the zero-order-hold
    model the node uses: the torque is constant for the whole step.
    """
    jx, jy, jz = inertia
    return step_body(omega, None, (torque, torque, torque), h,
                     (jx, jy, jz, jy - jz, jz - jx, jx - jy), None, None, None)[0]


def rk4_step_attitude(omega, orientation, inertia, torque, h):
    """
    Advance omega (rad/s) and the attitude quaternion by one zero-order-hold RK4 step.

    orientation is [x, y, z, w], the body frame's rotation relative to the world frame;
    it is advanced in the same RK4 step as omega and renormalised after it. Returns
    (omega, orientation); omega is exactly what :func:`rk4_step` gives.
    """
    jx, jy, jz = inertia
    new_omega, q, _, _ = step_body(omega, orientation, (torque, torque, torque), h,
                                   (jx, jy, jz, jy - jz, jz - jx, jx - jy), None, None, None)
    return new_omega, quaternion.normalize(*q)


def _models(model):
    """Return (inertia, tensor) arguments of step_body for a PrincipalInertia or InertiaTensor."""
    if isinstance(model, InertiaTensor):
        return None, tuple(model)
    if isinstance(model, PrincipalInertia):
        return tuple(model), None
    raise ValueError('model must be an InertiaTensor or a PrincipalInertia')


# What a state gives: acceleration, energy, momentum ------------------------------------

def _columns(value):
    """Split an array of shape (..., 3) into its 3 axis components."""
    array = np.asarray(value, dtype=float)
    if array.shape[-1:] != (3,):
        raise ValueError(f'expected 3 components on the last axis, got shape {array.shape}')
    return array[..., 0], array[..., 1], array[..., 2]


def _is_batch(*values):
    for v in values:
        if isinstance(v, np.ndarray) and v.ndim > 1:
            return True
    return False


def _stack(components):
    return np.stack(np.broadcast_arrays(*components), axis=-1)


def angular_acceleration(omega, inertia, torque):
    """
    Return d(omega)/dt in rad/s^2 from Euler's equations (study eq. 1), principal axes.

    One body (3 values each), or N bodies as arrays (N, 3) (any may be (3,)).
    """
    if _is_batch(omega, inertia, torque):
        jx, jy, jz = _columns(inertia)
        return _stack(euler_rates(*_columns(omega), *_columns(torque),
                                  (jx, jy, jz, jy - jz, jz - jx, jx - jy), None))
    wx, wy, wz = omega
    tx, ty, tz = torque
    return euler_rates(wx, wy, wz, tx, ty, tz, principal(inertia), None)


def angular_acceleration_model(omega, model, torque):
    """Return d(omega)/dt in rad/s^2 for one body under the model's Euler equations."""
    inertia, tensor = _models(model)
    wx, wy, wz = omega
    tx, ty, tz = torque
    return euler_rates(wx, wy, wz, tx, ty, tz, inertia, tensor)


def energy(wx, wy, wz, inertia, tensor):
    """
    Return the kinetic energy in J of omega (rad/s) about principal axes or a tensor.

    0.5 (j_x w_x^2 + j_y w_y^2 + j_z w_z^2) with inertia's first three values, or with
    tensor (an :class:`InertiaTensor`'s fields) 0.5 omega . (J omega).
    """
    if tensor is None:
        jx, jy, jz = inertia[0], inertia[1], inertia[2]
        return 0.5 * (jx * wx * wx + jy * wy * wy + jz * wz * wz)
    hx, hy, hz = momentum(wx, wy, wz, tensor)
    return 0.5 * (wx * hx + wy * hy + wz * hz)


def momentum(wx, wy, wz, tensor):
    """Return J omega (N m s) for a full tensor's fields, row by row as in euler_rates."""
    jxx, jyy, jzz = tensor[0], tensor[1], tensor[2]
    jxy, jxz, jyz = tensor[3], tensor[4], tensor[5]
    return (jxx * wx + jxy * wy + jxz * wz,
            jxy * wx + jyy * wy + jyz * wz,
            jxz * wx + jyz * wy + jzz * wz)


def kinetic_energy(omega, inertia):
    """Rotational kinetic energy 0.5 * sum(J_i * omega_i^2) in J; one body or arrays (N, 3)."""
    if _is_batch(omega, inertia):
        return energy(*_columns(omega), _columns(inertia), None)
    wx, wy, wz = omega
    return energy(wx, wy, wz, inertia, None)


def kinetic_energy_tensor(omega, tensor):
    """Return the kinetic energy 0.5 omega . (J omega) in J for a full tensor."""
    wx, wy, wz = omega
    return energy(wx, wy, wz, None, tensor)


def angular_momentum(omega, inertia):
    """Body-frame angular momentum J * omega in N m s (kg m^2 rad/s), principal axes."""
    if _is_batch(omega, inertia):
        return np.asarray(omega, dtype=float) * np.asarray(inertia, dtype=float)
    wx, wy, wz = omega
    jx, jy, jz = inertia
    return (jx * wx, jy * wy, jz * wz)


def angular_momentum_tensor(omega, tensor):
    """Return the body-frame angular momentum J omega in N m s for a full tensor."""
    wx, wy, wz = omega
    return momentum(wx, wy, wz, tensor)


def is_finite(vector):
    """Return True when every component is a finite number."""
    return all(math.isfinite(v) for v in vector)
