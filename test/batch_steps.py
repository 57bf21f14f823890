"""
One RK4 step of N bodies in the compiled kernel: the one-body steps for arrays.

Each is the function of the same name in ``rigid_body`` (rk4_step, rk4_step_attitude)
or in :mod:`body_steps` (the others) for arrays with a leading axis of N bodies (any
argument may be one body's and is broadcast), in one kernel call, so body i gets the
bits of the one-body step. Importable from every test (test/conftest.py puts this
folder on the path).
"""

import math

import numpy as np
from quad_attitude_sim.physics import rigid_body
from quad_attitude_sim.physics.integrate import _compiled, _NO_LIMIT, _no_record, _rows


def _lead(values, quaternions=()):
    """Return (leading shape, N) of arrays (..., 3) and quaternion arrays (..., 4)."""
    for v in values:
        if v.shape[-1:] != (3,):
            raise ValueError(f'expected 3 components on the last axis, got shape {v.shape}')
    for q in quaternions:
        if q.shape[-1:] != (4,):
            raise ValueError(f'expected 4 quaternion components, got shape {q.shape}')
    lead = np.broadcast_shapes(*(v.shape[:-1] for v in values + quaternions))
    return lead, math.prod(lead)


def _to_rows(value, lead, n, k):
    return _rows(np.broadcast_to(value, lead + (k,)).reshape(n, k), (n, k))


def _from_rows(rows, lead, k):
    return np.ascontiguousarray(rows.T).reshape(lead + (k,))


def _model_rows(model, lead, n):
    """Return (inertia (3, n), tensor (9, n) or None) rows of a shared or per-body model."""
    if not isinstance(model, (rigid_body.InertiaTensor, rigid_body.PrincipalInertia)):
        raise ValueError('model must be an InertiaTensor or a PrincipalInertia')
    fields = [np.broadcast_to(np.asarray(f, dtype=float), lead).reshape(n) for f in model]
    inertia = np.array(fields[:3])
    if isinstance(model, rigid_body.PrincipalInertia):
        return inertia, None
    return inertia, np.array(fields[3:])


def _step(omega, inertia, start, mid, end, h, orientation=None, model=None, lag=None):
    """One RK4 step of a batch in the kernel; returns omega (and the quaternion, tau_a)."""
    vectors = [np.asarray(v, dtype=float) for v in (omega, start, mid, end)]
    if model is None:
        vectors.append(np.asarray(inertia, dtype=float))
    if lag is not None:
        vectors += [np.asarray(lag[0], dtype=float), np.asarray(lag[1], dtype=float)]
    quaternions = () if orientation is None else (np.asarray(orientation, dtype=float),)
    lead, n = _lead(tuple(vectors), quaternions)
    if model is not None:
        lead = np.broadcast_shapes(lead, np.shape(model[0]))
    if lag is not None:
        lead = np.broadcast_shapes(lead, np.shape(lag[2]))
    n = math.prod(lead)
    w, t1, t2, t4 = (_to_rows(v, lead, n, 3) for v in vectors[:4])
    if model is None:
        j, tensor = _to_rows(vectors[4], lead, n, 3), None
    else:
        j, tensor = _model_rows(model, lead, n)
    compiled = _compiled()
    q = compiled.NO_ORIENTATION if orientation is None else _to_rows(quaternions[0], lead,
                                                                     n, 4)
    if lag is None and tensor is None:
        compiled.rk4_rows((w, j, q, _NO_LIMIT), (t1, t2, t4), float(h), 1, _no_record(n))
        u = None
    else:
        u = d = time_constant = None
        if lag is not None:
            u, d = _to_rows(vectors[-2], lead, n, 3), _to_rows(vectors[-1], lead, n, 3)
            time_constant = np.array(np.broadcast_to(np.asarray(lag[2], dtype=float), lead)
                                     .reshape(n))
            if not np.all(np.isfinite(time_constant) & (time_constant > 0.0)):
                raise ValueError('time_constant must be finite and > 0 s for every body')
        compiled.rk4_model_rows((w, j, q, _NO_LIMIT), (t1, t2, t4), float(h), 1,
                                _no_record(n), tensor,
                                None if u is None else (u, time_constant, _no_record(n)), d)
    out = (_from_rows(w, lead, 3),)
    if orientation is not None:
        out += (_from_rows(q, lead, 4),)
    if u is not None:
        out += (_from_rows(u, lead, 3),)
    return out


def rk4_step(omega, inertia, torque, h):
    """:func:`rigid_body.rk4_step` for N bodies: omega, inertia, torque (N, 3) or (3,)."""
    return _step(omega, inertia, torque, torque, torque, h)[0]


def rk4_step_timed(omega, inertia, torque_of_t, t, h):
    """:func:`body_steps.rk4_step_timed` for N bodies; torque_of_t returns (N, 3) N m."""
    return _step(omega, inertia, torque_of_t(t), torque_of_t(t + 0.5 * h),
                 torque_of_t(t + h), h)[0]


def rk4_step_attitude(omega, orientation, inertia, torque, h):
    """:func:`rigid_body.rk4_step_attitude` for N bodies; returns (omega, orientation)."""
    return _step(omega, inertia, torque, torque, torque, h, orientation)


def rk4_step_model(omega, orientation, model, torque, h):
    """
    :func:`body_steps.rk4_step_model` for N bodies; returns (omega, orientation).

    model: one :class:`.rigid_body.InertiaTensor` or :class:`.rigid_body.PrincipalInertia`
    for all, or one made by their ``batch`` with a model per body.
    """
    return _step(omega, None, torque, torque, torque, h, orientation, model)


def rk4_step_lagged(omega, orientation, actuator_torque, model, command, disturbance,
                    time_constant, h):
    """
    :func:`body_steps.rk4_step_lagged` for N bodies; returns (omega, orientation, tau_a).

    time_constant: a number or (N,) s, each > 0; the model as in :func:`rk4_step_model`.
    """
    return _step(omega, None, command, command, command, h, orientation, model,
                 (actuator_torque, disturbance, time_constant))
