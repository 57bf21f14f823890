"""
The plant's open-loop studies.

convergence, stability, control-authority, sensitivity, disturbance and
timeseries: the rigid body under the study's torques, no controller.
"""

import numpy as np

from .common import (
    _clamp_text, _omega_columns, _out, _setup_line, _simulate, _steps, _vec, _write_csv,
    CONVERGENCE_REFERENCE_STEP, CONVERGENCE_STEPS, CONVERGENCE_TORQUE, DURATIONS, ERROR_CRITERION,
    Result, SENSITIVITY_TORQUE, SetupError, STUDY_OMEGA0, TIMESERIES_OMEGA0)
from .. import figures
from ...physics import rigid_body
from ...sim import params, profiles


def convergence(setup):
    """
    Plot Fig. 1: the L2 error of omega at t = 1 s against h, with an O(h^4) line.

    omega0 = [1, -2, 0.5] rad/s, constant tau = [0.1, -0.1, 0.05] N m; the
    reference is the same run with h = 1e-5 s. Prints the least-squares slope
    of log(error) against log(h) and the largest h whose error is below
    1e-3 rad/s.
    """
    omega0 = setup.omega0 or STUDY_OMEGA0
    duration = setup.duration or DURATIONS['convergence']
    hs = np.array(CONVERGENCE_STEPS)
    counts = [_steps(duration, h) for h in hs]
    ref_steps = _steps(duration, CONVERGENCE_REFERENCE_STEP)

    def final(h, n, label):
        _, omega = _simulate(setup, omega0, setup.inertia, CONVERGENCE_TORQUE, h, n, label)
        return omega[-1]

    reference = final(CONVERGENCE_REFERENCE_STEP, ref_steps,
                      f'reference run, h = {CONVERGENCE_REFERENCE_STEP:g} s')
    errors = np.array([np.linalg.norm(final(h, n, f'h = {h:g} s') - reference)
                       for h, n in zip(hs, counts)])
    slope = float(np.polyfit(np.log(hs), np.log(errors), 1)[0])
    below = [float(h) for h, e in zip(hs, errors) if e < ERROR_CRITERION]
    largest = max(below) if below else None
    reference_line = errors[0] * (hs / hs[0]) ** 4

    result = Result('convergence', f'L2 error of omega at t = {duration:g} s against h '
                    f'(reference: h = {CONVERGENCE_REFERENCE_STEP:g} s)')
    result.summary = [f'h = {h:<7g} s: error {e:.3e} rad/s' for h, e in zip(hs, errors)]
    result.summary.append(f'fitted slope {slope:.3f} (RK4 is O(h^4): 4 expected)')
    result.summary.append(
        f'largest h with error below {ERROR_CRITERION:g} rad/s: '
        + (f'{largest:g} s' if largest is not None else 'none of the steps tried'))
    result.numbers = {'h': hs.tolist(), 'error': errors.tolist(), 'slope': slope,
                      'largest_h_below_criterion': largest}
    setup_line = (f'omega0 = {_vec(omega0)} rad/s, tau = {_vec(CONVERGENCE_TORQUE)} N m, '
                  f'J = {_vec(setup.inertia)} kg m$^2$, reference run h = '
                  f'{CONVERGENCE_REFERENCE_STEP:g} s, {_clamp_text(setup)}')
    result.figures.append(figures.line_plot(
        _out(setup, 'convergence.png'),
        [{'x': hs, 'y': errors, 'label': 'RK4 error (quadrotor)', 'marker': 'o'},
         {'x': hs, 'y': reference_line, 'label': '$O(h^4)$ reference', 'linestyle': '--'}],
        ('Time step size h (s)', f'L2 norm of error at t = {duration:g} s (rad/s)',
         'RK4 Convergence Study: Quadrotor Dynamics'), setup_line, log='both',
        legend_loc='upper left', xticks=hs))
    result.csv.append(_write_csv(_out(setup, 'convergence.csv'), [
        ('h [s]', hs), ('l2_error [rad/s]', errors),
        ('o_h4_reference [rad/s]', reference_line)]))
    return result


def stability(setup):
    """
    Run zero torque from omega0 = [1, -2, 0.5] rad/s for 5 s: omega, its invariants.

    Prints the omega_x peak, and the largest relative drift of the kinetic
    energy and of |J omega|, which the torque-free body conserves exactly.
    With J_x = J_y the closed form is known (omega_z constant, (omega_x,
    omega_y) turning at (J_z - J_x) / J_x * omega_z): its largest deviation
    is printed too.
    """
    omega0 = setup.omega0 or STUDY_OMEGA0
    duration = setup.duration or DURATIONS['stability']
    h = setup.step_size
    n = _steps(duration, h)
    t, omega = _simulate(setup, omega0, setup.inertia, (0.0, 0.0, 0.0), h, n, 'stability')
    J = np.array(setup.inertia)
    energy = rigid_body.kinetic_energy(omega, J)
    momentum = np.linalg.norm(rigid_body.angular_momentum(omega, J), axis=1)
    energy_drift = float(np.max(np.abs(energy - energy[0])) / energy[0]) if energy[0] else 0.0
    momentum_drift = (float(np.max(np.abs(momentum - momentum[0])) / momentum[0])
                      if momentum[0] else 0.0)
    k = int(np.argmax(omega[:, 0]))

    result = Result('stability', f'zero torque from omega0 = {_vec(omega0)} rad/s for '
                    f'{duration:g} s')
    result.summary = [
        f'omega_x peaks at {omega[k, 0]:.6f} rad/s at t = {t[k]:.2f} s',
        f'omega at t = {t[-1]:g} s: {_vec(np.round(omega[-1], 6))} rad/s',
        f'kinetic energy {energy[0]:.6g} J, largest relative drift {energy_drift:.2e} '
        '(an exact invariant without torque)',
        f'|J omega| {momentum[0]:.6g} N m s, largest relative drift {momentum_drift:.2e} '
        '(an exact invariant without torque)',
    ]
    result.numbers = {'omega_x_peak': float(omega[k, 0]), 'omega_x_peak_time': float(t[k]),
                      'energy_drift': energy_drift, 'momentum_drift': momentum_drift}
    if J[0] == J[1] and setup.max_angular_velocity is None:
        lam = (J[2] - J[0]) / J[0] * omega0[2]
        exact = complex(omega0[0], omega0[1]) * np.exp(1j * lam * t)
        error = float(np.max(np.abs(omega[:, 0] + 1j * omega[:, 1] - exact)))
        result.summary.append(
            f'J_x = J_y: closed form omega_z = {omega0[2]:g} rad/s, omega_x^2 + omega_y^2 = '
            f'{abs(exact[0]) ** 2:g} rad^2/s^2; largest deviation {error:.2e} rad/s')
        result.numbers['closed_form_error'] = error
    result.figures.append(figures.line_plot(
        _out(setup, 'stability.png'),
        [{'x': t, 'y': omega[:, i], 'label': f'$\\omega_{a}$'}
         for i, a in enumerate(figures.AXES)],
        ('Time (s)', 'Angular velocity (rad/s)', 'Stability Test: Zero Torque'),
        _setup_line(setup, omega0), legend_loc='upper left'))
    result.csv.append(_write_csv(_out(setup, 'stability.csv'), [
        ('t [s]', t), *_omega_columns(omega), ('kinetic_energy [J]', energy),
        ('angular_momentum_norm [N m s]', momentum)]))
    return result


def control_authority(setup):
    """
    Apply tau = [T, -T, T/2] N m for each T (0.01, 0.05, 0.1): omega_x over 2 s.

    All T run as one batch. Prints each omega_x peak.
    """
    omega0 = setup.omega0 or STUDY_OMEGA0
    duration = setup.duration or DURATIONS['control-authority']
    h = setup.step_size
    n = _steps(duration, h)
    torques = np.array([[T, -T, T / 2] for T in setup.torques])
    t, omega = _simulate(setup, omega0, setup.inertia, torques, h, n, 'control authority')
    wx = omega[:, :, 0]
    result = Result('control-authority', f'tau = [T, -T, T/2] for T in '
                    f'{", ".join(f"{T:g}" for T in setup.torques)} N m, omega_x over '
                    f'{duration:g} s (one batch of {len(torques)} bodies)')
    peaks = []
    for i, T in enumerate(setup.torques):
        k = int(np.argmax(wx[:, i]))
        peaks.append(float(wx[k, i]))
        result.summary.append(f'T = {T:g} N m: omega_x peaks at {wx[k, i]:.3f} rad/s at '
                              f't = {t[k]:.2f} s, lowest {wx[:, i].min():.3f} rad/s')
    result.numbers = {'torques': list(setup.torques), 'omega_x_peak': peaks,
                      'omega_x_final': wx[-1].tolist()}
    colours = ('blue', 'green', 'red')
    result.figures.append(figures.line_plot(
        _out(setup, 'control_authority.png'),
        [dict(x=t, y=wx[:, i], label=f'$\\tau_x$ = {T:g} N m',
              **({'color': colours[i]} if i < len(colours) else {}))
         for i, T in enumerate(setup.torques)],
        ('Time (s)', r'$\omega_x$ (rad/s)', r'Control Authority: Effect of Torque on $\omega_x$'),
        _setup_line(setup, omega0, ', tau = [T, -T, T/2]'), legend_loc='lower left'))
    result.csv.append(_write_csv(_out(setup, 'control_authority.csv'), [
        ('t [s]', t), *[(f'omega_x_T{T:g} [rad/s]', wx[:, i])
                        for i, T in enumerate(setup.torques)]]))
    return result


def sensitivity(setup):
    """
    Vary J_x over 0.001, 0.002, 0.004 kg m^2 under tau = [0.1, 0, 0] N m: omega_x, 2 s.

    All J_x run as one batch; J_y and J_z come from the set-up's inertia. An
    inertia that breaks the rigid-body triangle inequality (the study's J_x =
    0.001 with J_y = 0.002, J_z = 0.004 does) is run as the study ran it and
    flagged in the summary and the legend.
    """
    omega0 = setup.omega0 or STUDY_OMEGA0
    duration = setup.duration or DURATIONS['sensitivity']
    h = setup.step_size
    n = _steps(duration, h)
    _, jy, jz = setup.inertia
    inertias = np.array([[jx, jy, jz] for jx in setup.jx])
    if not np.all(np.isfinite(inertias)) or np.any(inertias <= 0):
        raise SetupError(f'every J_x must be finite and > 0 (kg m^2), got {list(setup.jx)}')
    t, omega = _simulate(setup, omega0, inertias, SENSITIVITY_TORQUE, h, n, 'sensitivity')
    wx = omega[:, :, 0]
    result = Result('sensitivity', f'J_x in {", ".join(f"{j:g}" for j in setup.jx)} kg m^2 '
                    f'with tau = {_vec(SENSITIVITY_TORQUE)} N m, omega_x over {duration:g} s '
                    f'(one batch of {len(inertias)} bodies)')
    labels = []
    for i, jx in enumerate(setup.jx):
        label = f'$J_x$ = {jx:g} kg m$^2$'
        try:
            params.validate({'inertia': list(inertias[i])})
        except params.ParameterError as error:
            result.summary.append(f'note: J = {_vec(inertias[i])} is not a rigid body '
                                  f'({error.rule}); run as the study ran it')
            label += ' (not a rigid body)'
        labels.append(label)
        result.summary.append(f'J_x = {jx:g} kg m^2: omega_x = {wx[-1, i]:.3f} rad/s at '
                              f't = {t[-1]:g} s, peak {wx[:, i].max():.3f} rad/s')
    result.numbers = {'jx': list(setup.jx), 'omega_x_final': wx[-1].tolist(),
                      'omega_x_peak': wx.max(axis=0).tolist()}
    result.figures.append(figures.line_plot(
        _out(setup, 'sensitivity.png'),
        [{'x': t, 'y': wx[:, i], 'label': labels[i]} for i in range(len(labels))],
        ('Time (s)', r'$\omega_x$ (rad/s)',
         r'Parameter Sensitivity: Effect of $J_x$ on $\omega_x$'),
        f'omega0 = {_vec(omega0)} rad/s, tau = {_vec(SENSITIVITY_TORQUE)} N m, '
        f'J_y, J_z = {jy:g}, {jz:g} kg m$^2$, h = {h:g} s, {_clamp_text(setup)}',
        legend_loc='upper left'))
    result.csv.append(_write_csv(_out(setup, 'sensitivity.csv'), [
        ('t [s]', t), *[(f'omega_x_Jx{jx:g} [rad/s]', wx[:, i])
                        for i, jx in enumerate(setup.jx)]]))
    return result


def disturbance(setup):
    """
    Apply the study's gust, [0, 0.1, 0] N m from 0.5 s to 0.6 s, from omega0 over 2 s.

    The gust run and the same body without the gust run as one batch of two.
    Prints omega_y at the window's edges, the change it leaves at the end of
    the run, and |delta (omega_x, omega_y)| after the window, which stays
    constant without control when J_x = J_y (the difference only turns).
    """
    omega0 = setup.omega0 or STUDY_OMEGA0
    duration = setup.duration or DURATIONS['disturbance']
    gust = setup.gust or profiles.from_dict({'profile': 'gust'})
    if gust.kind != 'gust':
        raise SetupError(f"the disturbance study needs a 'gust' profile, got '{gust.kind}'")
    h = setup.step_size
    n = _steps(duration, h)
    zero = np.zeros(3)

    def torque(t):
        return np.array([gust(t), zero])
    t, omega = _simulate(setup, omega0, setup.inertia, torque, h, n, 'disturbance')
    wy, free_y = omega[:, 0, 1], omega[:, 1, 1]
    start, end = gust.values['start'], gust.values['end']
    at_start = min(int(np.searchsorted(t, start)), len(t) - 1)   # first sample at or after
    after = min(int(np.searchsorted(t, end)), len(t) - 1)
    diff_norm = np.linalg.norm(omega[:, 0, :2] - omega[:, 1, :2], axis=1)
    past = diff_norm[after:]
    # The impulse as RK4 integrates it: Simpson's weights on the stage-time samples.
    stages = gust.sample(np.concatenate([t[:-1], t[:-1] + 0.5 * h, t[1:]]))[:, 1]
    seen = h / 6 * (stages[:n].sum() + 4 * stages[n:2 * n].sum() + stages[2 * n:].sum())
    impulse = gust.values['torque'][1] * (end - start) / setup.inertia[1]
    change = float(wy[-1] - free_y[-1])

    result = Result('disturbance', f'{gust.describe()} from omega0 = {_vec(omega0)} rad/s '
                    f'over {duration:g} s')
    result.summary = [
        f'omega_y {wy[at_start]:.3f} rad/s at t = {t[at_start]:.2f} s, {wy[after]:.3f} rad/s '
        f'at t = {t[after]:.2f} s: a jump of {wy[after] - wy[at_start]:+.3f} rad/s '
        f'(tau_y (end - start) / J_y = {impulse:.3f} rad/s; as RK4 samples it: '
        f'{seen / setup.inertia[1]:.3f} rad/s)',
        f'at t = {t[-1]:g} s omega_y = {wy[-1]:.3f} rad/s against {free_y[-1]:.3f} rad/s '
        f'without the gust: a permanent change of {change:+.3f} rad/s',
        f'|delta (omega_x, omega_y)| from t = {t[after]:.2f} s on: {past.min():.6f} to '
        f'{past.max():.6f} rad/s (no control: the disturbance stays)',
    ]
    result.numbers = {'omega_y_start': float(wy[at_start]), 'omega_y_end': float(wy[after]),
                      'omega_y_change_final': change, 'impulse_over_jy': impulse,
                      'rk4_impulse_over_jy': float(seen / setup.inertia[1]),
                      'diff_norm_after_min': float(past.min()),
                      'diff_norm_after_max': float(past.max()),
                      'omega_y_peak': float(wy.max()), 'omega_y_final': float(wy[-1])}
    result.figures.append(figures.line_plot(
        _out(setup, 'disturbance.png'),
        [{'x': t, 'y': wy, 'label': r'$\omega_y$ (affected by gust)', 'color': 'orange'},
         {'x': t, 'y': free_y, 'label': r'$\omega_y$ without the gust', 'color': 'grey',
          'linestyle': ':'}],
        ('Time (s)', 'Angular velocity (rad/s)',
         r'Disturbance Rejection: Impulse Torque on $\omega_y$'),
        _setup_line(setup, omega0, f', {gust.describe()}'),
        shade=(start, end, 'Disturbance'), legend_loc='lower right'))
    result.csv.append(_write_csv(_out(setup, 'disturbance.csv'), [
        ('t [s]', t), ('tau_y [N m]', gust.sample(t)[:, 1]),
        *_omega_columns(omega[:, 0]), *_omega_columns(omega[:, 1], '_without_gust')]))
    return result


def _work(t, power):
    """Integrate power (W) over t (s) with Simpson's rule (trapezoid for an odd interval)."""
    n = len(t) - 1
    if n < 2:
        return float(np.trapezoid(power, t))
    m = n - (n % 2)
    h = t[1] - t[0]
    simpson = h / 3 * (power[0] + 4 * power[1:m:2].sum() + 2 * power[2:m - 1:2].sum()
                       + power[m])
    return float(simpson + (np.trapezoid(power[m:], t[m:]) if m < n else 0.0))


def timeseries(setup):
    """
    Plot Figs. 2-5: omega, torque, angular acceleration, kinetic energy over time.

    The torque is the profile (default: the study's phase-shifted sinusoid,
    0.05 N m, 1 Hz, phases 0, 2 pi / 3, 4 pi / 3) evaluated at the RK4 stage
    times, from omega0 = [0, 0, 0.5] rad/s. Kinetic energy is not conserved
    under torque: its change equals the work of the torques, which is printed.
    """
    omega0 = setup.omega0 or TIMESERIES_OMEGA0
    duration = setup.duration or DURATIONS['timeseries']
    profile = setup.profile or profiles.from_dict({'profile': 'sinusoid'})
    h = setup.step_size
    n = _steps(duration, h)
    t, omega = _simulate(setup, omega0, setup.inertia, profile, h, n, 'timeseries')
    J = np.array(setup.inertia)
    torque = profile.sample(t)
    alpha = rigid_body.angular_acceleration(omega, J, torque)
    energy = rigid_body.kinetic_energy(omega, J)
    work = _work(t, np.sum(torque * omega, axis=1))
    gained = float(energy[-1] - energy[0])

    result = Result('timeseries', f'{profile.describe()} from omega0 = {_vec(omega0)} rad/s '
                    f'over {duration:g} s')
    result.summary = [
        'peak |omega| per axis: ' + _vec(np.round(np.abs(omega).max(axis=0), 3)) + ' rad/s',
        'peak |d omega/dt| per axis: ' + _vec(np.round(np.abs(alpha).max(axis=0), 2))
        + ' rad/s^2',
        f'kinetic energy from {energy[0]:.6g} J, between {energy.min():.6g} and '
        f'{energy.max():.6g} J, {energy[-1]:.6g} J at t = {t[-1]:g} s: not conserved, the '
        "torques do work (the study's Fig. 5 text says energy-conserving; only the "
        'torque-free run conserves it)',
        f'E(end) - E(0) = {gained:.6g} J; work of the torques, integral of tau . omega dt '
        f'(Simpson) = {work:.6g} J',
    ]
    result.numbers = {'energy_min': float(energy.min()), 'energy_max': float(energy.max()),
                      'energy_gained': gained, 'work': work}
    setup_line = _setup_line(setup, omega0) + f'\ntorque: {profile.describe()}, at RK4 stage times'
    written = figures.timeseries_figures(
        setup.out, setup_line, figures.Timeseries(
            angular_velocity=(t, omega), torque=(t, torque), angular_acceleration=(t, alpha),
            kinetic_energy=(t, energy)),
        energy_note=' (not conserved: the torques do work)')
    result.figures.extend(written.values())
    result.csv.append(_write_csv(_out(setup, 'timeseries.csv'), [
        ('t [s]', t), *_omega_columns(omega),
        *[(f'tau_{a} [N m]', torque[:, i]) for i, a in enumerate(figures.AXES)],
        *[(f'domega_{a}_dt [rad/s^2]', alpha[:, i]) for i, a in enumerate(figures.AXES)],
        ('kinetic_energy [J]', energy)]))
    return result
