"""
The single-body steps of ``make bench``: the RK4 step and the simulator's step.

* ``rk4_step_us``: one single-body zero-order-hold RK4 step through
  :func:`rigid_body.rk4_step` (:func:`project_steps`), against the same step the
  way the reference study writes it (:func:`baselines.numpy_steps`) and against a
  hand-unrolled plain-float loop (:func:`baselines.plain_float_steps`), the floor
  for Python. Each is timed over a trajectory of many steps; the three give the
  same bits.
* ``simulator_step_us``: :meth:`Simulator.step` on the study's body, the torque
  held over the whole run and nothing saturated or clamped, against
  :func:`rigid_body.rk4_step_attitude` alone on the same trajectory. The ratio of
  the medians is the cost of everything a step does besides integrating: the held
  inputs, the rate clamp, the outputs (angular acceleration, kinetic energy), the
  divergence check, the counters and the invariant tracking, and the result.

Each variant runs ``steps`` steps per repeat, repeats interleaved round-robin
after a warm-up (:func:`common.interleaved`), so that load on the machine falls
on every variant alike; figures are microseconds per step.

The ideal plant is the target's case. The actuator lag, the full inertia tensor and a
torque-free run (whose every step tracks the energy and momentum drift) are extra
rows, also divided by the bare ideal step: they show what those paths cost, with no
target. The bench checks that the ideal simulator's trajectory is the bare step's,
bit for bit (so the clamp never acted), and that no step saturated or clamped.
"""

from quad_attitude_sim.physics import rigid_body
from quad_attitude_sim.sim import params, simulator

from .baselines import numpy_steps, plain_float_steps
from .common import H, interleaved, OMEGA0, stats, STUDY_J, table_row, TORQUE

__all__ = ['RATIO', 'bench_rk4_step', 'bench_simulator_step', 'figures', 'rows']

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


# Single-body RK4 -------------------------------------------------------------------


def project_steps(n, omega, inertia, torque, h):
    """Take n steps through the public core API; return the final omega."""
    step = rigid_body.rk4_step
    for _ in range(n):
        omega = step(omega, inertia, torque, h)
    return tuple(omega)


def bench_rk4_step(steps, repeats):
    """Return microseconds per single-body step for the project, the study's numpy, floats."""
    variants = {
        name: (lambda f=f: f(steps, OMEGA0, STUDY_J, TORQUE, H))
        for name, f in (('project', project_steps), ('numpy_baseline', numpy_steps),
                        ('plain_float', plain_float_steps))}
    seconds, finals = interleaved(variants, repeats)
    result = {name: stats([s / steps * 1e6 for s in seconds[name]]) for name in variants}
    result['steps'] = steps
    # All three do the same operations in the same order, so they must agree to the bit.
    result['same_bits'] = len(set(finals.values())) == 1
    return result


# Simulator.step --------------------------------------------------------------------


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


def bench_simulator_step(steps, repeats):
    """
    Return microseconds per step of each simulator variant and of the bare step.

    Each figure is the list of ``steps``-step runs' times, per step.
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


def figures(raw, out, ratios):
    """Add the step timings (us per step) to the report, out, and their ratios to ratios."""
    if 'rk4' in raw:
        r = raw['rk4']
        out['rk4_step_us'] = {k: r[k]['median'] for k in
                              ('project', 'numpy_baseline', 'plain_float')}
        ratios['rk4_step project / numpy_baseline'] = (r['project']['median'] /
                                                       r['numpy_baseline']['median'])
        ratios['rk4_step project / plain_float'] = (r['project']['median'] /
                                                    r['plain_float']['median'])
    if 'step' in raw:
        step = raw['step']
        us = {name: stats(step[name])['median']
              for name in ('rk4_step_attitude',) + tuple(v[0] for v in VARIANTS)}
        bare = us['rk4_step_attitude']
        ratios[RATIO] = us['ideal'] / bare
        for name, _, _ in VARIANTS[1:]:
            ratios[f'simulator_step {name} / rk4_step_attitude'] = us[name] / bare
        out['simulator_step_us'] = us


def rows(raw, ratios):
    """Return the table lines of the step figures."""
    lines = []
    if 'rk4' in raw:
        r = raw['rk4']
        lines.append(table_row(
            'rk4_step project', r['project'], 'us/step',
            f'{ratios["rk4_step project / numpy_baseline"]:.3f} x numpy_baseline, '
            f'{ratios["rk4_step project / plain_float"]:.2f} x plain_float'))
        lines.append(table_row('rk4_step numpy_baseline (study style)', r['numpy_baseline'],
                               'us/step'))
        lines.append(table_row('rk4_step plain_float (floor)', r['plain_float'], 'us/step',
                               f'same bits: {r["same_bits"]}'))
    if 'step' not in raw:
        return lines
    raw = raw['step']
    lines.append(table_row('Simulator.step (ideal, torque held)', stats(raw['ideal']), 'us/step',
                           f'{ratios[RATIO]:.2f} x rk4_step_attitude'))
    for name, changes, _ in VARIANTS[1:]:
        label = ', '.join(f'{k} {v}' for k, v in changes.items()) or 'no torque'
        lines.append(table_row(
            f'Simulator.step ({name})', stats(raw[name]), 'us/step',
            f'{ratios[f"simulator_step {name} / rk4_step_attitude"]:.2f} x '
            f'rk4_step_attitude; {label}'))
    lines.append(table_row(
        'rk4_step_attitude (bare)', stats(raw['rk4_step_attitude']), 'us/step',
        f'same bits as Simulator.step: {raw["same_bits"]}, saturated or '
        f'clamped: {raw["saturated_or_clamped"]}'))
    return lines
