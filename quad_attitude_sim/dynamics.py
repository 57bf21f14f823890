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
  (3,) and is broadcast); results are arrays of shape (N, 3).

Both paths run the very same component-wise arithmetic (the private functions
below take one value per axis, each a float or an array of N values), so a
batch gives bit for bit the numbers of N single-body runs.
"""

import math

import numpy as np

__all__ = [
    'angular_acceleration',
    'angular_momentum',
    'clamp',
    'is_finite',
    'kinetic_energy',
    'normalize_quaternion',
    'rk4_step',
    'rk4_step_attitude',
    'rk4_step_timed',
    'simulate',
]


# Bodies per vectorised chunk in a batch run: 3 x 8192 doubles per stage fit in L2.
_CHUNK = 8192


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
    """
    half = 0.5 * h
    a1x, a1y, a1z = _rhs(wx, wy, wz, jx, jy, jz, *torque_start)
    w2x, w2y, w2z = wx + half * a1x, wy + half * a1y, wz + half * a1z
    a2x, a2y, a2z = _rhs(w2x, w2y, w2z, jx, jy, jz, *torque_mid)
    w3x, w3y, w3z = wx + half * a2x, wy + half * a2y, wz + half * a2z
    a3x, a3y, a3z = _rhs(w3x, w3y, w3z, jx, jy, jz, *torque_mid)
    w4x, w4y, w4z = wx + h * a3x, wy + h * a3y, wz + h * a3z
    a4x, a4y, a4z = _rhs(w4x, w4y, w4z, jx, jy, jz, *torque_end)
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
    return omega, tuple(c + sixth * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                        for c, k1, k2, k3, k4 in zip(q, b1, b2, b3, b4))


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
    what :func:`rk4_step` gives. One body.
    """
    tau = tuple(torque)
    new_omega, q = _rk4(*omega, *inertia, tau, tau, tau, h, tuple(orientation))
    return new_omega, normalize_quaternion(q)


def _is_batch(*values):
    return any(isinstance(v, np.ndarray) and v.ndim > 1 for v in values)


def _columns(value):
    """Split an array of shape (..., 3) into its 3 axis components."""
    array = np.asarray(value, dtype=float)
    if array.shape[-1:] != (3,):
        raise ValueError(f'expected 3 components on the last axis, got shape {array.shape}')
    return array[..., 0], array[..., 1], array[..., 2]


def _stack(components):
    return np.stack(np.broadcast_arrays(*components), axis=-1)


def _part(components, chunk):
    """Return the chunk of each per-body component; shared floats pass through."""
    return [c[chunk] if isinstance(c, np.ndarray) else c for c in components]


def angular_acceleration(omega, inertia, torque):
    """Return d(omega)/dt in rad/s^2 from Euler's equations (study eq. 1)."""
    if _is_batch(omega, inertia, torque):
        return _stack(_rhs(*_columns(omega), *_columns(inertia), *_columns(torque)))
    return _rhs(*omega, *inertia, *torque)


def rk4_step(omega, inertia, torque, h):
    """
    Advance omega (rad/s) by one RK4 step of h seconds, torque (N m) held over the step.

    This is the zero-order-hold model the node uses: the torque is constant
    for the whole step.
    """
    if _is_batch(omega, inertia, torque):
        tau = _columns(torque)
        return _stack(_rk4(*_columns(omega), *_columns(inertia), tau, tau, tau, h))
    tau = tuple(torque)
    return _rk4(*omega, *inertia, tau, tau, tau, h)


def rk4_step_timed(omega, inertia, torque_of_t, t, h):
    """
    Advance omega (rad/s) from time t by one RK4 step of h seconds.

    torque_of_t(t) gives the torque in N m at time t (s); it is evaluated at the
    RK4 stage times t, t + h/2 and t + h, as the study's offline runs do.
    """
    start, mid, end = torque_of_t(t), torque_of_t(t + 0.5 * h), torque_of_t(t + h)
    if _is_batch(omega, inertia, start, mid, end):
        return _stack(_rk4(*_columns(omega), *_columns(inertia),
                           _columns(start), _columns(mid), _columns(end), h))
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
    if _is_batch(vector, limit):
        bound = np.asarray(limit, dtype=float)
        return np.clip(vector, -bound, bound)
    vx, vy, vz = vector
    lx, ly, lz = limit
    return (_clip(vx, lx), _clip(vy, ly), _clip(vz, lz))


def kinetic_energy(omega, inertia):
    """Rotational kinetic energy 0.5 * sum(J_i * omega_i^2) in J."""
    if _is_batch(omega, inertia):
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
             record=True):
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

    A batch runs on contiguous per-axis arrays, converted once, in chunks of
    bodies small enough for the cache, so a sweep costs one vectorised step
    per time step rather than a Python loop over bodies.
    """
    omega0 = np.asarray(omega0, dtype=float)
    inertia = np.asarray(inertia, dtype=float)
    timed = callable(torque)
    probe = np.asarray(torque(t0) if timed else torque, dtype=float)
    shape = np.broadcast_shapes(omega0.shape, inertia.shape, probe.shape)
    if shape[-1:] != (3,) or len(shape) > 2:
        raise ValueError(
            f'omega0, inertia and torque must broadcast to (3,) or (N, 3), got {shape}')
    steps = int(steps)
    if steps < 0:
        raise ValueError(f'steps must be >= 0, got {steps}')
    body_shape = shape[:-1]

    def components(value):
        array = np.asarray(value, dtype=float)
        if array.ndim == 1:
            # Shared by every body (or one body): plain floats, no numpy call per use.
            return tuple(map(float, array))
        # Copies: the state is updated in place and must never alias the caller's arrays.
        array = np.broadcast_to(array, shape)
        return tuple(np.array(array[..., i]) for i in range(3))

    w = components(np.broadcast_to(omega0, shape))
    j = components(inertia)

    limit = None
    if max_angular_velocity is not None:
        limit = tuple(float(v) for v in max_angular_velocity)
        if len(limit) != 3:
            raise ValueError('max_angular_velocity must have 3 values')

    out = np.empty((steps + 1,) + shape) if record else None
    if record:
        out[0] = np.broadcast_to(omega0, shape)
    chunks = [slice(a, a + _CHUNK) for a in range(0, shape[0], _CHUNK)] if body_shape else None
    held = None if timed else components(torque)
    for k in range(steps):
        if timed:
            t = t0 + k * h
            start = components(torque(t))
            mid = components(torque(t + 0.5 * h))
            end = components(torque(t + h))
        else:
            start = mid = end = held
        if body_shape:
            # Chunks keep every temporary of a stage in cache and off the page-fault path.
            for s in chunks:
                new = _rk4(*_part(w, s), *_part(j, s),
                           _part(start, s), _part(mid, s), _part(end, s), h)
                for i in range(3):
                    w[i][s] = new[i] if limit is None else np.clip(new[i], -limit[i], limit[i])
        else:
            w = _rk4(*w, *j, start, mid, end, h)
            if limit is not None:
                w = tuple(_clip(c, b) for c, b in zip(w, limit))
        if record:
            for i in range(3):
                out[k + 1, ..., i] = w[i]
    if not record:
        return t0 + steps * h, (np.stack(w, axis=-1) if body_shape else np.array(w))
    t = t0 + h * np.arange(steps + 1)
    return t, out


def is_finite(vector):
    """Return True when every component is a finite number."""
    return all(math.isfinite(v) for v in vector)
