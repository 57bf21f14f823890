r"""
The package's reference cascade as a compiled law (``controller.kind: compiled``).

The very functions of :mod:`quad_attitude_sim.control.controller` that the campaign
kernel compiles, called for one vehicle through the law's generic signature
``law(t, x, p, s, u) -> saturated``: so its campaign's table is the reference campaign's
bit for bit (a test). Its first stage, the attitude error and its rotation scale, is the
kernel's (``ATTITUDE_ERROR``: x[11:15] and x[15], computed for a chunk of vehicles at
once); the law takes the rate command and the rate PID from there. Its state s: the
rate integral (N m), the last rate (rad/s) and the samples taken.

    study campaign --config config/campaign.yaml \\
        --controller compiled:examples.compiled_cascade:law
"""

import numba
from quad_attitude_sim.control import batch  # noqa: F401 (registers the law's functions)
from quad_attitude_sim.control import controller

_AXES = ('x', 'y', 'z')
# p's columns: the sampled gains, the controller's fixed limits, the step and the gap.
PARAMETERS = tuple(f'{name}.{a}' for name in (
    'attitude_gain', 'rate_gain', 'rate_integral_gain', 'rate_derivative_gain',
    'controller.integral_limit', 'controller.max_rate_setpoint', 'controller.max_torque',
    'controller.inertia') for a in _AXES) + (
    'controller.feed_forward', 'controller.anti_windup', 'vehicle.step_ns',
    'controller.max_update_interval_ns')
STATE = 7
# x[11:15] the attitude error q_e, x[15] its rotation scale (the kernel's passes).
ATTITUDE_ERROR = True


@numba.njit(error_model='numpy', inline='always')
def _triple(p, j):
    return (p[j], p[j + 1], p[j + 2])


@numba.njit(error_model='numpy', inline='always')
def law(t, x, p, s, u):
    """Write the cascade's torque into u (N m); return whether an axis saturated."""
    gains = (_triple(p, 0), _triple(p, 3), _triple(p, 6), _triple(p, 9), _triple(p, 12),
             _triple(p, 15), _triple(p, 18), _triple(p, 21))
    step_ns, max_ns = int(p[26]), int(p[27])
    k = int(s[6])
    rate = (x[4], x[5], x[6])
    if k == 0:
        fresh, dt = True, 0.0
    else:
        fresh, dt = controller.update_timing(k * step_ns, (k - 1) * step_ns, max_ns)
    command = controller.rate_command((x[11], x[12], x[13], x[14]), x[15], gains[0],
                                      gains[5])
    out, integral, cut = controller.rate_control(
        (fresh, dt), command, rate, ((s[3], s[4], s[5]), (s[0], s[1], s[2])), gains,
        (p[24] != 0.0, p[25] != 0.0))
    u[0], u[1], u[2] = out
    s[0], s[1], s[2] = integral
    s[3], s[4], s[5] = rate
    s[6] = k + 1
    return cut[0] or cut[1] or cut[2]
