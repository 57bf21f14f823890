"""The estimation study: the attitude estimator under a real IMU's noise."""

import math

import numpy as np

from .common import (
    _failed_lines, _flown_line, _maker, _out, _steps, _vec, _write_csv, DURATIONS,
    FIDELITY_SEED, Result, STEP_ANGLE)
from .loop import _loop_line, loop_params
from .models import _cluster_sizes, _rms, allan_deviation
from .. import figures
from ...control import estimator
from ...control import params as control_params
from ...control.closed_loop import run_closed_loop
from ...physics import quaternion
from ...sim import params, profiles, sensors
from ...sim.simulator import Simulator

# The real IMU of config/imu_adis16448.yaml: the ADIS16448-class defaults of PX4's SITL IMU
# plugin (PX4-SITL_gazebo-classic include/gazebo_imu_plugin.h, kDefaultAdis*) and its
# magnetometer plugin's noise density (0.4e-3 gauss/sqrt(Hz)).
REAL_IMU = {'gyro_noise_density': 3.3937e-04, 'gyro_bias_random_walk': 3.8785e-05,
            'accelerometer_noise_density': 4.0e-03, 'accelerometer_bias_random_walk': 6.0e-03,
            'magnetometer_noise_density': 4.0e-08, 'noise_seed': 1}
# The plugin's turn-on gyro bias, one standard deviation (0.5 deg/s), on z: what the yaw
# drifts with when no magnetometer holds it.
YAW_BIAS = math.radians(0.5)                 # rad/s
ESTIMATION_START_ERROR = math.radians(30.0)  # rad, the wrong start's roll
# s; the Allan records' length is DURATIONS['estimation'] (or --duration).
ESTIMATION_DURATIONS = {'convergence': 30.0, 'hover': 60.0, 'yaw': 120.0, 'closed_loop': 10.5}
ROLL_STEP_TIMES = (0.5, 3.0, 5.5, 8.0)       # s: 30, 0, -30, 0 degrees of roll
HOLD_AFTER = 1.5                             # s after a step: the hold starts


def _estimate_run(sim_params, estimator_params, steps, use_mag=True):
    """Feed an unforced simulator's readings to the estimator; return t, estimates, truths."""
    sim = Simulator(sim_params)
    sim.sample_imu = True
    filter_ = estimator.AttitudeEstimator(estimator_params)
    r = sim.current_result()
    estimates, truths = np.empty((steps + 1, 4)), np.empty((steps + 1, 4))
    for k in range(steps + 1):
        estimates[k], _ = filter_.update(r.time_ns, r.measured_angular_velocity,
                                         r.measured_specific_force,
                                         r.measured_magnetic_field if use_mag else None)
        truths[k] = r.orientation
        r = sim.step()
    return np.arange(steps + 1) * sim_params.step_size, estimates, truths


def _tilt_error(estimates, truths):
    """Return the (n, 3) roll, pitch, yaw errors (rad), estimate minus truth, wrapped."""
    d = quaternion.to_euler_array(estimates) - quaternion.to_euler_array(truths)
    return (d + math.pi) % (2.0 * math.pi) - math.pi


def _roll_steps():
    a = STEP_ANGLE
    return profiles.from_dict({'profile': 'attitude_steps', 'times': list(ROLL_STEP_TIMES),
                               'roll': [a, 0.0, -a, 0.0], 'pitch': [0.0] * 4,
                               'yaw': [0.0] * 4})


def _allan_sensor(name, model, h, n, density, unit):
    """Return (tau, adev (m, 3), result lines, numbers) of a sensor's zero-motion record."""
    samples = np.array([model() for _ in range(n)])
    samples -= samples.mean(axis=0)
    sizes = _cluster_sizes(n)
    tau, adev = allan_deviation(samples, h, sizes)
    white = density / np.sqrt(tau)
    region = tau <= 100.0 * h
    slope = [float(np.polyfit(np.log(tau[region]), np.log(adev[region, a]), 1)[0])
             for a in range(3)]
    ratio = adev[region] / white[region, None]
    lines = [f'{name}: N = {density:.4g} {unit}/sqrt(Hz); at tau = h the deviation is '
             f'{_vec(np.round(adev[0] / white[0], 4))} of N / sqrt(h) = {white[0]:.4g} {unit}; '
             f'within {100 * np.abs(ratio - 1).max():.2f} % of N / sqrt(tau) up to tau = '
             f'{100 * h:g} s; slope {", ".join(f"{v:+.3f}" for v in slope)} (expected -0.5)']
    numbers = {'adev_over_theory_at_h': (adev[0] / white[0]).tolist(), 'slope': slope,
               'largest_relative_deviation': float(np.abs(ratio - 1).max())}
    return tau, adev, white, lines, numbers


def estimation(setup):
    """
    Run the attitude estimator against the truth, under the real-IMU noise (REAL_IMU).

    * convergence: the body rolled 30 degrees at rest, the estimator started at the
      identity; roll and pitch error against time, and when it stays within 1 degree;
    * hover: level at rest for 60 s; roll and pitch error after convergence (5 s on);
    * yaw: 120 s at rest with the turn-on gyro bias 0.5 deg/s on z, without the
      magnetometer (the yaw drifts) and with it (it holds);
    * closed loop: 30 degree roll steps (30, 0, -30, 0 degrees from 0.5 s, 2.5 s apart),
      the controller flying on the truth (the imu topic: attitude and gyro) against
      flying on the estimate (imu/data from imu/data_raw and imu/mag); the attitude
      error to the setpoint over the holds (from 1.5 s after each step);
    * Allan deviation of the accelerometer and the magnetometer at rest against
      N / sqrt(tau), over 2000 s (--duration).
    The estimator is the attitude_estimator node's defaults.
    """
    base = (setup.node_params or params.defaults()).with_changes(**REAL_IMU)
    h = base.step_size
    defaults = control_params.estimator_defaults()
    result = Result('estimation', 'the attitude estimator (complementary filter, gain '
                    f'{defaults.gain:g} 1/s, bias gain {defaults.bias_gain:g} 1/s^2) under '
                    'the ADIS16448-class noise of PX4 SITL (gyro N 3.39e-4 rad/s/sqrt(Hz), '
                    'accelerometer N 4e-3 m/s^2/sqrt(Hz), magnetometer N 4e-8 T/sqrt(Hz))')
    d = ESTIMATION_DURATIONS
    setup_line = (f'RK4 h = {h:g} s, gyro N {REAL_IMU["gyro_noise_density"]:.3g} B '
                  f'{REAL_IMU["gyro_bias_random_walk"]:.3g}, accel N '
                  f'{REAL_IMU["accelerometer_noise_density"]:.3g} B '
                  f'{REAL_IMU["accelerometer_bias_random_walk"]:.3g}, mag N '
                  f'{REAL_IMU["magnetometer_noise_density"]:.3g}; estimator gain '
                  f'{defaults.gain:g} 1/s, bias gain {defaults.bias_gain:g} 1/s$^2$')

    # Convergence from 30 degrees off.
    rolled = base.with_changes(initial_orientation=list(quaternion.from_euler(
        ESTIMATION_START_ERROR, 0.0, 0.0)))
    wrong = defaults.with_changes(initialize_from_sample=False)
    t, estimates, truths = _estimate_run(rolled, wrong, _steps(d['convergence'], h))
    error = np.degrees(np.abs(_tilt_error(estimates, truths)[:, :2]))
    worst = error.max(axis=1)
    outside = np.nonzero(worst > 1.0)[0]
    within = float(t[outside[-1] + 1]) if len(outside) else 0.0
    late = worst[t >= 5.0].max()
    result.summary.append(
        f'convergence from a 30 degree wrong start (body rolled 30 deg, estimate at the '
        f'identity): roll and pitch within 1 deg from t = {within:.2f} s on; largest from 5 s '
        f'on {late:.3f} deg')
    result.numbers['convergence'] = {'within_1_deg_from_s': within, 'largest_after_5s_deg':
                                     float(late)}
    result.figures.append(figures.line_plot(
        _out(setup, 'estimation_convergence.png'),
        [{'x': t, 'y': error[:, 0], 'label': 'roll error', 'color': figures.AXIS_COLOURS[0]},
         {'x': t, 'y': error[:, 1], 'label': 'pitch error', 'color': figures.AXIS_COLOURS[1]},
         {'x': [t[0], t[-1]], 'y': [1.0, 1.0], 'label': '1 degree', 'color': 'grey',
          'linestyle': ':'}],
        ('Time (s)', '|error| (deg)', 'Estimator convergence from a 30 degree wrong start'),
        setup_line, log='y'))
    convergence_csv = [('t [s]', t), ('roll_error [deg]', error[:, 0]),
                       ('pitch_error [deg]', error[:, 1])]

    # Level hover.
    t_h, estimates, truths = _estimate_run(base, defaults, _steps(d['hover'], h))
    hover = np.degrees(_tilt_error(estimates, truths)[:, :2])[t_h >= 5.0]
    rms = np.sqrt(np.mean(hover * hover, axis=0))
    result.summary.append(
        f'level at rest, {d["hover"]:g} s, from 5 s on: roll, pitch error RMS '
        f'{rms[0]:.4f}, {rms[1]:.4f} deg, largest {np.abs(hover).max():.4f} deg')
    result.numbers['hover'] = {'rms_deg': rms.tolist(),
                               'largest_deg': float(np.abs(hover).max())}

    # Yaw, without the magnetometer and with it.
    biased = base.with_changes(gyro_bias=[0.0, 0.0, YAW_BIAS])
    yaw_series, drift = [], {}
    for use_mag, label in ((False, 'without magnetometer'), (True, 'with magnetometer')):
        t_y, estimates, truths = _estimate_run(
            biased, defaults.with_changes(use_mag=use_mag), _steps(d['yaw'], h), use_mag)
        yaw = np.degrees(np.unwrap(_tilt_error(estimates, truths)[:, 2]))
        drift[label] = float(yaw[-1])
        yaw_series.append({'x': t_y, 'y': yaw, 'label': f'{label} ({yaw[-1]:+.2f} deg at '
                           f'{t_y[-1]:g} s)'})
    result.summary.append(
        f'yaw with a gyro bias of 0.5 deg/s on z, after {d["yaw"]:g} s: '
        + ', '.join(f'{k} {v:+.3f} deg' for k, v in drift.items())
        + f' (the bias alone integrates to {math.degrees(YAW_BIAS) * d["yaw"]:.1f} deg)')
    result.numbers['yaw_drift_deg'] = drift
    result.figures.append(figures.line_plot(
        _out(setup, 'estimation_yaw.png'), yaw_series,
        ('Time (s)', 'Yaw error (deg)',
         'Yaw estimate with a 0.5 deg/s gyro bias on z: without and with the magnetometer'),
        setup_line))

    # Closed loop on the truth and on the estimate.
    _, controller = loop_params(setup)
    loop = base.with_changes(inertia=list(setup.inertia))
    steps = _steps(d['closed_loop'], h)
    setpoint = _roll_steps()
    make = _maker(setup) or (lambda sim, controller: None)
    flown = {'on the truth (imu)': make(loop, controller),
             'on the estimate (imu/data)': make(loop, controller)}
    runs = {'on the truth (imu)': run_closed_loop(
                loop, controller, steps, attitude_setpoint=setpoint,
                controller=flown['on the truth (imu)']),
            'on the estimate (imu/data)': run_closed_loop(
                loop, controller, steps, attitude_setpoint=setpoint, estimator=defaults,
                controller=flown['on the estimate (imu/data)'])}
    if setup.flown is not None:
        result.summary.append(_flown_line(setup))
    loop_series, loop_numbers = [], {}
    for i, (label, run) in enumerate(runs.items()):
        angle = np.degrees([quaternion.rotation_angle(tuple(q), tuple(r)) for q, r in
                            zip(run.orientation, run.attitude_setpoint)])
        hold = np.zeros(len(run.time), dtype=bool)
        for start in ROLL_STEP_TIMES:
            hold |= (run.time >= start + HOLD_AFTER) & (run.time < start + 2.5)
        loop_numbers[label] = {'hold_rms_deg': _rms(angle[hold]),
                               'hold_largest_deg': float(angle[hold].max())}
        loop_series.append({'x': run.time, 'y': angle, 'label': label,
                            'color': figures.AXIS_COLOURS[i]})
        result.summary.append(
            f'closed loop {label}, 30 degree roll steps: attitude error over the holds RMS '
            f'{_rms(angle[hold]):.4f} deg, largest {angle[hold].max():.4f} deg')
    result.numbers['closed_loop'] = loop_numbers
    result.summary += _failed_lines(setup, flown)
    result.figures.append(figures.line_plot(
        _out(setup, 'estimation_closed_loop.png'), loop_series,
        ('Time (s)', 'Attitude error to the setpoint (deg)',
         'Closed loop: 30 degree roll steps flown on the truth and on the estimate'),
        _loop_line(loop, controller) + '\n' + setup_line, log='y'))

    # Allan deviation of the accelerometer and the magnetometer.
    n = _steps(setup.duration or DURATIONS['estimation'], h)
    zero = (0.0, 0.0, 0.0)
    accelerometer = sensors.Accelerometer(REAL_IMU['accelerometer_noise_density'], 0.0,
                                          seed=FIDELITY_SEED, gravity=base.gravity)
    magnetometer = sensors.Magnetometer(REAL_IMU['magnetometer_noise_density'],
                                        seed=FIDELITY_SEED, field=base.magnetic_field)
    allan_csv = []
    for name, model, density, unit in (
            ('accelerometer', lambda: accelerometer.measure(quaternion.IDENTITY, zero, zero, h),
             REAL_IMU['accelerometer_noise_density'], 'm/s^2'),
            ('magnetometer', lambda: magnetometer.measure(quaternion.IDENTITY, h),
             REAL_IMU['magnetometer_noise_density'], 'T')):
        tau, adev, white, lines, numbers = _allan_sensor(name, model, h, n, density, unit)
        result.summary += lines
        result.numbers[f'allan_{name}'] = numbers
        result.figures.append(figures.line_plot(
            _out(setup, f'estimation_allan_{name}.png'),
            [{'x': tau, 'y': adev[:, a], 'label': f'{name} {axis}', 'marker': '.',
              'linestyle': 'none', 'color': figures.AXIS_COLOURS[a]}
             for a, axis in enumerate(figures.AXES)]
            + [{'x': tau, 'y': white, 'label': r'$N/\sqrt{\tau}$', 'color': 'black',
                'linestyle': '--'}],
            (r'Cluster time $\tau$ (s)', f'Allan deviation ({unit})',
             f'Allan deviation of the simulated {name} (white noise only)'),
            f'at rest, {n} samples every {h:g} s, N = {density:.3g} {unit}/sqrt(Hz), seed '
            f'{FIDELITY_SEED}', log='both', legend_loc='lower left'))
        allan_csv += [(f'tau_{name} [s]', tau), *[(f'adev_{name}_{a} [{unit}]', adev[:, i])
                                                  for i, a in enumerate(figures.AXES)]]
    result.csv.append(_write_csv(_out(setup, 'estimation_convergence.csv'), convergence_csv))
    result.csv.append(_write_csv(_out(setup, 'estimation_allan.csv'), allan_csv))
    return result
