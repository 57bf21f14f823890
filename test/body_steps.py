"""
One RK4 step of one body under a given model: what the tests step the package against.

Each is :func:`quad_attitude_sim.physics.rigid_body.step_body` called for one model, as
the package's own paths call it; importable from every test (test/conftest.py puts this
folder on the path).
"""

from quad_attitude_sim.physics import quaternion
from quad_attitude_sim.physics.rigid_body import _models, principal, step_body


def rk4_step_timed(omega, inertia, torque_of_t, t, h):
    """
    Advance omega (rad/s) from time t by one RK4 step of h seconds.

    torque_of_t(t) gives the torque in N m at time t (s); it is evaluated at the
    RK4 stage times t, t + h/2 and t + h, as the study's offline runs do.
    """
    start = tuple(torque_of_t(t))
    mid = tuple(torque_of_t(t + 0.5 * h))
    end = tuple(torque_of_t(t + h))
    return step_body(tuple(omega), None, (start, mid, end), h, principal(inertia), None, None,
                     None)[0]


def rk4_step_model(omega, orientation, model, torque, h):
    """
    Advance omega (rad/s) and the attitude by one zero-order-hold RK4 step of h s.

    model: an :class:`InertiaTensor` (the full-inertia plant) or a
    :class:`PrincipalInertia`; torque in N m, held over the step. Returns (omega,
    orientation), the quaternion renormalised; with a PrincipalInertia it is bit for
    bit :func:`rk4_step_attitude`'s.
    """
    inertia, tensor = _models(model)
    s = tuple(torque)
    new_omega, q, _, _ = step_body(tuple(omega), tuple(orientation), (s, s, s), h, inertia,
                                   tensor, None, None)
    return new_omega, quaternion.normalize(*q)


def rk4_step_lagged(omega, orientation, actuator_torque, model, command, disturbance,
                    time_constant, h):
    """
    Advance omega, the attitude and the lagged actuator torque by one RK4 step of h s.

    The extended state is (omega, tau_a): omega' = f(omega, tau_a + tau_d) by the
    model's Euler equations and tau_a' = (tau_sat - tau_a) / T, with command =
    tau_sat (N m, already saturated) and disturbance = tau_d (N m, not lagged) held
    over the step, T = time_constant > 0 in s (see :func:`step_body`). Returns
    (omega, orientation, actuator_torque), the quaternion renormalised.
    """
    inertia, tensor = _models(model)
    ux, uy, uz = actuator_torque
    dx, dy, dz = disturbance
    s = tuple(command)
    new_omega, q, lag, _ = step_body(tuple(omega), tuple(orientation), (s, s, s), h, inertia,
                                     tensor, (ux, uy, uz, time_constant, dx, dy, dz), None)
    return new_omega, quaternion.normalize(*q), (lag[0], lag[1], lag[2])
