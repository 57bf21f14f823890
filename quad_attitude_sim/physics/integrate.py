"""
Many RK4 steps of one body or a batch: :func:`simulate`.

:func:`simulate` integrates a trajectory: one body in the interpreter with
:func:`.rigid_body.step_body`, N bodies in the compiled kernel (:mod:`.compiled`, loaded
on the first batch call only), which gives body i the bits of the single-body run.

Units: rad/s, kg m^2, N m, s. Arrays: (N, 3) vectors, (N, 4) quaternions [x, y, z, w].
"""

import numpy as np

from . import limits, rigid_body

__all__ = ['simulate']

_NO_LIMIT = np.full(3, np.inf)


def _compiled():
    # Imported on the first batch call: loading numba takes about half a second, which
    # nothing that steps one body should pay.
    from . import compiled
    return compiled


def _rows(value, shape):
    """Return value broadcast to shape (M, k) as C-contiguous (k, M) rows, a new array."""
    return np.array(np.broadcast_to(np.asarray(value, dtype=float), shape).T, order='C')


def _no_record(n):
    return np.empty((0, n, 3))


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
      then the diagonal of the full tensor (:class:`.rigid_body.InertiaTensor`).
      All zero is the principal-axis body, on its own path; in a batch with any
      product non-zero every body takes the tensor's arithmetic.
    * actuator_time_constant: T in s, a number or (N,) (0 is no lag; when on,
      every T > 0): torque is then the saturated command tau_sat, followed by the
      applied torque tau_a' = (tau_sat - tau_a) / T from actuator_torque0 (N m,
      (3,) or (N, 3), default zero). Returns (t, omega, actuator_torque),
      actuator_torque shaped as omega.
    * disturbance: N m, (3,) or (N, 3), held over every step and not lagged;
      without the lag it adds to torque at every stage.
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
    if actuator_torque0 is not None and not lagged:
        raise ValueError('actuator_torque0 needs actuator_time_constant > 0')
    full = inertia_products is not None and bool(np.any(np.asarray(inertia_products) != 0.0))
    if lagged:
        n = shape[0] if len(shape) == 2 else 1
        if lag.ndim > 1 or (lag.ndim == 1 and lag.shape != (n,)):
            raise ValueError(f'actuator_time_constant must be a number or ({n},) s')
        if not np.all(np.isfinite(lag) & (lag > 0.0)):
            raise ValueError('actuator_time_constant must be finite and > 0 s for every body '
                             '(0 for no lag at all)')
    models = (inertia_products if full else None, lag if lagged else None,
              actuator_torque0, disturbance)
    times = (t0, h, steps)
    if len(shape) == 2:
        return _simulate_batch(omega0, inertia, torque, times, limit, record, shape, models)
    return _simulate_one(omega0, inertia, torque, times, limit, record, models)


def _simulate_one(omega0, inertia, torque, times, limit, record, models):
    """
    Run :func:`simulate` for one body in the interpreter, step by step.

    times: (t0, h, steps); models: (products, lag, actuator0, disturbance), each None
    when off; the rest as :func:`simulate` checked them.
    """
    t0, h, steps = times
    products, lag, actuator0, disturbance = models
    w = tuple(map(float, omega0))
    j = tuple(map(float, inertia))
    tensor = None if products is None else tuple(rigid_body.InertiaTensor.of(j, products))
    model = rigid_body.principal(j)
    d = (0.0, 0.0, 0.0) if disturbance is None else tuple(map(float, disturbance))
    u = time_constant = None
    if lag is not None:
        u = (0.0, 0.0, 0.0) if actuator0 is None else tuple(map(float, actuator0))
        time_constant = float(lag.reshape(-1)[0])
    out = np.empty((steps + 1, 3)) if record else None
    applied = np.empty((steps + 1, 3)) if record and u is not None else None
    if record:
        out[0] = w
        if applied is not None:
            applied[0] = u
    held = tuple(map(float, torque)) if not callable(torque) else None
    for k in range(steps):
        if held is None:
            t = t0 + k * h
            start, mid, end = (tuple(map(float, torque(s))) for s in (t, t + 0.5 * h, t + h))
        else:
            start = mid = end = held
        if u is None:
            if disturbance is not None:
                # Without the lag the disturbance is part of the torque at every stage.
                start, mid, end = ((s[0] + d[0], s[1] + d[1], s[2] + d[2])
                                   for s in (start, mid, end))
            w = rigid_body.step_body(w, None, (start, mid, end), h, model, tensor, None,
                                     None)[0]
        else:
            w, _, lag, _ = rigid_body.step_body(w, None, (start, mid, end), h, model, tensor,
                                                (u[0], u[1], u[2], time_constant, d[0], d[1],
                                                 d[2]), None)
            u = (lag[0], lag[1], lag[2])
        if limit is not None:
            w = limits.clamp(w, limit)
        if record:
            out[k + 1] = w
            if applied is not None:
                applied[k + 1] = u
    if not record:
        result = (t0 + steps * h, np.array(w))
        return result if u is None else result + (np.array(u),)
    result = (t0 + h * np.arange(steps + 1), out)
    return result if u is None else result + (applied,)


def _simulate_batch(omega0, inertia, torque, times, limit, record, shape, models):
    """
    Run :func:`simulate` for N bodies in the compiled kernel.

    The arguments as :func:`_simulate_one` takes them, and shape (N, 3). The state is
    held as (3, N) rows. A zero-order hold is one kernel call for all steps (chunk by
    chunk, so the rows stay in cache); a callable torque is evaluated here at the stage
    times of every step, and each step is one kernel call.
    """
    t0, h, steps = times
    products, lag, actuator0, disturbance = models
    compiled = _compiled()
    n = shape[0]
    omega = _rows(omega0, shape)
    j = _rows(inertia, shape)
    bound = _NO_LIMIT if limit is None else np.array(limit, dtype=float)
    h = float(h)
    tensor = None if products is None else compiled.tensor_rows(j, _rows(products, shape))
    d = None if disturbance is None else _rows(disturbance, shape)
    u = time_constant = None
    if lag is not None:
        u = _rows(np.zeros(3) if actuator0 is None else actuator0, shape)
        time_constant = np.array(np.broadcast_to(lag, (n,)), dtype=float)
        d = np.zeros((3, n)) if d is None else d
    out = np.empty((steps + 1,) + shape) if record else None
    applied = np.empty((steps + 1,) + shape) if record and u is not None else None
    if record:
        out[0] = omega.T
        if applied is not None:
            applied[0] = u.T
    plain = tensor is None and u is None and d is None
    body = (omega, j, compiled.NO_ORIENTATION, bound)

    def run(t1, t2, t4, count, keep, keep_lag):
        if plain:
            compiled.rk4_rows(body, (t1, t2, t4), h, count, keep)
        else:
            compiled.rk4_model_rows(body, (t1, t2, t4), h, count, keep, tensor,
                                    None if u is None else (u, time_constant, keep_lag), d)

    nothing = _no_record(n)
    if not callable(torque):
        tau = _rows(torque, shape)
        run(tau, tau, tau, steps, out if record else nothing,
            None if u is None else (applied if record else nothing))
    else:
        for k in range(steps):
            t = t0 + k * h
            run(_rows(torque(t), shape), _rows(torque(t + 0.5 * h), shape),
                _rows(torque(t + h), shape), 1, nothing, None if u is None else nothing)
            if record:
                out[k + 1] = omega.T
                if applied is not None:
                    applied[k + 1] = u.T
    if not record:
        result = (t0 + steps * h, np.ascontiguousarray(omega.T))
        return result if u is None else result + (np.ascontiguousarray(u.T),)
    result = (t0 + h * np.arange(steps + 1), out)
    return result if u is None else result + (applied,)
