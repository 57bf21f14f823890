"""
Euler's rotational equations and classical RK4 for a rigid body, free of ROS.

Units: angular velocity ``omega`` in rad/s (body frame, x forward, y left, z up),
principal inertia ``inertia`` in kg m^2, torque in N m, time in s, energy in J,
angular momentum in N m s.

Every function takes either one body or a batch of N bodies:

* one body: any sequence of 3 floats (tuple, list or a numpy array of shape (3,));
  results come back as a tuple of 3 floats. This path never calls numpy, so a
  single step costs a few microseconds rather than numpy's per-call overhead
  on 3-vectors.
* a batch: numpy arrays of shape (N, 3) (any of omega, inertia and torque may be
  (3,) and is broadcast; quaternions (N, 4) or (4,)); results are arrays of
  shape (N, 3) (and (N, 4)).

The non-ideal plant (a full inertia tensor, a first-order actuator lag) has its
single-body functions (:func:`rk4_step_model`, :func:`rk4_step_lagged` and their
helpers) on plain floats, written so that the compiled kernel repeats their arithmetic
exactly; their docstrings give the order of every operation. Their batch forms take
arrays and a model shared by all bodies or one per body (:meth:`InertiaTensor.batch`,
:meth:`PrincipalInertia.batch`), and :func:`simulate` takes the models as keyword
arguments (``inertia_products``, ``actuator_time_constant``, ``actuator_torque0``,
``disturbance``).

Every batch RK4 step (:func:`simulate` on N bodies, :func:`rk4_step`,
:func:`rk4_step_timed`, :func:`rk4_step_attitude`, :func:`rk4_step_model` and
:func:`rk4_step_lagged` on arrays) runs in the one compiled kernel,
:func:`.compiled.rk4_rows`: the component-wise arithmetic of the single-body path, the
same IEEE operations in the same order, so a batch gives bit for bit the numbers of N
single-body runs (tests compare the paths). The kernel is imported on the first batch
call, so importing this module, and stepping one body, never loads numba (simulate
with a model on runs one body in the kernel too).
"""

import math
from typing import NamedTuple

import numpy as np

__all__ = [
    'InertiaTensor',
    'PrincipalInertia',
    'acceleration_and_energy',
    'angular_acceleration',
    'angular_acceleration_model',
    'angular_momentum',
    'angular_momentum_tensor',
    'clamp',
    'is_finite',
    'kinetic_energy',
    'kinetic_energy_tensor',
    'normalize_quaternion',
    'rk4_step',
    'rk4_step_attitude',
    'rk4_step_lagged',
    'rk4_step_model',
    'rk4_step_timed',
    'simulate',
]


# Bodies per chunk of the compiled batch kernel (compiled.CHUNK is this value; it lives
# here so that the tests can name it without importing numba): a multi-step run takes
# every step of one chunk before the next, so the chunk's rows stay in the L2 cache.
_CHUNK = 16384

_ndarray = np.ndarray


def _rhs(wx, wy, wz, jx, jy, jz, tx, ty, tz):
    """Euler's equations, the study's equation (1), one value per axis."""
    return ((tx + (jy - jz) * wy * wz) / jx,
            (ty + (jz - jx) * wz * wx) / jy,
            (tz + (jx - jy) * wx * wy) / jz)


def _quaternion_rate(qx, qy, qz, qw, wx, wy, wz):
    """Return q' = 0.5 q (x) (0, omega) for q = [x, y, z, w], omega in the body frame."""
    return (0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy + qz * wx - qx * wz),
            0.5 * (qw * wz + qx * wy - qy * wx),
            -0.5 * (qx * wx + qy * wy + qz * wz))


def _rk4(wx, wy, wz, jx, jy, jz, torque_start, torque_mid, torque_end, h, q=None):
    """
    Advance one classical RK4 step, the study's equations (5)-(9).

    torque_start, torque_mid and torque_end are the torques (3 values each) at
    t, t + h/2 and t + h; a zero-order hold passes the same triple three times.
    With a quaternion q = [x, y, z, w], it is advanced in the same step from the
    same stage values of omega, and (omega, q) is returned; omega's arithmetic
    is the same either way, so it is bit-identical with or without attitude.

    The omega stages are :func:`_rhs` written out in line, because on one body
    the calls would cost more than the arithmetic; the coupling coefficients
    (J_y - J_z and so on) are the same subtraction at every stage, so they are
    taken once. Same operations in the same order as :func:`_rhs`, so the same
    bits. The quaternion stages go through :func:`_quaternion_rate`.
    """
    cx, cy, cz = jy - jz, jz - jx, jx - jy
    half = 0.5 * h
    tx, ty, tz = torque_start
    a1x = (tx + cx * wy * wz) / jx
    a1y = (ty + cy * wz * wx) / jy
    a1z = (tz + cz * wx * wy) / jz
    w2x, w2y, w2z = wx + half * a1x, wy + half * a1y, wz + half * a1z
    tx, ty, tz = torque_mid
    a2x = (tx + cx * w2y * w2z) / jx
    a2y = (ty + cy * w2z * w2x) / jy
    a2z = (tz + cz * w2x * w2y) / jz
    w3x, w3y, w3z = wx + half * a2x, wy + half * a2y, wz + half * a2z
    a3x = (tx + cx * w3y * w3z) / jx
    a3y = (ty + cy * w3z * w3x) / jy
    a3z = (tz + cz * w3x * w3y) / jz
    w4x, w4y, w4z = wx + h * a3x, wy + h * a3y, wz + h * a3z
    tx, ty, tz = torque_end
    a4x = (tx + cx * w4y * w4z) / jx
    a4y = (ty + cy * w4z * w4x) / jy
    a4z = (tz + cz * w4x * w4y) / jz
    sixth = h / 6.0
    omega = (wx + sixth * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
             wy + sixth * (a1y + 2.0 * a2y + 2.0 * a3y + a4y),
             wz + sixth * (a1z + 2.0 * a2z + 2.0 * a3z + a4z))
    if q is None:
        return omega
    qx, qy, qz, qw = q
    b1 = _quaternion_rate(qx, qy, qz, qw, wx, wy, wz)
    b2 = _quaternion_rate(qx + half * b1[0], qy + half * b1[1], qz + half * b1[2],
                          qw + half * b1[3], w2x, w2y, w2z)
    b3 = _quaternion_rate(qx + half * b2[0], qy + half * b2[1], qz + half * b2[2],
                          qw + half * b2[3], w3x, w3y, w3z)
    b4 = _quaternion_rate(qx + h * b3[0], qy + h * b3[1], qz + h * b3[2],
                          qw + h * b3[3], w4x, w4y, w4z)
    return omega, (qx + sixth * (b1[0] + 2.0 * b2[0] + 2.0 * b3[0] + b4[0]),
                   qy + sixth * (b1[1] + 2.0 * b2[1] + 2.0 * b3[1] + b4[1]),
                   qz + sixth * (b1[2] + 2.0 * b2[2] + 2.0 * b3[2] + b4[2]),
                   qw + sixth * (b1[3] + 2.0 * b2[3] + 2.0 * b3[3] + b4[3]))


def normalize_quaternion(q):
    """Return q = [x, y, z, w] scaled to unit length; NaNs if q is zero or not finite."""
    x, y, z, w = q
    norm = math.hypot(x, y, z, w)
    if not 0.0 < norm < math.inf:
        return (math.nan,) * 4
    return (x / norm, y / norm, z / norm, w / norm)


def rk4_step_attitude(omega, orientation, inertia, torque, h):
    """
    Advance omega (rad/s) and the attitude quaternion by one zero-order-hold RK4 step.

    orientation is [x, y, z, w], the body frame's rotation relative to the world
    frame; it follows q' = 0.5 q (x) (0, omega) in the same RK4 step as omega and
    is renormalised after it. Returns (omega, orientation); omega is exactly
    what :func:`rk4_step` gives. A batch ((N, 3) omega, (N, 4) orientation)
    runs in the compiled kernel and returns arrays.
    """
    if (isinstance(omega, _ndarray) or isinstance(orientation, _ndarray)) and _is_batch(
            omega, orientation, inertia, torque):
        return _batch_step(omega, inertia, torque, torque, torque, h, orientation)
    wx, wy, wz = omega
    jx, jy, jz = inertia
    new_omega, q = _rk4(wx, wy, wz, jx, jy, jz, torque, torque, torque, h, orientation)
    return new_omega, normalize_quaternion(q)


# Plant fidelity: full inertia tensor and actuator lag (one body, plain floats) ------------
#
# These functions are the single-body arithmetic of the non-ideal plant. Like _rk4 they
# work on plain floats, component by component, with no numpy call in the per-step path,
# so that a compiled kernel can repeat them bit for bit: every docstring states the
# operations and their order. Python evaluates ``a + b * c + d * e`` as
# ``(a + (b * c)) + (d * e)``, left to right, and never fuses a multiply and an add.
# With zero products of inertia and no lag the simulator does not come here at all: it
# keeps the ideal plant's own path (_rk4 through rk4_step_attitude), and its bits.


class PrincipalInertia(NamedTuple):
    """
    Principal moments (kg m^2) and the coupling coefficients of Euler's equations.

    cx = jy - jz, cy = jz - jx, cz = jx - jy, taken once (as _rk4 takes them). Build it
    with :meth:`of`.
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
    raises ValueError otherwise. Every step then solves against this factor
    (:func:`_tensor_rhs`); J is never inverted.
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


def _principal_rhs(wx, wy, wz, tx, ty, tz, model):
    """
    Euler's equations about principal axes: the arithmetic of _rk4's stages.

    a_x = (t_x + cx * w_y * w_z) / j_x, and cyclically; (t + (c * w) * w) / j.
    """
    jx, jy, jz, cx, cy, cz = model
    return ((tx + cx * wy * wz) / jx,
            (ty + cy * wz * wx) / jy,
            (tz + cz * wx * wy) / jz)


def _tensor_rhs(wx, wy, wz, tx, ty, tz, model):
    """
    Euler's equations in general form, J omega' = tau - omega x (J omega), one solve.

    model is an :class:`InertiaTensor`. In this order::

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

    and (ax, ay, az) is returned, in rad/s^2.
    """
    jxx, jyy, jzz, jxy, jxz, jyz, dx, dy, dz, lyx, lzx, lzy = model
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


def _model_rhs(model):
    return _tensor_rhs if isinstance(model, InertiaTensor) else _principal_rhs


def _quaternion_rk4(q, w1, w2, w3, w4, h):
    """
    Advance q = [x, y, z, w] by one RK4 step from omega's four stage values.

    The quaternion part of _rk4, the same operations in the same order: b_i =
    _quaternion_rate at (q + c_i b_{i-1}, w_i) with c = h/2, h/2, h, then
    q + (h / 6) (b1 + 2 b2 + 2 b3 + b4), summed left to right. Not normalised.
    """
    half, sixth = 0.5 * h, h / 6.0
    qx, qy, qz, qw = q
    b1 = _quaternion_rate(qx, qy, qz, qw, *w1)
    b2 = _quaternion_rate(qx + half * b1[0], qy + half * b1[1], qz + half * b1[2],
                          qw + half * b1[3], *w2)
    b3 = _quaternion_rate(qx + half * b2[0], qy + half * b2[1], qz + half * b2[2],
                          qw + half * b2[3], *w3)
    b4 = _quaternion_rate(qx + h * b3[0], qy + h * b3[1], qz + h * b3[2],
                          qw + h * b3[3], *w4)
    return (qx + sixth * (b1[0] + 2.0 * b2[0] + 2.0 * b3[0] + b4[0]),
            qy + sixth * (b1[1] + 2.0 * b2[1] + 2.0 * b3[1] + b4[1]),
            qz + sixth * (b1[2] + 2.0 * b2[2] + 2.0 * b3[2] + b4[2]),
            qw + sixth * (b1[3] + 2.0 * b2[3] + 2.0 * b3[3] + b4[3]))


def rk4_step_model(omega, orientation, model, torque, h):
    """
    Advance omega (rad/s) and the attitude by one zero-order-hold RK4 step of h s.

    model: an :class:`InertiaTensor` (the full-inertia plant) or a
    :class:`PrincipalInertia`; torque in N m, held over the step. The stages are
    those of _rk4 with the model's right-hand side (:func:`_tensor_rhs` or
    :func:`_principal_rhs`)::

        a1 = f(w);  w2 = w + (h/2) a1;  a2 = f(w2);  w3 = w + (h/2) a2;  a3 = f(w3)
        w4 = w + h a3;  a4 = f(w4);  w' = w + (h/6) (((a1 + 2 a2) + 2 a3) + a4)

    with h/2 = 0.5 * h and h/6 = h / 6.0 computed once, 2 a as 2.0 * a, and the
    quaternion advanced from the same stage values by :func:`_quaternion_rk4`,
    then renormalised. Returns (omega, orientation). With a PrincipalInertia
    the result is bit for bit :func:`rk4_step_attitude`'s.

    A batch (omega (N, 3), orientation (N, 4), torque (N, 3), any of them
    broadcast; a model shared by all bodies, or one of :meth:`InertiaTensor.batch`
    or :meth:`PrincipalInertia.batch` with a model per body) runs in the
    compiled kernel and returns arrays, bit for bit N single-body steps.
    """
    if isinstance(omega, _ndarray) or isinstance(orientation, _ndarray) or isinstance(
            torque, _ndarray) or isinstance(model[0], _ndarray):
        if _is_batch(omega, orientation, torque) or isinstance(model[0], _ndarray):
            return _batch_model_step(omega, orientation, model, torque, h)
    rhs = _model_rhs(model)
    wx, wy, wz = omega
    tx, ty, tz = torque
    half = 0.5 * h
    a1x, a1y, a1z = rhs(wx, wy, wz, tx, ty, tz, model)
    w2 = (wx + half * a1x, wy + half * a1y, wz + half * a1z)
    a2x, a2y, a2z = rhs(*w2, tx, ty, tz, model)
    w3 = (wx + half * a2x, wy + half * a2y, wz + half * a2z)
    a3x, a3y, a3z = rhs(*w3, tx, ty, tz, model)
    w4 = (wx + h * a3x, wy + h * a3y, wz + h * a3z)
    a4x, a4y, a4z = rhs(*w4, tx, ty, tz, model)
    sixth = h / 6.0
    new_omega = (wx + sixth * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
                 wy + sixth * (a1y + 2.0 * a2y + 2.0 * a3y + a4y),
                 wz + sixth * (a1z + 2.0 * a2z + 2.0 * a3z + a4z))
    q = _quaternion_rk4(orientation, omega, w2, w3, w4, h)
    return new_omega, normalize_quaternion(q)


def rk4_step_lagged(omega, orientation, actuator_torque, model, command, disturbance,
                    time_constant, h):
    """
    Advance omega, the attitude and the lagged actuator torque by one RK4 step of h s.

    The extended state is (omega, tau_a): omega' = f(omega, tau_a + tau_d) by the
    model's Euler equations (:func:`_tensor_rhs` or :func:`_principal_rhs`) and
    tau_a' = (tau_sat - tau_a) / T, with command = tau_sat (N m, already saturated)
    and disturbance = tau_d (N m, not lagged) held over the step, T =
    time_constant > 0 in s. One RK4 step of the whole state, so it stays fourth
    order. Per axis, in this order (u = tau_a, s = tau_sat, d = tau_d)::

        g1 = (s - u) / T;              a1 = f(w, u + d)
        u2 = u + (h/2) g1;             w2 = w + (h/2) a1
        g2 = (s - u2) / T;             a2 = f(w2, u2 + d)
        u3 = u + (h/2) g2;             w3 = w + (h/2) a2
        g3 = (s - u3) / T;             a3 = f(w3, u3 + d)
        u4 = u + h g3;                 w4 = w + h a3
        g4 = (s - u4) / T;             a4 = f(w4, u4 + d)
        w' = w + (h/6) (((a1 + 2 a2) + 2 a3) + a4)
        u' = u + (h/6) (((g1 + 2 g2) + 2 g3) + g4)

    (a division by T, never a multiplication by 1/T; h/2 = 0.5 * h and h/6 =
    h / 6.0 once; 2 x as 2.0 * x.) The quaternion follows from w, w2, w3, w4 by
    :func:`_quaternion_rk4` and is renormalised. Returns (omega, orientation,
    actuator_torque).

    A batch (any of omega, orientation, actuator_torque, command, disturbance
    with a leading axis of N bodies, the others broadcast; the model shared or
    per body as in :func:`rk4_step_model`; time_constant a number or (N,), each
    > 0) runs in the compiled kernel and returns arrays, bit for bit N
    single-body steps.
    """
    if (isinstance(omega, _ndarray) or isinstance(orientation, _ndarray)
            or isinstance(actuator_torque, _ndarray) or isinstance(command, _ndarray)
            or isinstance(disturbance, _ndarray) or isinstance(model[0], _ndarray)
            or isinstance(time_constant, _ndarray)):
        if _is_batch(omega, orientation, actuator_torque, command, disturbance) or any(
                isinstance(v, _ndarray) and v.ndim > 0 for v in (model[0], time_constant)):
            return _batch_model_step(omega, orientation, model, command, h,
                                     (actuator_torque, disturbance, time_constant))
    rhs = _model_rhs(model)
    wx, wy, wz = omega
    ux, uy, uz = actuator_torque
    sx, sy, sz = command
    dx, dy, dz = disturbance
    T = time_constant
    half = 0.5 * h
    g1x, g1y, g1z = (sx - ux) / T, (sy - uy) / T, (sz - uz) / T
    a1x, a1y, a1z = rhs(wx, wy, wz, ux + dx, uy + dy, uz + dz, model)
    u2x, u2y, u2z = ux + half * g1x, uy + half * g1y, uz + half * g1z
    w2 = (wx + half * a1x, wy + half * a1y, wz + half * a1z)
    g2x, g2y, g2z = (sx - u2x) / T, (sy - u2y) / T, (sz - u2z) / T
    a2x, a2y, a2z = rhs(*w2, u2x + dx, u2y + dy, u2z + dz, model)
    u3x, u3y, u3z = ux + half * g2x, uy + half * g2y, uz + half * g2z
    w3 = (wx + half * a2x, wy + half * a2y, wz + half * a2z)
    g3x, g3y, g3z = (sx - u3x) / T, (sy - u3y) / T, (sz - u3z) / T
    a3x, a3y, a3z = rhs(*w3, u3x + dx, u3y + dy, u3z + dz, model)
    u4x, u4y, u4z = ux + h * g3x, uy + h * g3y, uz + h * g3z
    w4 = (wx + h * a3x, wy + h * a3y, wz + h * a3z)
    g4x, g4y, g4z = (sx - u4x) / T, (sy - u4y) / T, (sz - u4z) / T
    a4x, a4y, a4z = rhs(*w4, u4x + dx, u4y + dy, u4z + dz, model)
    sixth = h / 6.0
    new_omega = (wx + sixth * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
                 wy + sixth * (a1y + 2.0 * a2y + 2.0 * a3y + a4y),
                 wz + sixth * (a1z + 2.0 * a2z + 2.0 * a3z + a4z))
    new_torque = (ux + sixth * (g1x + 2.0 * g2x + 2.0 * g3x + g4x),
                  uy + sixth * (g1y + 2.0 * g2y + 2.0 * g3y + g4y),
                  uz + sixth * (g1z + 2.0 * g2z + 2.0 * g3z + g4z))
    q = _quaternion_rk4(orientation, omega, w2, w3, w4, h)
    return new_omega, normalize_quaternion(q), new_torque


def angular_acceleration_model(omega, model, torque):
    """Return d(omega)/dt in rad/s^2 for one body under the model's Euler equations."""
    return _model_rhs(model)(*omega, *torque, model)


def acceleration_and_energy(omega, model, torque):
    """
    Return (d(omega)/dt in rad/s^2, kinetic energy in J) of one body about principal axes.

    model is a :class:`PrincipalInertia` of J = (jx, jy, jz). Bit for bit
    ``(angular_acceleration(omega, J, torque), kinetic_energy(omega, J))``: the
    acceleration is :func:`_principal_rhs`'s (its coupling coefficients are the
    subtraction :func:`_rhs` makes, taken once) and the energy is
    :func:`kinetic_energy`'s sum, written out; the tests compare them. These are the
    two outputs a simulator step takes at its new state, in one call, because on one
    body the calls would cost more than the arithmetic. Plain floats, no numpy.
    """
    wx, wy, wz = omega
    jx, jy, jz, cx, cy, cz = model
    tx, ty, tz = torque
    return (((tx + cx * wy * wz) / jx,
             (ty + cy * wz * wx) / jy,
             (tz + cz * wx * wy) / jz),
            0.5 * (jx * wx * wx + jy * wy * wy + jz * wz * wz))


def angular_momentum_tensor(omega, tensor):
    """
    Return the body-frame angular momentum J omega in N m s for a full tensor.

    tensor: an :class:`InertiaTensor`; the rows as in :func:`_tensor_rhs`.
    """
    wx, wy, wz = omega
    t = tensor
    return (t.jxx * wx + t.jxy * wy + t.jxz * wz,
            t.jxy * wx + t.jyy * wy + t.jyz * wz,
            t.jxz * wx + t.jyz * wy + t.jzz * wz)


def kinetic_energy_tensor(omega, tensor):
    """Return the kinetic energy 0.5 omega . (J omega) in J for a full tensor."""
    wx, wy, wz = omega
    hx, hy, hz = angular_momentum_tensor(omega, tensor)
    return 0.5 * (wx * hx + wy * hy + wz * hz)


def _is_batch(*values):
    for v in values:
        if isinstance(v, _ndarray) and v.ndim > 1:
            return True
    return False


def _compiled():
    # Imported on first use: loading numba costs about half a second, which nothing
    # that steps one body (the node above all) should pay.
    from . import compiled
    return compiled


_NO_ORIENTATION = np.empty((4, 0))


def _rows(value, shape):
    """Return value broadcast to shape (M, k) as C-contiguous (k, M) rows, a new array."""
    # Always a writable copy: never the caller's array, and one array type for the kernel.
    return np.array(np.broadcast_to(np.asarray(value, dtype=float), shape).T, order='C')


def _batch_step(omega, inertia, start, mid, end, h, orientation=None):
    """One RK4 step of a batch in the kernel; torques (N m) at t, t + h/2, t + h."""
    held = mid is start and end is start
    values = [np.asarray(v, dtype=float)
              for v in ((omega, inertia, start) if held else (omega, inertia, start, mid, end))]
    for v in values:
        if v.shape[-1:] != (3,):
            raise ValueError(f'expected 3 components on the last axis, got shape {v.shape}')
    lead = np.broadcast_shapes(*(v.shape[:-1] for v in values))
    q = None
    if orientation is not None:
        q = np.asarray(orientation, dtype=float)
        if q.shape[-1:] != (4,):
            raise ValueError(f'expected 4 quaternion components, got shape {q.shape}')
        lead = np.broadcast_shapes(lead, q.shape[:-1])
    n = math.prod(lead)

    def rows(value, k):
        return _rows(np.broadcast_to(value, lead + (k,)).reshape(n, k), (n, k))

    w, j, t1, *rest = (rows(v, 3) for v in values)
    t2, t4 = rest if rest else (t1, t1)
    rows_q = _NO_ORIENTATION if q is None else rows(q, 4)
    _compiled().rk4_rows(w, rows_q, j, t1, t2, t4, float(h), 1, _NO_LIMIT, _no_record(n))
    new_omega = np.ascontiguousarray(w.T).reshape(lead + (3,))
    if q is None:
        return new_omega
    return new_omega, np.ascontiguousarray(rows_q.T).reshape(lead + (4,))


def _model_rows(model, lead, n):
    """Return (inertia (3, n), tensor (9, n) or None) rows of a shared or per-body model."""
    if not isinstance(model, (InertiaTensor, PrincipalInertia)):
        raise ValueError('model must be an InertiaTensor or a PrincipalInertia')
    fields = [np.broadcast_to(np.asarray(f, dtype=float), lead).reshape(n) for f in model]
    inertia = np.array(fields[:3])
    if isinstance(model, PrincipalInertia):
        return inertia, None
    return inertia, np.array(fields[3:])


def _batch_model_step(omega, orientation, model, torque, h, lag=None):
    """
    One RK4 step of a batch of the non-ideal plant in the kernel (rk4_step_model, _lagged).

    lag: None, or (actuator_torque, disturbance, time_constant) of rk4_step_lagged, in
    which case torque is the saturated command.
    """
    vectors = [omega, torque] + ([] if lag is None else [lag[0], lag[1]])
    values = [np.asarray(v, dtype=float) for v in vectors]
    for v in values:
        if v.shape[-1:] != (3,):
            raise ValueError(f'expected 3 components on the last axis, got shape {v.shape}')
    q = np.asarray(orientation, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f'expected 4 quaternion components, got shape {q.shape}')
    field_shape = np.shape(model[0])
    lead = np.broadcast_shapes(*(v.shape[:-1] for v in values), q.shape[:-1], field_shape)
    if lag is not None:
        lead = np.broadcast_shapes(lead, np.shape(lag[2]))
    n = math.prod(lead)

    def rows(value, k):
        return _rows(np.broadcast_to(value, lead + (k,)).reshape(n, k), (n, k))

    w, t = rows(values[0], 3), rows(values[1], 3)
    rows_q = rows(q, 4)
    j, tensor = _model_rows(model, lead, n)
    compiled = _compiled()
    if lag is None:
        if tensor is None:
            compiled.rk4_rows(w, rows_q, j, t, t, t, float(h), 1, _NO_LIMIT, _no_record(n))
        else:
            compiled.rk4_model_rows(w, rows_q, j, t, t, t, float(h), 1, _NO_LIMIT,
                                    _no_record(n), tensor, None, None, None, None)
    else:
        u, d = rows(values[2], 3), rows(values[3], 3)
        time_constant = np.array(np.broadcast_to(np.asarray(lag[2], dtype=float), lead)
                                 .reshape(n))
        if not np.all(np.isfinite(time_constant) & (time_constant > 0.0)):
            raise ValueError('time_constant must be finite and > 0 s for every body')
        compiled.rk4_model_rows(w, rows_q, j, t, t, t, float(h), 1, _NO_LIMIT, _no_record(n),
                                tensor, u, time_constant, d, _no_record(n))
    out = (np.ascontiguousarray(w.T).reshape(lead + (3,)),
           np.ascontiguousarray(rows_q.T).reshape(lead + (4,)))
    if lag is None:
        return out
    return out + (np.ascontiguousarray(u.T).reshape(lead + (3,)),)


_NO_LIMIT = np.full(3, np.inf)


def _no_record(n):
    return np.empty((0, n, 3))


def _columns(value):
    """Split an array of shape (..., 3) into its 3 axis components."""
    array = np.asarray(value, dtype=float)
    if array.shape[-1:] != (3,):
        raise ValueError(f'expected 3 components on the last axis, got shape {array.shape}')
    return array[..., 0], array[..., 1], array[..., 2]


def _stack(components):
    return np.stack(np.broadcast_arrays(*components), axis=-1)


def angular_acceleration(omega, inertia, torque):
    """Return d(omega)/dt in rad/s^2 from Euler's equations (study eq. 1)."""
    # isinstance first: the single-body path should not pay for a call to find out.
    if (isinstance(omega, _ndarray) or isinstance(inertia, _ndarray)
            or isinstance(torque, _ndarray)) and _is_batch(omega, inertia, torque):
        return _stack(_rhs(*_columns(omega), *_columns(inertia), *_columns(torque)))
    return _rhs(*omega, *inertia, *torque)


def rk4_step(omega, inertia, torque, h):
    """
    Advance omega (rad/s) by one RK4 step of h seconds, torque (N m) held over the step.

    This is the zero-order-hold model the node uses: the torque is constant
    for the whole step.
    """
    if (isinstance(omega, _ndarray) or isinstance(inertia, _ndarray)
            or isinstance(torque, _ndarray)) and _is_batch(omega, inertia, torque):
        return _batch_step(omega, inertia, torque, torque, torque, h)
    # The omega part of _rk4 once more, for one torque and without the call: the hot path
    # of a single-body loop. Same operations in the same order; the tests compare the two.
    wx, wy, wz = omega
    jx, jy, jz = inertia
    tx, ty, tz = torque
    cx, cy, cz = jy - jz, jz - jx, jx - jy
    half = 0.5 * h
    a1x = (tx + cx * wy * wz) / jx
    a1y = (ty + cy * wz * wx) / jy
    a1z = (tz + cz * wx * wy) / jz
    bx, by, bz = wx + half * a1x, wy + half * a1y, wz + half * a1z
    a2x = (tx + cx * by * bz) / jx
    a2y = (ty + cy * bz * bx) / jy
    a2z = (tz + cz * bx * by) / jz
    bx, by, bz = wx + half * a2x, wy + half * a2y, wz + half * a2z
    a3x = (tx + cx * by * bz) / jx
    a3y = (ty + cy * bz * bx) / jy
    a3z = (tz + cz * bx * by) / jz
    bx, by, bz = wx + h * a3x, wy + h * a3y, wz + h * a3z
    a4x = (tx + cx * by * bz) / jx
    a4y = (ty + cy * bz * bx) / jy
    a4z = (tz + cz * bx * by) / jz
    sixth = h / 6.0
    return (wx + sixth * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
            wy + sixth * (a1y + 2.0 * a2y + 2.0 * a3y + a4y),
            wz + sixth * (a1z + 2.0 * a2z + 2.0 * a3z + a4z))


def rk4_step_timed(omega, inertia, torque_of_t, t, h):
    """
    Advance omega (rad/s) from time t by one RK4 step of h seconds.

    torque_of_t(t) gives the torque in N m at time t (s); it is evaluated at the
    RK4 stage times t, t + h/2 and t + h, as the study's offline runs do.
    """
    start, mid, end = torque_of_t(t), torque_of_t(t + 0.5 * h), torque_of_t(t + h)
    if _is_batch(omega, inertia, start, mid, end):
        return _batch_step(omega, inertia, start, mid, end, h)
    return _rk4(*omega, *inertia, tuple(start), tuple(mid), tuple(end), h)


def _clip(value, limit):
    # Comparisons keep NaN as NaN, so a diverged state stays visible downstream.
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


def clamp(vector, limit):
    """
    Clamp each axis of vector to [-limit_i, +limit_i].

    Used for torque saturation (limit = max_torque, N m) and for the rate clamp
    applied after each step (limit = max_angular_velocity, rad/s). limit is 3
    values, or None for no clamp. NaN stays NaN.
    """
    if limit is None:
        return vector if _is_batch(vector) else tuple(vector)
    if (isinstance(vector, _ndarray) or isinstance(limit, _ndarray)) and _is_batch(vector, limit):
        bound = np.asarray(limit, dtype=float)
        return np.clip(vector, -bound, bound)
    vx, vy, vz = vector
    lx, ly, lz = limit
    return (_clip(vx, lx), _clip(vy, ly), _clip(vz, lz))


def kinetic_energy(omega, inertia):
    """Rotational kinetic energy 0.5 * sum(J_i * omega_i^2) in J."""
    if ((isinstance(omega, _ndarray) or isinstance(inertia, _ndarray))
            and _is_batch(omega, inertia)):
        wx, wy, wz = _columns(omega)
        jx, jy, jz = _columns(inertia)
    else:
        wx, wy, wz = omega
        jx, jy, jz = inertia
    return 0.5 * (jx * wx * wx + jy * wy * wy + jz * wz * wz)


def angular_momentum(omega, inertia):
    """Body-frame angular momentum J * omega in N m s (kg m^2 rad/s)."""
    if _is_batch(omega, inertia):
        return np.asarray(omega, dtype=float) * np.asarray(inertia, dtype=float)
    wx, wy, wz = omega
    jx, jy, jz = inertia
    return (jx * wx, jy * wy, jz * wz)


def simulate(omega0, inertia, torque, h, steps, max_angular_velocity=None, t0=0.0,
             record=True, *, inertia_products=None, actuator_time_constant=0.0,
             actuator_torque0=None, disturbance=None):
    """
    Integrate a body or a batch for a number of RK4 steps and return the trajectory.

    omega0: initial rad/s, (3,) or (N, 3). inertia: kg m^2, (3,) or (N, 3).
    torque: N m, either constant ((3,) or (N, 3), zero-order hold) or a callable
    torque(t) returning (3,) or (N, 3), evaluated at the RK4 stage times.
    h: step in s; steps: number of steps. max_angular_velocity: 3 limits in
    rad/s for the per-axis clamp after each step, or None for no clamp.
    Step k ends at t0 + (k + 1) * h, computed as a product so time does not drift.

    Returns (t, omega): t of shape (steps + 1,) in s, omega of shape
    (steps + 1, 3) or (steps + 1, N, 3) in rad/s, row 0 being omega0. With
    record=False only the final state is kept: t is the final time and omega
    has shape (3,) or (N, 3).

    The fidelity models (keyword arguments, each off by default):

    * inertia_products: [J_xy, J_xz, J_yz] in kg m^2, (3,) or (N, 3): inertia is
      then the diagonal of the full tensor, and each step solves J omega' = tau -
      omega x (J omega) against its LDL^T factor (:func:`rk4_step_model`'s
      arithmetic). All zero is the principal-axis body, on its own path (as
      the Simulator); in a batch with any product non-zero every body takes the
      tensor's arithmetic.
    * actuator_time_constant: T in s, a number or (N,) (0 is no lag; when on,
      every T > 0): torque is then the saturated command tau_sat, followed by the
      applied torque tau_a' = (tau_sat - tau_a) / T, advanced in the same RK4
      steps from actuator_torque0 (N m, (3,) or (N, 3), default zero); a callable
      torque gives the command at the stage times. Returns (t, omega,
      actuator_torque), actuator_torque shaped as omega (:func:`rk4_step_lagged`'s
      arithmetic with a zero-order hold).
    * disturbance: N m, (3,) or (N, 3), held over every step and not lagged;
      without the lag it adds to torque at every stage.

    A batch runs in the compiled kernel (:mod:`.compiled`) on per-axis rows,
    converted once: a zero-order hold is one kernel call for all steps, a callable
    torque one call per step. With the tensor or the lag one body runs there too.
    """
    omega0 = np.asarray(omega0, dtype=float)
    inertia = np.asarray(inertia, dtype=float)
    timed = callable(torque)
    probe = np.asarray(torque(t0) if timed else torque, dtype=float)
    extra = [np.asarray(v, dtype=float) for v in (inertia_products, actuator_torque0,
                                                  disturbance) if v is not None]
    shape = np.broadcast_shapes(omega0.shape, inertia.shape, probe.shape,
                                *(v.shape for v in extra))
    if shape[-1:] != (3,) or len(shape) > 2:
        raise ValueError(
            f'omega0, inertia and torque must broadcast to (3,) or (N, 3), got {shape}')
    steps = int(steps)
    if steps < 0:
        raise ValueError(f'steps must be >= 0, got {steps}')

    limit = None
    if max_angular_velocity is not None:
        limit = tuple(float(v) for v in max_angular_velocity)
        if len(limit) != 3:
            raise ValueError('max_angular_velocity must have 3 values')
    lag = np.asarray(actuator_time_constant, dtype=float)
    lagged = bool(np.any(lag != 0.0))
    full = inertia_products is not None and bool(np.any(np.asarray(inertia_products) != 0.0))
    if lagged or full:
        return _simulate_models(omega0, inertia, torque, h, steps, limit, t0, record, shape,
                                inertia_products if full else None, lag if lagged else None,
                                actuator_torque0, disturbance)
    if actuator_torque0 is not None:
        raise ValueError('actuator_torque0 needs actuator_time_constant > 0')
    if disturbance is not None:
        torque = _plus_disturbance(torque, disturbance)
        probe = np.asarray(torque(t0) if timed else torque, dtype=float)
    if shape[:-1]:
        return _simulate_batch(omega0, inertia, torque, h, steps, limit, t0, record, shape)

    w = tuple(map(float, np.broadcast_to(omega0, shape)))
    j = tuple(map(float, inertia))
    out = np.empty((steps + 1, 3)) if record else None
    if record:
        out[0] = w
    held = tuple(map(float, probe))
    for k in range(steps):
        if timed:
            t = t0 + k * h
            start = tuple(map(float, torque(t)))
            mid = tuple(map(float, torque(t + 0.5 * h)))
            end = tuple(map(float, torque(t + h)))
        else:
            start = mid = end = held
        w = _rk4(*w, *j, start, mid, end, h)
        if limit is not None:
            w = tuple(_clip(c, b) for c, b in zip(w, limit))
        if record:
            out[k + 1] = w
    if not record:
        return t0 + steps * h, np.array(w)
    return t0 + h * np.arange(steps + 1), out


def _simulate_batch(omega0, inertia, torque, h, steps, limit, t0, record, shape):
    """
    Run :func:`simulate` for N bodies in the compiled kernel.

    The state is held as (3, N) rows for the kernel. A zero-order hold is one
    kernel call for all steps (chunk by chunk, so the rows stay in cache); a
    callable torque is evaluated here at the stage times of every step, as the
    single-body loop does, and each step is one kernel call.
    """
    compiled = _compiled()
    n = shape[0]
    omega = _rows(omega0, shape)
    j = _rows(inertia, shape)
    bound = _NO_LIMIT if limit is None else np.array(limit, dtype=float)
    h = float(h)
    out = np.empty((steps + 1,) + shape) if record else None
    if record:
        out[0] = omega.T
    if not callable(torque):
        tau = _rows(torque, shape)
        compiled.rk4_rows(omega, _NO_ORIENTATION, j, tau, tau, tau, h, steps, bound,
                          out if record else _no_record(n))
    else:
        nothing = _no_record(n)
        for k in range(steps):
            t = t0 + k * h
            compiled.rk4_rows(omega, _NO_ORIENTATION, j, _rows(torque(t), shape),
                              _rows(torque(t + 0.5 * h), shape), _rows(torque(t + h), shape),
                              h, 1, bound, nothing)
            if record:
                out[k + 1] = omega.T
    if not record:
        return t0 + steps * h, np.ascontiguousarray(omega.T)
    return t0 + h * np.arange(steps + 1), out


def _plus_disturbance(torque, disturbance):
    """
    Return torque + disturbance (N m), a constant or a callable of t as torque is.

    Without the lag the disturbance is part of the torque at every stage: one addition,
    the Simulator's applied + disturbance.
    """
    held = np.asarray(disturbance, dtype=float)
    if callable(torque):
        return lambda t: np.asarray(torque(t), dtype=float) + held
    return np.asarray(torque, dtype=float) + held


def _simulate_models(omega0, inertia, torque, h, steps, limit, t0, record, shape, products,
                     lag, actuator0, disturbance):
    """Run :func:`simulate` with the full inertia tensor or the lag on, in the kernel."""
    compiled = _compiled()
    single = len(shape) == 1
    rows_shape = (1, 3) if single else shape
    n = rows_shape[0]
    omega = _rows(omega0, rows_shape)
    j = _rows(inertia, rows_shape)
    tensor = None if products is None else compiled.tensor_rows(j, _rows(products, rows_shape))
    bound = _NO_LIMIT if limit is None else np.array(limit, dtype=float)
    h = float(h)
    d = None if disturbance is None else _rows(disturbance, rows_shape)
    out = np.empty((steps + 1,) + rows_shape) if record else None
    if record:
        out[0] = omega.T
    nothing = _no_record(n)
    if lag is None:
        models = (tensor, None, None, None)
        if d is not None:
            torque = _plus_disturbance(torque, disturbance)
    else:
        if lag.ndim > 1 or (lag.ndim == 1 and lag.shape != (n,)):
            raise ValueError(f'actuator_time_constant must be a number or ({n},) s')
        time_constant = np.array(np.broadcast_to(lag, (n,)), dtype=float)
        if not np.all(np.isfinite(time_constant) & (time_constant > 0.0)):
            raise ValueError('actuator_time_constant must be finite and > 0 s for every body '
                             '(0 for no lag at all)')
        u = _rows(np.zeros(3) if actuator0 is None else actuator0, rows_shape)
        applied = np.empty((steps + 1,) + rows_shape) if record else None
        if record:
            applied[0] = u.T
        models = (tensor, u, time_constant, np.zeros((3, n)) if d is None else d)
    if not callable(torque):
        tau = _rows(torque, rows_shape)
        compiled.rk4_model_rows(omega, _NO_ORIENTATION, j, tau, tau, tau, h, steps, bound,
                                out if record else nothing, *models,
                                None if lag is None else (applied if record else nothing))
    else:
        for k in range(steps):
            t = t0 + k * h
            compiled.rk4_model_rows(omega, _NO_ORIENTATION, j, _rows(torque(t), rows_shape),
                                    _rows(torque(t + 0.5 * h), rows_shape),
                                    _rows(torque(t + h), rows_shape), h, 1, bound, nothing,
                                    *models, None if lag is None else nothing)
            if record:
                out[k + 1] = omega.T
                if lag is not None:
                    applied[k + 1] = u.T
    if record:
        times = t0 + h * np.arange(steps + 1)
        result = (out[:, 0] if single else out,)
        if lag is not None:
            result += (applied[:, 0] if single else applied,)
    else:
        times = t0 + steps * h
        result = (np.ascontiguousarray(omega.T)[0 if single else slice(None)],)
        if lag is not None:
            result += (np.ascontiguousarray(u.T)[0 if single else slice(None)],)
    return (times,) + result


def is_finite(vector):
    """Return True when every component is a finite number."""
    return all(math.isfinite(v) for v in vector)
