"""
The closed-loop studies: attitude_controller's law on the vehicle.

closed-loop (the 30 degree steps, their metrics and the bandwidth) and
rejection, with the loop's set-up and summary lines that the other studies share.
"""

import csv
import math
import os

import numpy as np

from .common import (
    _failed_lines, _flown_line, _maker, _omega_columns, _out, _steps, _vec, _write_csv,
    DURATIONS, RECOVERY_BAND, REJECTION_CONSTANT,
    REJECTION_START, Result, SetupError, STEP_ANGLE, STEP_TIMES, SWEEP_AMPLITUDE,
    SWEEP_FREQUENCIES, SWEEP_PERIODS, SWEEP_SETTLE)
from .. import figures
from ...control import params as control_params
from ...control.closed_loop import run_closed_loop, sine_gain, step_response
from ...physics import quaternion
from ...sim import params, profiles


def closed_loop_setpoint():
    """Return the closed-loop study's setpoint profile: 30 degree steps of roll, pitch, yaw."""
    a = STEP_ANGLE
    return profiles.from_dict({'profile': 'attitude_steps', 'times': list(STEP_TIMES),
                               'roll': [a, 0.0, 0.0], 'pitch': [0.0, a, 0.0],
                               'yaw': [0.0, 0.0, a]})


def loop_params(setup):
    """
    Return (SimParams, ControllerParams) of the closed-loop studies.

    The vehicle is attitude_sim's (its defaults, or --params), with the set-up's
    inertia and --step-size; the controller's defaults, or --controller.
    """
    base = setup.node_params or params.defaults()
    sim = base.with_changes(inertia=list(setup.inertia))
    return sim, setup.controller or control_params.controller_defaults()


def _controller_line(c):
    return (f'gains: attitude {_vec(c.attitude_gain)} 1/s, rate P {_vec(c.rate_gain)} N m s/rad,'
            f' I {_vec(c.rate_integral_gain)} N m/rad, D {_vec(c.rate_derivative_gain)} '
            f'N m s$^2$/rad')


def _loop_line(sim, controller, extra=''):
    return (f'J = {_vec(sim.inertia)} kg m$^2$, RK4 h = {sim.step_size:g} s, max torque '
            f'{_vec(sim.max_torque)} N m, rate clamp +-{_vec(sim.max_angular_velocity)} rad/s'
            f'{extra}\n{_controller_line(controller)}')


def step_metrics(t, euler, saturated, step, times=STEP_TIMES, end=None):
    """
    Return one row per axis of the step-response figures of a closed-loop run.

    t (s), euler (n, 3) roll, pitch, yaw in rad, saturated (n, 3) bool (or
    None); axis i steps by `step` rad at times[i], and its window ends at the
    next step (or at end). Each row: axis, step time, the
    :class:`~.closed_loop.StepResponse` figures (steady-state error in rad),
    and the time in saturation (s) on that axis within the window.
    """
    t = np.asarray(t, dtype=float)
    h = float(t[1] - t[0]) if len(t) > 1 else 0.0
    stop = t[-1] + h if end is None else end
    rows = []
    for i, name in enumerate(figures.EULER):
        start = times[i]
        window_end = times[i + 1] if i + 1 < len(times) else stop
        if start >= t[-1] or start >= stop:
            rows.append({'axis': name, 'step_time': start, 'reached': False})
            continue
        response = step_response(t, euler[:, i], start, window_end, step)
        inside = (t >= start) & (t < window_end)
        saturation = (float(np.count_nonzero(saturated[inside, i])) * h
                      if saturated is not None else math.nan)
        rows.append({'axis': name, 'step_time': start, 'reached': True,
                     **response._asdict(), 'time_in_saturation': saturation})
    return rows


def _metric_text(row):
    if not row['reached']:
        return f'{row["axis"]}: the step at {row["step_time"]:g} s is after the run\'s end'

    def s(v, unit='s', scale=1.0, digits=3):
        return 'not within the run' if not math.isfinite(v) else f'{v * scale:.{digits}f} {unit}'
    return (f'{row["axis"]} (step at {row["step_time"]:g} s): rise time (10-90 %) '
            f'{s(row["rise_time"])}, overshoot {row["overshoot"]:.2f} %, settling (2 %) '
            f'{s(row["settling_time"])}, steady-state error '
            f'{s(row["steady_state_error"], "deg", 180.0 / math.pi, 4)}, in saturation '
            f'{s(row["time_in_saturation"])}')


def bandwidth(sim, controller, axis, frequencies=SWEEP_FREQUENCIES,
              amplitude=SWEEP_AMPLITUDE, make=None):
    """
    Return (gains, -3 dB frequency in Hz) of one axis of the closed attitude loop.

    Small signal: a sine of amplitude rad on the axis's Euler angle setpoint, from
    rest at level; the gain is the fitted amplitude of that Euler angle over
    amplitude, after SWEEP_SETTLE s, over whole periods. The -3 dB frequency is
    where the gain first falls below 1 / sqrt(2), interpolated in log frequency
    (NaN when it does not within the sweep). make: optional make(sim, controller), the
    controller flown in each run (a controller of the user's), else the package's.
    """
    h = sim.step_size
    gains = []
    for f in frequencies:
        duration = SWEEP_SETTLE + max(SWEEP_PERIODS / f, 1.0)
        steps = math.ceil(duration / h)
        angles = [0.0, 0.0, 0.0]

        def setpoint(t, f=f):
            angles[axis] = amplitude * math.sin(2.0 * math.pi * f * t)
            return quaternion.from_euler(*angles)
        run = run_closed_loop(sim, controller, steps, attitude_setpoint=setpoint,
                              controller=make and make(sim, controller))
        euler = quaternion.to_euler_array(run.orientation)[:, axis]
        gain, _ = sine_gain(run.time, euler, f, SWEEP_SETTLE)
        gains.append(gain / amplitude)
    gains = np.array(gains)
    below = np.nonzero(gains < 1.0 / math.sqrt(2.0))[0]
    if len(below) == 0 or below[0] == 0:
        return gains, math.nan
    i = below[0]
    target = -10.0 * math.log10(2.0)
    g0, g1 = 20.0 * np.log10(gains[i - 1]), 20.0 * np.log10(gains[i])
    f0, f1 = math.log10(frequencies[i - 1]), math.log10(frequencies[i])
    return gains, 10.0 ** (f0 + (target - g0) / (g1 - g0) * (f1 - f0))


def closed_loop(setup):
    """
    Close the loop on the node's vehicle: 30 degree steps of roll, pitch and yaw.

    From rest at level, the setpoint steps to 30 degrees of roll at 0.5 s, to 30
    of pitch (roll back to 0) at 2.0 s and to 30 of yaw (pitch back) at 3.5 s;
    5 s in all, with the controller's defaults (or --controller). Prints and
    writes per axis the rise time (10-90 %), overshoot, 2 % settling time,
    steady-state error and time in saturation, and the -3 dB bandwidth of each
    axis from a small-signal (1 degree) sine sweep.
    """
    sim, controller = loop_params(setup)
    duration = setup.duration or DURATIONS['closed-loop']
    h = sim.step_size
    n = _steps(duration, h)
    setpoint = closed_loop_setpoint()
    make = _maker(setup)
    flown = make and make(sim, controller)
    run = run_closed_loop(sim, controller, n, attitude_setpoint=setpoint, controller=flown)
    t = run.time
    euler = quaternion.to_euler_array(run.orientation)
    euler_sp = quaternion.to_euler_array(run.attitude_setpoint)
    rows = step_metrics(t, euler, run.saturated if flown is None or flown.reported else None,
                        STEP_ANGLE)

    law = ("attitude_controller's law" if flown is None else
           f'the {setup.flown.kind} controller {setup.flown.target}')
    result = Result('closed-loop', f'{setpoint.describe()}, from rest at level, {duration:g} s, '
                    f"{law} on attitude_sim's vehicle")
    result.summary = ([_flown_line(setup)] if flown is not None else []) + \
        [_metric_text(row) for row in rows] + _failed_lines(setup, {'steps': flown})
    bandwidths = []
    sweep = {}
    for axis, name in enumerate(figures.EULER):
        gains, f3 = bandwidth(sim, controller, axis, SWEEP_FREQUENCIES, make=make)
        sweep[name] = gains
        bandwidths.append(f3)
        peak = 20.0 * math.log10(gains.max())
        result.summary.append(
            f'{name}: closed-loop bandwidth (-3 dB, {math.degrees(SWEEP_AMPLITUDE):g} degree '
            f'sine sweep) {f3:.3g} Hz ({2 * math.pi * f3:.3g} rad/s); peak gain {peak:+.2f} dB')
    result.summary.append(f'largest |torque command| {np.abs(run.torque_cmd).max():.4g} N m '
                          f'(limit {_vec(controller.max_torque)} N m)')
    result.numbers = {'metrics': rows, 'bandwidth_hz': bandwidths,
                      'final_error_deg': math.degrees(quaternion.rotation_angle(
                          tuple(run.orientation[-1]), tuple(run.attitude_setpoint[-1])))}
    line = _loop_line(sim, controller) + f'\nsetpoint: {setpoint.describe()}'
    if flown is not None:
        line += f'; {setup.flown.kind} controller {setup.flown.target}'
    written = figures.closed_loop_figures(setup.out, line, figures.ClosedLoop(
        t, euler, euler_setpoint=euler_sp, rates=run.angular_velocity,
        rate_command=run.rate_command, torque=run.torque_cmd, max_torque=controller.max_torque))
    result.figures.extend(written.values())
    f = np.array(SWEEP_FREQUENCIES)
    result.figures.append(figures.line_plot(
        _out(setup, 'closed_loop_bandwidth.png'),
        [{'x': f, 'y': 20.0 * np.log10(sweep[name]), 'label': f'{name} (-3 dB at {b:.3g} Hz)',
          'color': figures.AXIS_COLOURS[i], 'marker': '.'}
         for i, (name, b) in enumerate(zip(figures.EULER, bandwidths))]
        + [{'x': [f[0], f[-1]], 'y': [-10.0 * math.log10(2.0)] * 2, 'label': '-3 dB',
            'color': 'grey', 'linestyle': ':'}],
        ('Setpoint frequency (Hz)', 'Closed-loop gain (dB)',
         'Closed loop: small-signal attitude response (1 degree sine on one axis)'),
        _loop_line(sim, controller), legend_loc='lower left', log='x'))
    result.csv.append(_write_csv(_out(setup, 'closed_loop.csv'), [
        ('t [s]', t),
        *[(f'{name} [rad]', euler[:, i]) for i, name in enumerate(figures.EULER)],
        *[(f'{name}_setpoint [rad]', euler_sp[:, i]) for i, name in enumerate(figures.EULER)],
        *_omega_columns(run.angular_velocity),
        *[(f'rate_setpoint_{a} [rad/s]', run.rate_command[:, i])
          for i, a in enumerate(figures.AXES)],
        *[(f'torque_cmd_{a} [N m]', run.torque_cmd[:, i]) for i, a in enumerate(figures.AXES)],
        *[(f'integral_{a} [N m]', run.integral[:, i]) for i, a in enumerate(figures.AXES)],
        *[(f'saturated_{a} [0/1]', run.saturated[:, i]) for i, a in enumerate(figures.AXES)]]))
    result.csv.append(write_metrics_csv(_out(setup, 'closed_loop_metrics.csv'), rows,
                                        bandwidths))
    result.csv.append(_write_csv(_out(setup, 'closed_loop_bandwidth.csv'), [
        ('frequency [Hz]', f),
        *[(f'gain_{name} [1]', sweep[name]) for name in figures.EULER]]))
    return result


def write_metrics_csv(path, rows, bandwidths=None):
    """Write the per-axis step-response figures (and bandwidths, Hz) to path; return it."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    columns = ['axis', 'step_time [s]', 'rise_time_10_90 [s]', 'overshoot [%]',
               'settling_time_2pc [s]', 'steady_state_error [rad]', 'time_in_saturation [s]']
    keys = ['step_time', 'rise_time', 'overshoot', 'settling_time', 'steady_state_error',
            'time_in_saturation']
    if bandwidths is not None:
        columns.append('bandwidth_3dB [Hz]')
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for i, row in enumerate(rows):
            values = [repr(float(row.get(k, math.nan))) for k in keys]
            if bandwidths is not None:
                values.append(repr(float(bandwidths[i])))
            writer.writerow([row['axis'], *values])
    return path


def rejection(setup):
    """
    Hold level against the study's gust, then against a constant disturbance torque.

    Gust: [0, 0.1, 0] N m on 0.5 <= t < 0.6 s (--gust), from rest; prints the
    peak attitude deviation and the time from the gust's end until the
    deviation stays within 1 degree. Constant: [0.02, -0.02, 0.01] N m from 0.5
    s on; prints how far the integral cancels it at the end (integral / -d per
    axis), and the standing error without the integral, which the P loops
    leave at d / (rate_gain attitude_gain) per axis.
    """
    sim, controller = loop_params(setup)
    duration = setup.duration or DURATIONS['rejection']
    h = sim.step_size
    n = _steps(duration, h)
    gust = setup.gust or profiles.from_dict({'profile': 'gust'})
    if gust.kind != 'gust':
        raise SetupError(f"the rejection study needs a 'gust' profile, got '{gust.kind}'")
    constant = profiles.from_dict({'profile': 'step', 'torque': list(REJECTION_CONSTANT),
                                   'time': REJECTION_START})
    level = quaternion.IDENTITY
    make = _maker(setup) or (lambda sim, controller: None)
    flown = {'gust': make(sim, controller), 'constant': make(sim, controller)}
    gusty = run_closed_loop(sim, controller, n, disturbance=gust, controller=flown['gust'])
    steady = run_closed_loop(sim, controller, n, disturbance=constant,
                             controller=flown['constant'])
    # A controller of the user's gets the gains as columns: rate_integral_gain.* = 0 too.
    plain_controller = controller.with_changes(rate_integral_gain=[0.0, 0.0, 0.0])
    flown['constant without the integral'] = make(sim, plain_controller)
    plain = run_closed_loop(sim, plain_controller, n, disturbance=constant,
                            controller=flown['constant without the integral'])
    t = gusty.time

    def deviation(run):
        return np.array([quaternion.rotation_angle(tuple(q), level) for q in run.orientation])
    dev_gust, dev_steady, dev_plain = deviation(gusty), deviation(steady), deviation(plain)
    k = int(np.argmax(dev_gust))
    end = gust.values['end']
    outside = np.nonzero((dev_gust > RECOVERY_BAND) & (t >= gust.values['start']))[0]
    if len(outside) == 0:
        recovery = 0.0
    elif outside[-1] + 1 < len(t):
        recovery = float(t[outside[-1] + 1] - end)
    else:
        recovery = math.nan
    d = np.array(REJECTION_CONSTANT)
    cancellation = -steady.integral[-1] / d
    # What the whole command holds against d at the end (a controller of the user's
    # reports no integral).
    command_cancellation = -steady.torque_cmd[-1] / d
    predicted = d / (np.array(plain_controller.rate_gain) * plain_controller.attitude_gain)
    standing = np.array(quaternion.rotation_vector(quaternion.multiply(
        quaternion.conjugate(tuple(plain.orientation[-1])), level)))

    result = Result('rejection', f'holding level: {gust.describe()}; constant '
                    f'{_vec(REJECTION_CONSTANT)} N m from {REJECTION_START:g} s; {duration:g} s')
    impulse_rate = gust.values['torque'][1] * (end - gust.values['start']) / sim.inertia[1]
    integral = _vec(np.round(steady.integral[-1], 6))
    if setup.flown is None:
        holding = (f'the integral {integral} N m cancels {_vec(np.round(cancellation, 6))} '
                   'of -d')
    else:
        holding = (f'the command {_vec(np.round(steady.torque_cmd[-1], 6))} N m cancels '
                   f'{_vec(np.round(command_cancellation, 6))} of -d')
    result.summary = [
        f'gust: peak deviation {math.degrees(dev_gust[k]):.3f} deg at t = {t[k]:.3f} s; back '
        'within 1 deg ' + (f'{recovery:.3f} s after the gust ended' if math.isfinite(recovery)
                           else 'not within the run'),
        f'gust: largest |torque command| {np.abs(gusty.torque_cmd).max():.4g} N m (limit '
        f'{_vec(controller.max_torque)} N m); without control the gust leaves the body '
        f'turning at {impulse_rate:.3g} rad/s (the disturbance study)',
        f'constant: peak deviation {math.degrees(dev_steady.max()):.3f} deg; at t = {t[-1]:g} s '
        f'{math.degrees(dev_steady[-1]):.2e} deg, {holding}',
        'constant without the integral: standing error '
        f'{_vec(np.round(np.degrees(standing), 4))} deg (the P loops predict d / (Kp Ka) = '
        f'{_vec(np.round(np.degrees(-predicted), 4))} deg)',
    ]
    if setup.flown is not None:
        result.summary = [_flown_line(setup)] + result.summary + _failed_lines(setup, flown)
    result.numbers = {'gust_peak_deg': math.degrees(dev_gust[k]), 'gust_peak_time': float(t[k]),
                      'gust_recovery_s': recovery,
                      'constant_peak_deg': math.degrees(dev_steady.max()),
                      'constant_final_deg': math.degrees(dev_steady[-1]),
                      'integral_final': steady.integral[-1].tolist(),
                      'cancellation': cancellation.tolist(),
                      'command_cancellation': command_cancellation.tolist(),
                      'standing_error_without_integral': standing.tolist(),
                      'predicted_standing_error': (-predicted).tolist()}
    line = _loop_line(sim, controller)
    if setup.flown is not None:
        line += f'\n{setup.flown.kind} controller {setup.flown.target}'
    result.figures.append(figures.line_plot(
        _out(setup, 'rejection_gust.png'),
        [{'x': t, 'y': np.degrees(dev_gust), 'label': 'deviation from level (closed loop)',
          'color': 'tab:orange'},
         {'x': [t[0], t[-1]], 'y': [1.0, 1.0], 'label': '1 degree', 'color': 'grey',
          'linestyle': ':'}],
        ('Time (s)', 'Attitude deviation (deg)', 'Closed loop: rejection of the gust'),
        line + f'\n{gust.describe()}', shade=(gust.values['start'], end, 'Gust'),
        legend_loc='upper right'))
    result.figures.append(figures.line_plot(
        _out(setup, 'rejection_constant.png'),
        [{'x': t, 'y': np.degrees(dev_steady), 'label': 'with the rate integral',
          'color': 'tab:blue'},
         {'x': t, 'y': np.degrees(dev_plain), 'label': 'without (rate_integral_gain = 0)',
          'color': 'tab:red', 'linestyle': '--'}],
        ('Time (s)', 'Attitude deviation (deg)',
         'Closed loop: a constant disturbance, with and without the integral'),
        line + f'\nconstant {_vec(REJECTION_CONSTANT)} N m from t = {REJECTION_START:g} s',
        legend_loc='center right'))
    result.figures.append(figures.line_plot(
        _out(setup, 'rejection_integral.png'),
        [{'x': t, 'y': steady.integral[:, i], 'label': f'integral$_{a}$',
          'color': figures.AXIS_COLOURS[i]} for i, a in enumerate(figures.AXES)]
        + [{'x': [t[0], t[-1]], 'y': [-d[i]] * 2, 'label': f'$-d_{a}$', 'linestyle': ':',
            'color': figures.AXIS_COLOURS[i]} for i, a in enumerate(figures.AXES)],
        ('Time (s)', 'Rate integral term (N m)',
         'Closed loop: the integral learns the constant disturbance'), line,
        legend_loc='below'))
    result.csv.append(_write_csv(_out(setup, 'rejection.csv'), [
        ('t [s]', t), ('gust_y [N m]', gusty.disturbance[:, 1]),
        ('deviation_gust [rad]', dev_gust), ('deviation_constant [rad]', dev_steady),
        ('deviation_constant_without_integral [rad]', dev_plain),
        *[(f'integral_{a} [N m]', steady.integral[:, i]) for i, a in enumerate(figures.AXES)],
        *[(f'torque_cmd_gust_{a} [N m]', gusty.torque_cmd[:, i])
          for i, a in enumerate(figures.AXES)]]))
    return result
