"""
The fidelity models' studies.

fidelity (the closed loop, ideal against each model in turn) and allan (the
Allan deviation of the simulated gyro), with the open-loop plant driver.
"""

import math

import numpy as np

from .common import (
    _out, _setup_line, _steps, _vec, _write_csv, ALLAN_MIN_CLUSTERS, ALLAN_POINTS_PER_DECADE,
    DURATIONS, FIDELITY_HOLD_FROM, FIDELITY_LAG, FIDELITY_SEED, FIDELITY_TORQUE_WINDOW,
    FIDELITY_TURBULENCE, Result, SetupError, TIMESERIES_OMEGA0)
from .loop import _loop_line, closed_loop_setpoint, loop_params
from .. import figures
from ...control.closed_loop import run_closed_loop
from ...physics import quaternion
from ...sim import params, profiles, sensors
from ...sim.simulator import Simulator


def open_loop_command(profile):
    """
    Return command(t, result) -> torque (N m): the profile at the step's start time t (s).

    The open-loop source of :func:`run_plant`; it ignores the step result. A
    closed-loop controller takes the same place, reading the last result's
    measured rate (``measured_angular_velocity``) and attitude.
    """
    def command(t, result):
        return profile(t)
    return command


def run_plant(sim_params, command, steps, disturbance=None):
    """
    Drive :class:`~.simulator.Simulator` for steps, the way attitude_sim does (ZOH per step).

    Before each step, command(t, last result or None) gives the torque command
    (N m, saturated by the simulator) and disturbance(t), if given, the external
    torque (N m), both at the step's start time t (s). Returns a dict of arrays
    over the steps 0..steps: ``t`` (s), ``omega`` (truth, rad/s),
    ``measured`` (the gyro, rad/s), ``orientation`` ([x, y, z, w]),
    ``applied`` (control torque, tau_a when lagged, N m) and ``disturbance``
    (N m); row 0 is the initial state.
    """
    sim = Simulator(sim_params)
    h = sim_params.step_size
    rows = {'omega': [sim.angular_velocity], 'measured': [sim.angular_velocity],
            'orientation': [sim.orientation], 'applied': [(0.0, 0.0, 0.0)],
            'disturbance': [(0.0, 0.0, 0.0)]}
    result = None
    for k in range(steps):
        t = k * h
        sim.command_torque(command(t, result))
        if disturbance is not None:
            sim.apply_disturbance(disturbance(t))
        result = sim.step()
        rows['omega'].append(result.angular_velocity)
        rows['measured'].append(result.measured_angular_velocity)
        rows['orientation'].append(result.orientation)
        rows['applied'].append(result.applied_torque)
        rows['disturbance'].append(result.disturbance_torque)
    out = {name: np.array(values) for name, values in rows.items()}
    out['t'] = h * np.arange(steps + 1)
    return out


def attitude_error(q, reference):
    """Return the rotation angle (rad) from reference to q, row by row ((n, 4) each)."""
    conj = reference * np.array([-1.0, -1.0, -1.0, 1.0])
    e = quaternion.multiply_arrays(conj, q)
    return 2.0 * np.arctan2(np.linalg.norm(e[:, :3], axis=1), np.abs(e[:, 3]))


def integrate_rates(q0, rates, h):
    """
    Return the attitude (n + 1, 4) from q0 by holding each body rate (rad/s) for h s.

    What an estimator that integrates the gyro alone computes: each step turns
    by the exact rotation exp(omega h) of the held rate.
    """
    out = [np.asarray(q0, dtype=float)]
    for w in rates:
        angle = float(np.linalg.norm(w)) * h
        if angle == 0.0:
            turn = np.array([0.0, 0.0, 0.0, 1.0])
        else:
            axis = np.asarray(w) / np.linalg.norm(w)
            turn = np.append(math.sin(0.5 * angle) * axis, math.cos(0.5 * angle))
        q = quaternion.multiply_arrays(out[-1], turn)
        out.append(q / np.linalg.norm(q))
    return np.array(out)


def _rms(values):
    values = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(values * values)))


def _fidelity_cases(h, noise, walk):
    """Return the fidelity study's cases: (legend, description, parameter changes, profile)."""
    turbulence = profiles.from_dict(dict(FIDELITY_TURBULENCE, sample_time=h))
    gyro = {'gyro_noise_density': noise, 'gyro_bias_random_walk': walk,
            'noise_seed': FIDELITY_SEED}
    lag = {'actuator_time_constant': FIDELITY_LAG}
    gyro_text = f'gyro N = {noise:.3g} rad/s/sqrt(Hz), B = {walk:.3g} rad/s^2/sqrt(Hz)'
    return [('ideal', 'ideal plant', {}, None),
            ('lag', f'actuator lag T = {FIDELITY_LAG:g} s', lag, None),
            ('gyro', gyro_text, gyro, None),
            ('turbulence', f'{turbulence.describe()} on the disturbance', {}, turbulence),
            ('all three', 'lag, gyro and turbulence', {**lag, **gyro}, turbulence)]


def _as_plant_run(run):
    """Return a closed-loop run in the form run_plant returns (control torque acting at t_k)."""
    return {'t': run.time, 'omega': run.angular_velocity,
            'measured': run.measured_angular_velocity, 'orientation': run.orientation,
            'applied': run.control_torque, 'disturbance': run.disturbance,
            'setpoint': run.attitude_setpoint}


def fidelity(setup):
    """
    Run the plant ideal, then with each fidelity model, then with all three.

    The cases: ideal; the actuator lag T = 0.02 s; the gyro (MPU-6000 density;
    the bias walk of ``--gyro``); the turbulence profile on the disturbance; all
    three. By default in the closed loop of ``closed-loop`` (attitude_controller's
    law on attitude_sim's vehicle, its 30 degree steps of roll, pitch and yaw
    from rest, 10 s), the controller consuming what imu carries, the gyro's
    reading: so the gyro noise moves the plant through the controller. Prints
    per case the attitude's RMS deviation from the ideal run, the rate and
    torque RMS differences, and the RMS error to the setpoint over the hold
    after the last step (from FIDELITY_HOLD_FROM s).

    ``--open-loop``: the set-up of ``timeseries`` (the study's phase-shifted
    sinusoid from omega0 = [0, 0, 0.5] rad/s), stepped by the simulator as
    attitude_sim steps it (each command held over a step, saturated at 0.1 N m);
    there the gyro does not move the plant, so for it the error plotted is that
    of the attitude an estimator integrating the gyro alone would compute.
    """
    noise, walk = setup.gyro
    duration = setup.duration or DURATIONS['fidelity']
    closed = not setup.open_loop
    if closed:
        base, controller = loop_params(setup)
        h = base.step_size
        n = _steps(duration, h)
        setpoint = closed_loop_setpoint()
        cases = _fidelity_cases(h, noise, walk)
        runs = [_as_plant_run(run_closed_loop(base.with_changes(**changes), controller, n,
                                              attitude_setpoint=setpoint,
                                              disturbance=disturbance))
                for _, _, changes, disturbance in cases]
        title = (f'{setpoint.describe()}, from rest at level, {duration:g} s, in the closed '
                 "loop (attitude_controller's law on attitude_sim's vehicle, fed the imu's "
                 'gyro reading), ideal against each fidelity model')
        setup_line = _loop_line(base, controller) + f'\nsetpoint: {setpoint.describe()}'
    else:
        omega0 = setup.omega0 or TIMESERIES_OMEGA0
        h = setup.step_size
        n = _steps(duration, h)
        profile = setup.profile or profiles.from_dict({'profile': 'sinusoid'})
        clamp = setup.max_angular_velocity or (1e300,) * 3
        base = params.defaults().with_changes(
            inertia=list(setup.inertia), step_size=h, initial_angular_velocity=list(omega0),
            command_timeout=0.0, max_angular_velocity=list(clamp))
        cases = _fidelity_cases(h, noise, walk)
        command = open_loop_command(profile)
        runs = [run_plant(base.with_changes(**changes), command, n, disturbance)
                for _, _, changes, disturbance in cases]
        title = (f'{profile.describe()} from omega0 = {_vec(omega0)} rad/s over {duration:g} s '
                 'through the plant, open loop, ideal against each fidelity model')
        setup_line = (_setup_line(setup, omega0) + f'\nopen loop: {profile.describe()}, held '
                      'over each step, saturated at 0.1 N m')
    ideal = runs[0]
    t = ideal['t']
    hold = t >= FIDELITY_HOLD_FROM
    result = Result('fidelity', title)
    series_error, series_torque, columns = [], [], [('t [s]', t)]
    result.numbers = {'cases': [], 'closed_loop': closed}
    styles = ('-', '--', '-.', ':', '-')
    colours = ('black', 'tab:orange', 'tab:green', 'tab:red', 'tab:purple')
    for i, ((label, description, changes, disturbance), run) in enumerate(zip(cases, runs)):
        deviation = attitude_error(run['orientation'], ideal['orientation'])
        rate_error = np.linalg.norm(run['omega'] - ideal['omega'], axis=1)
        torque = run['applied'] + run['disturbance']
        torque_error = np.linalg.norm(torque - ideal['applied'], axis=1)
        gyro_error = np.linalg.norm(run['measured'] - run['omega'], axis=1)
        numbers = {'label': description, 'attitude_rms_deg': math.degrees(_rms(deviation)),
                   'attitude_final_deg': math.degrees(float(deviation[-1])),
                   'rate_rms': _rms(rate_error), 'torque_rms': _rms(torque_error),
                   'gyro_rms': _rms(gyro_error)}
        line = (f'{i} {label}: attitude vs ideal RMS {numbers["attitude_rms_deg"]:.3g} deg '
                f'({numbers["attitude_final_deg"]:.3g} deg at {t[-1]:g} s), rate RMS '
                f'{numbers["rate_rms"]:.3g} rad/s, torque RMS {numbers["torque_rms"]:.3g} N m')
        if closed:
            to_setpoint = attitude_error(run['orientation'], run['setpoint'])
            numbers['setpoint_hold_rms_deg'] = (math.degrees(_rms(to_setpoint[hold]))
                                                if hold.any() else math.nan)
            line += (f'; error to the setpoint from {FIDELITY_HOLD_FROM:g} s RMS '
                     + (f'{numbers["setpoint_hold_rms_deg"]:.3g} deg' if hold.any()
                        else 'n/a (the run is shorter)'))
            columns.append((f'setpoint_error_{i} [rad]', to_setpoint))
        error, what = deviation, 'vs ideal'
        if changes.get('gyro_noise_density'):
            estimate = integrate_rates(run['orientation'][0], run['measured'][1:], h)
            reference = integrate_rates(run['orientation'][0], run['omega'][1:], h)
            estimated = attitude_error(estimate, reference)
            numbers['gyro_attitude_rms_deg'] = math.degrees(_rms(estimated))
            numbers['gyro_attitude_final_deg'] = math.degrees(float(estimated[-1]))
            line += (f'; gyro error RMS {numbers["gyro_rms"]:.3g} rad/s, attitude from the '
                     f'gyro alone RMS {numbers["gyro_attitude_rms_deg"]:.3g} deg '
                     f'({numbers["gyro_attitude_final_deg"]:.3g} deg at {t[-1]:g} s)')
            if not closed and not disturbance and not changes.get('actuator_time_constant'):
                error, what = estimated, 'from the gyro alone'
            columns.append((f'gyro_attitude_error_{i} [rad]', estimated))
        result.summary.append(line)
        result.numbers['cases'].append(numbers)
        if i > 0:   # the ideal run is the reference, its error zero
            series_error.append({'x': t[1:], 'y': np.degrees(error[1:]),
                                 'label': f'{label} ({what})', 'linestyle': styles[i],
                                 'color': colours[i]})
        window = t <= FIDELITY_TORQUE_WINDOW
        series_torque.append({'x': t[window], 'y': torque[window, 0], 'label': label,
                              'linestyle': styles[i], 'color': colours[i]})
        columns += [(f'attitude_error_{i} [rad]', deviation),
                    *[(f'torque_{a}_{i} [N m]', torque[:, j])
                      for j, a in enumerate(figures.AXES)],
                    *[(f'measured_omega_{a}_{i} [rad/s]', run['measured'][:, j])
                      for j, a in enumerate(figures.AXES)]]
    result.summary.insert(0, 'cases (column suffix in fidelity.csv): ' + '; '.join(
        f'{i} {c[0]} = {c[1]}' for i, c in enumerate(cases)))
    loop = 'closed loop' if closed else 'open loop'
    result.figures.append(figures.line_plot(
        _out(setup, 'fidelity_attitude_error.png'), series_error,
        ('Time (s)', 'Attitude error (deg)',
         f'Fidelity ({loop}): attitude error against the ideal plant'),
        setup_line, legend_loc='lower center' if closed else 'lower right', log='y'))
    result.figures.append(figures.line_plot(
        _out(setup, 'fidelity_torque.png'), series_torque,
        ('Time (s)', r'$\tau_x$ acting: control + disturbance (N m)',
         f'Fidelity ({loop}): torque on x, the first {FIDELITY_TORQUE_WINDOW:g} s'), setup_line,
        legend_loc='lower left'))
    result.csv.append(_write_csv(_out(setup, 'fidelity.csv'), columns))
    return result


def _cluster_sizes(n):
    """Log-spaced cluster sizes 1 ... n // ALLAN_MIN_CLUSTERS, 8 per decade."""
    top = max(1, n // ALLAN_MIN_CLUSTERS)
    sizes = np.unique(np.round(np.logspace(
        0, math.log10(top), max(2, round(ALLAN_POINTS_PER_DECADE * math.log10(top)) + 1)
    )).astype(int))
    return sizes[sizes >= 1]


def allan_deviation(samples, dt, sizes):
    """
    Return (tau, adev): the overlapping Allan deviation (IEEE 952) of each column.

    samples: (n, k) readings dt s apart; sizes: samples per cluster m, so
    tau = m dt. adev has shape (len(sizes), k) in the samples' unit.
    """
    samples = np.asarray(samples, dtype=float)
    cumulative = np.concatenate([np.zeros((1,) + samples.shape[1:]),
                                 np.cumsum(samples, axis=0)])
    out = []
    for m in sizes:
        means = (cumulative[m:] - cumulative[:-m]) / m
        d = means[m:] - means[:-m]
        out.append(np.sqrt(0.5 * np.mean(d * d, axis=0)))
    return np.asarray(sizes) * dt, np.array(out)


def allan(setup):
    """
    Plot the Allan deviation of the simulated gyro at zero rate against its N and B lines.

    The gyro of sim/sensors.py (the model behind attitude_sim's imu) sampled
    every step_size for the duration (default 20,000 s) at zero true rate, with
    the study's N (MPU-6000) and B (RotorS default), or those of ``--gyro``.
    White noise gives N / sqrt(tau), the bias random walk B sqrt(tau / 3).
    Prints the deviation at tau = h against N / sqrt(h), the fitted slopes of
    the two regions, and where they cross.
    """
    duration = setup.duration or DURATIONS['allan']
    h = setup.step_size
    n = _steps(duration, h)
    if n < 3:
        raise SetupError(f'the allan study needs at least 3 samples, got {n} of {h:g} s')
    noise, walk = setup.gyro
    gyro = sensors.Gyro(noise, walk, (0.0, 0.0, 0.0), FIDELITY_SEED)
    zero = (0.0, 0.0, 0.0)
    samples = np.array([gyro.measure(zero, h) for _ in range(n)])
    sizes = _cluster_sizes(n)
    tau, adev = allan_deviation(samples, h, sizes)
    white, rw = noise / np.sqrt(tau), walk * np.sqrt(tau / 3.0)
    crossing = math.sqrt(3.0) * noise / walk if noise > 0.0 and walk > 0.0 else None
    result = Result('allan', f'Allan deviation of the simulated gyro at zero rate, {n} samples '
                    f'{h:g} s apart ({duration:g} s)')
    result.summary.append(
        f'N = {noise:.4g} rad/s/sqrt(Hz), B = {walk:.4g} rad/s^2/sqrt(Hz); at tau = h = {h:g} s '
        f'the deviation is {_vec(np.round(adev[0], 9))} rad/s, N / sqrt(h) = '
        f'{noise / math.sqrt(h):.6g} rad/s')
    result.numbers = {'tau': tau.tolist(), 'adev': adev.tolist(), 'noise_density': noise,
                      'bias_random_walk': walk, 'adev_at_h': adev[0].tolist()}
    if crossing is not None:
        # The regions a decade either side of the crossing; the random walk's fit stops
        # where fewer than 200 clusters remain, beyond which single estimates scatter by
        # more than 10 %.
        low = tau <= crossing / 10
        high = (tau >= crossing * 10) & (tau <= n * h / 200)
        for name, region in (('white', low), ('random_walk', high)):
            if region.sum() >= 2:
                fitted = [float(np.polyfit(np.log(tau[region]), np.log(adev[region, a]), 1)[0])
                          for a in range(3)]
                result.numbers[f'slope_{name}'] = fitted
                result.summary.append(
                    f'slope for tau {"<=" if name == "white" else ">="} '
                    f'{(crossing / 10 if name == "white" else crossing * 10):.3g} s: '
                    f'{", ".join(f"{v:+.3f}" for v in fitted)} (expected '
                    f'{"-0.5" if name == "white" else "+0.5"})')
        result.summary.append(f'the N and B lines cross at tau = sqrt(3) N / B = '
                              f'{crossing:.3g} s')
        result.numbers['crossing_tau'] = crossing
    series = [{'x': tau, 'y': adev[:, a], 'label': f'gyro {axis}', 'marker': '.',
               'linestyle': 'none', 'color': figures.AXIS_COLOURS[a]}
              for a, axis in enumerate(figures.AXES)]
    if noise > 0.0:
        series.append({'x': tau, 'y': white, 'label': r'$N/\sqrt{\tau}$', 'color': 'black',
                       'linestyle': '--'})
    if walk > 0.0:
        series.append({'x': tau, 'y': rw, 'label': r'$B\sqrt{\tau/3}$', 'color': 'grey',
                       'linestyle': '--'})
    if noise > 0.0 and walk > 0.0:
        series.append({'x': tau, 'y': np.sqrt(white ** 2 + rw ** 2),
                       'label': r'$\sqrt{N^2/\tau + B^2\tau/3}$', 'color': 'black',
                       'linestyle': ':'})
    result.figures.append(figures.line_plot(
        _out(setup, 'allan_deviation.png'), series,
        (r'Cluster time $\tau$ (s)', 'Allan deviation (rad/s)',
         'Allan deviation of the simulated gyro'),
        f'zero true rate, {n} samples every {h:g} s, N = {noise:.3g} rad/s/sqrt(Hz) '
        f'(MPU-6000 class), B = {walk:.3g} rad/s^2/sqrt(Hz), seed {FIDELITY_SEED}',
        log='both', legend_loc='lower left'))
    result.csv.append(_write_csv(_out(setup, 'allan_deviation.csv'), [
        ('tau [s]', tau), *[(f'adev_{a} [rad/s]', adev[:, i])
                            for i, a in enumerate(figures.AXES)],
        ('n_over_sqrt_tau [rad/s]', white), ('b_sqrt_tau_over_3 [rad/s]', rw)]))
    return result
