"""
The simulator's step against the bare RK4 step inside it, for ``make bench``.

:meth:`Simulator.step` on the study's body, the torque held over the whole run and
nothing saturated or clamped, against :func:`rigid_body.rk4_step_attitude` alone on the
same trajectory, timed the way ``bench.py`` times ``rk4_step``: each variant runs
``steps`` steps per repeat, repeats interleaved round-robin after a warm-up, so that
load on the machine falls on every variant alike. The ratio of the medians is the
cost of everything a step does besides integrating: the held inputs, the rate clamp,
the outputs (angular acceleration, kinetic energy), the divergence check, the
counters and the invariant tracking, and the result.

The ideal plant is the target's case. The actuator lag, the full inertia tensor and a
torque-free run (whose every step tracks the energy and momentum drift) are extra
rows, also divided by the bare ideal step: they show what those paths cost, with no
target. The bench checks that the ideal simulator's trajectory is the bare step's,
bit for bit (so the clamp never acted), and that no step saturated or clamped.
"""

from quad_attitude_sim.physics import rigid_body
from quad_attitude_sim.sim import params, simulator

__all__ = ['RATIO', 'bench_simulator_step', 'figures', 'rows']

STUDY_J = (0.002, 0.002, 0.004)
OMEGA0 = (1.0, -2.0, 0.5)
# bench.py's torque: far below max_torque, and a long trajectory stays far below the
# rate clamp (about 1 rad/s gained per 20 s).
TORQUE = (1e-4, -1e-4, 5e-5)
ORIGIN = (0.0, 0.0, 0.0, 1.0)
# Longer than any run here (20,000 steps are 250 s), so the command is held throughout
# and every step still checks its expiry as the node's default does.
HOLD_S = 3600.0

# The variants: name, parameter changes from the defaults, torque command.
VARIANTS = (
    ('ideal', {}, TORQUE),
    ('lag', {'actuator_time_constant': 0.02}, TORQUE),
    ('tensor', {'inertia_products': [1e-4, 0.0, 0.0]}, TORQUE),
    ('torque_free', {}, (0.0, 0.0, 0.0)),
)
RATIO = 'simulator_step / rk4_step_attitude'


def bare_steps(n, omega, q, inertia, torque, h):
    """Take n steps of :func:`rigid_body.rk4_step_attitude`; return (omega, orientation)."""
    step = rigid_body.rk4_step_attitude
    for _ in range(n):
        omega, q = step(omega, q, inertia, torque, h)
    return omega, q


def simulator_steps(sim, torque, n):
    """Reset sim, hold torque (N m) and take n steps; return the last StepResult."""
    sim.reset()
    sim.command_torque(torque)
    step = sim.step
    for _ in range(n):
        result = step()
    return result


def make_simulator(changes):
    """Return a Simulator of the study's body from OMEGA0, the command held HOLD_S s."""
    p = params.defaults().with_changes(
        inertia=list(STUDY_J), initial_angular_velocity=list(OMEGA0), command_timeout=HOLD_S,
        **changes)
    return simulator.Simulator(p)


def bench_simulator_step(steps, repeats, interleaved):
    """
    Return microseconds per step of each simulator variant and of the bare step.

    interleaved is bench.py's ``_interleaved(variants, repeats)``; each figure is the
    stats of ``steps``-step runs, per step.
    """
    h = params.defaults().step_ns / 1e9
    sims = {name: (make_simulator(changes), torque) for name, changes, torque in VARIANTS}
    variants = {'rk4_step_attitude': lambda: bare_steps(steps, OMEGA0, ORIGIN, STUDY_J, TORQUE, h)}
    for name, (sim, torque) in sims.items():
        variants[name] = (lambda sim=sim, torque=torque: simulator_steps(sim, torque, steps))
    seconds, finals = interleaved(variants, repeats)
    result = {name: [s / steps * 1e6 for s in seconds[name]] for name in variants}
    ideal = finals['ideal']
    result['steps'] = steps
    result['same_bits'] = (ideal.angular_velocity, ideal.orientation) == finals[
        'rk4_step_attitude']
    result['saturated_or_clamped'] = any(
        finals[name].saturated or finals[name].clamped for name in sims)
    return result


def figures(raw, stats):
    """Return (per-step medians in us by variant, ratios to the bare step by name)."""
    us = {name: stats(raw[name])['median']
          for name in ('rk4_step_attitude',) + tuple(v[0] for v in VARIANTS)}
    bare = us['rk4_step_attitude']
    ratios = {RATIO: us['ideal'] / bare}
    for name, _, _ in VARIANTS[1:]:
        ratios[f'simulator_step {name} / rk4_step_attitude'] = us[name] / bare
    return us, ratios


def rows(raw, ratios, stats, row):
    """Return the table lines; row(name, stats, unit, note) is bench.py's formatter."""
    lines = [row('Simulator.step (ideal, torque held)', stats(raw['ideal']), 'us/step',
                 f'{ratios[RATIO]:.2f} x rk4_step_attitude')]
    for name, changes, _ in VARIANTS[1:]:
        label = ', '.join(f'{k} {v}' for k, v in changes.items()) or 'no torque'
        lines.append(row(f'Simulator.step ({name})', stats(raw[name]), 'us/step',
                         f'{ratios[f"simulator_step {name} / rk4_step_attitude"]:.2f} x '
                         f'rk4_step_attitude; {label}'))
    lines.append(row('rk4_step_attitude (bare)', stats(raw['rk4_step_attitude']), 'us/step',
                     f'same bits as Simulator.step: {raw["same_bits"]}, saturated or '
                     f'clamped: {raw["saturated_or_clamped"]}'))
    return lines
