"""
The closed loop of N vehicles in one compiled kernel: controller, plant step, run figures.

Free of ROS. Per vehicle and per sample k = 0 .. n, :func:`closed_loop_rows` does what
:func:`.closed_loop.run_closed_loop` does with a :class:`~..sim.simulator.Simulator` and
an :class:`.controller.AttitudeController`, with the same functions compiled (numba):

1. the setpoint in force at t_k (level, or the run's target from its step time on);
2. the controller's update (:func:`.controller.control_law`) on the state the node
   publishes: the attitude, and the gyro's latest reading (the truth while its gyro is
   off);
3. the run's figures (:func:`.metrics.sample`);
4. for k < n, the plant step with the command held (:func:`..sim.plant.saturate`,
   :func:`..sim.plant.advance`, the quaternion renormalised by
   :func:`..physics.compiled.normalize_chunk`, :func:`..sim.plant.outputs` and the
   divergence hold of :func:`..sim.plant.is_finite_state`) under the run's disturbance
   (a window torque, start <= t < end, or the turbulence profile's Gauss-Markov path),
   then the gyro's sample on published steps (:func:`..sim.sensors.gyro_sample`).

So vehicle i's figures are bit for bit those of its offline run (a test compares them
for every model the campaign samples). No trajectory is kept: each vehicle's state lives
in rows, and the figures are accumulated as the run goes.

The models and their signatures: the full inertia tensor (tensor rows or None) and the
actuator lag (actuator rows or None) are each a signature; the gyro and the turbulence
are arrays with a neutral value when off (no normals, a run's gyro flagged inactive), so
they add none. The rotor model and its motor efficiency fault join as the ``rotors``
argument of :func:`..sim.plant.advance` (None here); an efficiency of 1.0 is the neutral
value. The estimator (:mod:`.estimation_kernel`) joins between the sensors' readings and
the controller's input, as one argument, always given (None: off; with an estimator, a
signature of its own).

Rows: (3, N) rad/s, N m, kg m^2; (4, N) quaternions [x, y, z, w]; (N,) per vehicle;
gains (24, N): attitude_gain, rate_gain, rate_integral_gain, rate_derivative_gain,
integral_limit, max_rate_setpoint, max_torque, inertia (3 rows each, the controller's).
"""

import numba
import numpy as np

from . import controller, estimation_kernel, metrics
from ..physics import compiled, primitives, quaternion
from ..physics.compiled import lag_of, principal_of, quaternion_of, row3, state_of, tensor_of
from ..sim import plant, profiles, sensors

__all__ = ['CHUNK', 'RUNNING', 'closed_loop_rows', 'compile_signatures', 'signatures']

# Vehicles per chunk: every sample of a chunk is taken before the next chunk starts, so
# its rows (about 80 values per vehicle) stay in the core's L2 cache.
CHUNK = 2048
# Rows of the running figures (metrics.start()'s values).
RUNNING = len(metrics.start())

IDENTITY = (0.0, 0.0, 0.0, 1.0)
ZERO = (0.0, 0.0, 0.0)


def gains_of(gains, i):
    """Return vehicle i's controller gains from rows (24, N), as control_law takes them."""
    return ((gains[0, i], gains[1, i], gains[2, i]), (gains[3, i], gains[4, i], gains[5, i]),
            (gains[6, i], gains[7, i], gains[8, i]), (gains[9, i], gains[10, i], gains[11, i]),
            (gains[12, i], gains[13, i], gains[14, i]),
            (gains[15, i], gains[16, i], gains[17, i]),
            (gains[18, i], gains[19, i], gains[20, i]),
            (gains[21, i], gains[22, i], gains[23, i]))


def running_of(running, i):
    """Return vehicle i's running figures from rows (9, N)."""
    return (running[0, i], running[1, i], running[2, i], running[3, i], running[4, i],
            running[5, i], running[6, i], running[7, i], running[8, i])


def store_running(running, i, values):
    """Write vehicle i's running figures into rows (9, N)."""
    for j in range(9):
        running[j, i] = values[j]


compiled.jitable(controller.update_timing, controller._axis_output, controller.attitude_error,
                 controller.rate_command, controller.rate_control, controller.rate_torque,
                 metrics.levels, metrics.start, metrics.sample, metrics._cross, plant.saturate,
                 plant.clamp_rates, plant.advance, plant.outputs, plant.is_finite_state,
                 sensors.gyro_sample, profiles.gauss_markov_next, gains_of, running_of,
                 store_running, compiled.store_lag)


# The passes of one sample over a chunk of vehicles. Each is its own loop, so that LLVM
# vectorises those without a libm call (all but the attitude error's atan2).

def _start_chunk(omega, sigma, turbulence, turbulent, measured, last_omega, integral,
                 disturbance, running, diverged, clamped, target, band, axis, levels, angle,
                 first, last):
    """Set the loop's state of vehicles first..last before their first sample."""
    begin = metrics.start()
    for k in range(first, last):
        i = numba.uint64(k)
        a, angle[i], levels[0, i], levels[1, i], levels[2, i] = metrics.levels(
            quaternion_of(target, i), band)
        axis[0, i], axis[1, i], axis[2, i] = a
        diverged[i] = False
        clamped[i] = False
        for c in range(3):
            measured[c, i] = omega[c, i]
            last_omega[c, i] = omega[c, i]
            integral[c, i] = 0.0
            # The path's x_0 from its first 3 normals, as the profile draws it.
            disturbance[c, i] = sigma[c, i] * turbulence[c, i] if turbulent else 0.0
        store_running(running, i, begin)


def setpoint_of(time, step_time, target, i):
    """Return vehicle i's attitude setpoint at time s: level, or its target from step_time."""
    if time < step_time[i]:
        return IDENTITY
    return (target[0, i], target[1, i], target[2, i], target[3, i])


def _error_chunk(time, q, step_time, target, error, first, last):
    """Write the attitude error q_e of vehicles first..last (controller.attitude_error)."""
    rare = 0
    for k in range(first, last):
        i = numba.uint64(k)
        q_i = quaternion_of(q, i)
        norm, ordinary = compiled.ordinary_hypot4(q_i[0], q_i[1], q_i[2], q_i[3])
        e = controller.attitude_error(q_i, norm, setpoint_of(time, step_time, target, i))
        error[0, i], error[1, i], error[2, i], error[3, i] = e
        rare += not ordinary
    if rare:
        for k in range(first, last):
            i = numba.uint64(k)
            q_i = quaternion_of(q, i)
            if not compiled.ordinary_hypot4(q_i[0], q_i[1], q_i[2], q_i[3])[1]:
                e = controller.attitude_error(
                    q_i, primitives.hypot4(q_i[0], q_i[1], q_i[2], q_i[3]),
                    setpoint_of(time, step_time, target, i))
                error[0, i], error[1, i], error[2, i], error[3, i] = e


def _scale_chunk(error, scale, first, last):
    """Write the rotation scale of each attitude error (the atan2, a libm call)."""
    for k in range(first, last):
        i = numba.uint64(k)
        scale[i] = quaternion.rotation_scale(quaternion_of(error, i))


def _rate_chunk(fresh, dt, error, scale, gains, feed_forward, anti_windup, measured,
                last_omega, integral, torque, cut, first, last):
    """Write the torque, integral and cut of vehicles first..last: rate command and PID."""
    for k in range(first, last):
        i = numba.uint64(k)
        g = gains_of(gains, i)
        command = controller.rate_command(quaternion_of(error, i), scale[i], g[0], g[5])
        out, new_integral, saturated = controller.rate_control(
            fresh, dt, command, row3(measured, i), row3(last_omega, i), row3(integral, i), g,
            feed_forward, anti_windup)
        torque[0, i], torque[1, i], torque[2, i] = out
        integral[0, i], integral[1, i], integral[2, i] = new_integral
        last_omega[0, i], last_omega[1, i], last_omega[2, i] = row3(measured, i)
        cut[i] = saturated[0] or saturated[1] or saturated[2]


def _metrics_chunk(k, steps, time, q, step_time, target, axis, levels, transient, cut,
                   running, first, last):
    """Fold sample k of vehicles first..last into their running figures."""
    for j in range(first, last):
        i = numba.uint64(j)
        stepped = not time < step_time[i]
        hold = not (stepped and time < step_time[i] + transient)
        store_running(running, i, metrics.sample(
            running_of(running, i), k, time, quaternion_of(q, i),
            setpoint_of(time, step_time, target, i), stepped, hold, row3(axis, i),
            levels[0, i], levels[1, i], levels[2, i], k < steps and cut[i]))


def _turbulence_chunk(turbulence, phi, kick, m, disturbance, first, last):
    """Move each vehicle's turbulence path from its sample m to m + 1."""
    for k in range(first, last):
        i = numba.uint64(k)
        x = profiles.gauss_markov_next(
            row3(disturbance, i), row3(phi, i), row3(kick, i),
            (turbulence[3 + 3 * m, i], turbulence[4 + 3 * m, i], turbulence[5 + 3 * m, i]))
        disturbance[0, i], disturbance[1, i], disturbance[2, i] = x


def _window_chunk(time, window, window_torque, disturbance, first, last):
    """Write each vehicle's window disturbance at time s: its torque on start <= t < end."""
    for k in range(first, last):
        i = numba.uint64(k)
        d = row3(window_torque, i) if window[0, i] <= time < window[1, i] else ZERO
        disturbance[0, i], disturbance[1, i], disturbance[2, i] = d


def _advance_chunk(omega, q, inertia, tensor, actuator, time_constant, max_torque, limit, torque,
                   disturbance, saved, acting, step_clamped, h, first, last):
    """Saturate, step and clamp vehicles first..last; keep their state before in saved."""
    for k in range(first, last):
        i = numba.uint64(k)
        omega_i, q_i = row3(omega, i), quaternion_of(q, i)
        compiled.save_state(saved, omega, q, actuator, i)
        d = row3(disturbance, i)
        applied, _ = plant.saturate(row3(torque, i), row3(max_torque, i))
        total = (applied[0] + d[0], applied[1] + d[1], applied[2] + d[2])
        new_omega, step_clamped[i], new_q, new_lag, _, _, torque_on = plant.advance(
            omega_i, q_i, applied, total, h, principal_of(inertia, i),
            tensor_of(inertia, tensor, i), lag_of(actuator, time_constant, disturbance, i),
            None,
            row3(limit, i))
        omega[0, i], omega[1, i], omega[2, i] = new_omega
        q[0, i], q[1, i], q[2, i], q[3, i] = new_q
        compiled.store_lag(actuator, i, new_lag)
        acting[0, i], acting[1, i], acting[2, i] = torque_on


def _hold_and_read_gyro_chunk(omega, q, inertia, tensor, actuator, saved, acting, step_clamped,
                              diverged, clamped, gyro_on, gyro_normals, gyro, bias, gyro_active,
                              sampling, offset, sample_dt, measured, first, last):
    """
    After the step: the divergence hold, then the gyro's reading of vehicles first..last.

    A vehicle that diverged before this step was stepped all the same (so that the loop
    has no branch); its held state is put back here, as a Simulator never steps it.
    """
    for j in range(first, last):
        i = numba.uint64(j)
        held = diverged[i]
        if not held:
            omega_i, q_i = row3(omega, i), quaternion_of(q, i)
            a, e = plant.outputs(omega_i, row3(acting, i), principal_of(inertia, i),
                                 tensor_of(inertia, tensor, i))
            if plant.is_finite_state(omega_i, q_i, a, e, state_of(actuator, i)):
                if step_clamped[i]:
                    clamped[i] = True
            else:
                diverged[i] = held = True
        if held:
            compiled.restore_state(saved, omega, q, actuator, i)
        if gyro_on and gyro_active[i]:
            if sampling:
                reading, new_bias = sensors.gyro_sample(
                    row3(omega, i), row3(bias, i),
                    (gyro_normals[offset, i], gyro_normals[offset + 1, i],
                     gyro_normals[offset + 2, i], gyro_normals[offset + 3, i],
                     gyro_normals[offset + 4, i], gyro_normals[offset + 5, i]),
                    sample_dt, gyro[0, i], gyro[1, i])
                measured[0, i], measured[1, i], measured[2, i] = reading
                bias[0, i], bias[1, i], bias[2, i] = new_bias
        elif gyro_on:
            measured[0, i], measured[1, i], measured[2, i] = omega[0, i], omega[1, i], \
                omega[2, i]


compiled.jitable(_start_chunk, setpoint_of, _error_chunk, _scale_chunk, _rate_chunk,
                 _metrics_chunk, _turbulence_chunk, _window_chunk, _advance_chunk,
                 _hold_and_read_gyro_chunk)

# Rows of closed_loop_rows' scratch: saved state (10), acting torque, measured rate, last
# rate, integral, disturbance (3 each), attitude error (4), its scale, torque command (3).
SCRATCH = 33


@compiled.jit
def closed_loop_rows(steps, step_ns, max_interval_ns, omega, q, inertia, tensor, actuator,
                     time_constant, max_torque, limit, gains, feed_forward, anti_windup,
                     step_time, target, band, transient, axis, levels, angle, window,
                     window_torque,
                     turbulent, turbulence, turbulence_index, phi, kick, sigma, gyro_on,
                     gyro_normals, gyro, bias, gyro_active, decimation, running, diverged,
                     clamped, scratch, flags, estimator):
    """
    Run the closed loop of N vehicles for steps steps, in place; keep only the figures.

    steps: n; step_ns: h in integer ns; max_interval_ns: the controller's
    max_update_interval in ns. State, advanced in place: omega (3, N) rad/s, q (4, N)
    unit quaternions, actuator (3, N) N m with time_constant (N,) s, or both None (no
    lag). The plant: inertia (3, N) kg m^2, tensor (9, N) or None
    (:func:`..physics.compiled.tensor_of`), max_torque (3, N) N m, limit (3, N) rad/s.
    The controller: gains (24, N) (module docstring), feed_forward, anti_windup
    booleans. The setpoint: step_time (N,) s, target (4, N) normalised; the figures'
    settling band and transient s. Written first: each step's axis (3, N), levels
    (3, N) rows low, high, inside and angle (N,) rad (:func:`.metrics.levels`). The
    disturbance: window (2, N) start, end s and window_torque (3, N)
    N m; or, when turbulent, the turbulence profile's normals (3 (M + 1), N) of each
    path (its stream, in order, down a column), turbulence_index (steps,) int64 the
    path's sample at each step, phi, kick, sigma (3, N) its coefficients. The gyro,
    when gyro_on: normals (6 S, N) for S samples (down a column), gyro (2, N) rows N
    (rad/s/sqrt(Hz)) and B (rad/s^2/sqrt(Hz)), bias (3, N) rad/s (advanced in place),
    gyro_active (N,) bool (an inactive gyro reads the truth), sampled every
    decimation-th step. Written: running (9, N) (:func:`.metrics.sample`'s values after
    the last sample), diverged and clamped (N,) bool. Scratch: scratch (SCRATCH, N)
    float, flags (2, N) bool. estimator: None (always given: its None is the signature's),
    or an :class:`.estimation_kernel.Estimation`: the controller flies on its estimate.
    """
    n = omega.shape[1]
    h = step_ns / 1e9
    saved = scratch[0:10]
    acting = scratch[10:13]
    measured = scratch[13:16]
    last_omega = scratch[16:19]
    integral = scratch[19:22]
    disturbance = scratch[22:25]
    error = scratch[25:29]
    scale = scratch[29]
    torque = scratch[30:33]
    step_clamped = flags[0]
    cut = flags[1]
    for first in range(0, n, CHUNK):
        last = min(first + CHUNK, n)
        _start_chunk(omega, sigma, turbulence, turbulent, measured, last_omega, integral,
                     disturbance, running, diverged, clamped, target, band, axis, levels,
                     angle, first, last)
        cursor = 0
        samples = 0
        last_sample_ns = 0
        for k in range(steps + 1):
            time_ns = k * step_ns
            time = time_ns / 1e9
            if k == 0:
                fresh, dt = True, 0.0
            else:
                fresh, dt = controller.update_timing(time_ns, time_ns - step_ns,
                                                     max_interval_ns)
            # Without a gyro the controller reads the true rate, omega itself.
            seen_q, seen_rate = q, measured if gyro_on else omega
            if estimator is not None:
                estimation_kernel.filter_chunk(estimator, seen_rate, k == 0, h, first, last)
                seen_q, seen_rate = estimator.attitude, estimator.rates
            _error_chunk(time, seen_q, step_time, target, error, first, last)
            _scale_chunk(error, scale, first, last)
            _rate_chunk(fresh, dt, error, scale, gains, feed_forward, anti_windup, seen_rate,
                        last_omega, integral, torque, cut, first, last)
            _metrics_chunk(k, steps, time, q, step_time, target, axis, levels, transient, cut,
                           running, first, last)
            if k == steps:
                break
            if turbulent:
                for m in range(cursor, turbulence_index[k]):
                    _turbulence_chunk(turbulence, phi, kick, m, disturbance, first, last)
                cursor = max(cursor, turbulence_index[k])
            else:
                _window_chunk(time, window, window_torque, disturbance, first, last)
            _advance_chunk(omega, q, inertia, tensor, actuator, time_constant, max_torque, limit,
                           torque, disturbance, saved, acting, step_clamped, h, first, last)
            compiled.normalize_chunk(q, first, last)
            now_ns = time_ns + step_ns
            sampling = (k + 1) % decimation == 0
            _hold_and_read_gyro_chunk(omega, q, inertia, tensor, actuator, saved, acting,
                                      step_clamped, diverged, clamped, gyro_on, gyro_normals, gyro,
                                      bias, gyro_active, sampling, 6 * samples,
                                      (now_ns - last_sample_ns) / 1e9, measured, first, last)
            if estimator is not None:
                estimation_kernel.read_chunk(estimator, omega, q, sampling, samples > 0,
                                             6 * samples, (now_ns - last_sample_ns) / 1e9,
                                             first, last)
            if sampling:
                samples += 1
                last_sample_ns = now_ns


def signatures(combinations=((False, False), (False, True), (True, False), (True, True)),
               estimator=False):
    """
    Return (kernel, arguments) of :func:`closed_loop_rows` for each (tensor, lag) combination.

    combinations: (full inertia tensor, actuator lag) pairs, by default all four the
    package uses (:func:`..physics.compiled.prepare`); estimator: with the estimator
    (an :class:`.estimation_kernel.Estimation`), compiled on first use, not warmed.
    """
    n = 1
    one = np.ones((3, n))
    q = np.zeros((4, n))
    q[3] = 1.0
    tensor = np.zeros((9, n))
    tensor[3:6] = 1.0
    index = np.zeros(2, dtype=np.int64)
    examples = []
    for full, lagged in combinations:
        examples.append((closed_loop_rows, (
            2, 12_500_000, 500_000_000, np.zeros((3, n)), q.copy(), one,
            tensor if full else None,
            np.zeros((3, n)) if lagged else None, np.ones(n) if lagged else None,
            one, one, np.ones((24, n)), True, True, np.zeros(n), q.copy(), 0.02, 1.0,
            np.zeros((3, n)), np.zeros((3, n)), np.zeros(n), np.zeros((2, n)),
            np.zeros((3, n)),
            False, np.zeros((0, n)), index, one, one, one, False, np.zeros((0, n)),
            np.zeros((2, n)), np.zeros((3, n)), np.zeros(n, dtype=np.bool_), 1,
            np.zeros((RUNNING, n)), np.zeros(n, dtype=np.bool_),
            np.zeros(n, dtype=np.bool_), np.zeros((SCRATCH, n)),
            np.zeros((2, n), dtype=np.bool_))
            + (estimation_kernel.example(n) if estimator else None,)))
    return examples


def compile_signatures(progress=False):
    """Compile (or load) each signature of :func:`closed_loop_rows` the package uses."""
    return compiled.prepare(signatures(), progress=progress)
