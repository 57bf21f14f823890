"""
The closed loop of N vehicles in one compiled kernel: controller, plant step, run figures.

Free of ROS. Per vehicle and per sample k = 0 .. n, :func:`closed_loop_rows` does what
:func:`.closed_loop.run_closed_loop` does with a :class:`~..sim.simulator.Simulator` and
an :class:`.controller.AttitudeController`, with the same functions compiled (numba):

1. the setpoint in force at t_k (level, or the run's target from its step time on);
2. the controller's update (:func:`.controller.control_law`) on the state the node
   publishes: the attitude, and the gyro's latest reading (the truth while its gyro is
   off);
3. the sample's body after the controller (:func:`after_control`), which the three
   closed loops (this one, :func:`.fused.law_rows` and :func:`.stepped.sample_rows`)
   share: the run's figures (:func:`.metrics.sample`), and for k < n the disturbance
   (a window torque, start <= t < end, or the turbulence profile's Gauss-Markov path),
   the plant step with the command held (:func:`..sim.batch.plant_chunk`: saturation,
   the RK4 step, the renormalisation, the outputs and the divergence hold), then the
   gyro's sample on published steps (:func:`..sim.sensors.gyro_sample`).

So vehicle i's figures are bit for bit those of its offline run (a test compares them
for every model the campaign samples). No trajectory is kept: each vehicle's state lives
in rows, and the figures are accumulated as the run goes.

The rows travel as records (namedtuples of arrays, unpacked once by each kernel): the
plant's :class:`..sim.batch.PlantState` and :class:`..sim.batch.PlantModel`, the run's
:class:`Run`, the :class:`Disturbance`, the :class:`Gyro` and the figures and work rows
:class:`Loop`, which every loop takes, bundled in one :class:`Rows`; the cascade's
:class:`Law`, and per sample a :class:`Sample`. A model that is off is a bare argument
None (numba removes its branches): tensor, the full inertia tensor's (9, N) rows, and
lag, a :class:`..sim.batch.Lag`; each is a signature. The gyro and the turbulence are
arrays with a neutral value when off (no normals, a run's gyro flagged inactive), so
they add none. An optional pass joins as one more bare argument of the kernels and of
:func:`after_control`, None when off, and the passes join each other: rotors, a
:class:`.rotor_loop.Rotors` (:mod:`.rotor_loop`: the allocation to the rotors, the
motor fault); faults, a :class:`.rotor_loop.SensorFaults` (stuck gyro axes and imu
dropouts, in the gyro's pass :func:`_gyro_chunk`; a dropped sample leaves the
controller and the estimator as they were); the estimator (:mod:`.estimation_kernel`,
an :class:`.estimation_kernel.Estimation`), which reads the accelerometer and
magnetometer at the end of the body after the controller, after the gyro (with its
stuck axes), and whose filter runs before the controller, which then flies on its
estimate (with the rotors too).

Rows: (3, N) rad/s, N m, kg m^2; (4, N) quaternions [x, y, z, w]; (N,) per vehicle;
gains (24, N): attitude_gain, rate_gain, rate_integral_gain, rate_derivative_gain,
integral_limit, max_rate_setpoint, max_torque, inertia (3 rows each, the controller's).
"""

from typing import NamedTuple

import numba
import numpy as np

from . import controller, estimation_kernel, metrics, rotor_loop
from .gains_rows import gains_of
from ..physics import compiled, primitives, quaternion
from ..physics.compiled import quaternion_of, row3
from ..sim import batch as plant_batch
from ..sim import plant, profiles, sensors
from ..sim.batch import Lag, PlantModel, PlantState, PlantStep

__all__ = ['CHUNK', 'Disturbance', 'FLAGS', 'Gyro', 'Law', 'Loop', 'RUNNING', 'Rows', 'Run',
           'SCRATCH', 'Sample', 'after_control', 'closed_loop_rows', 'compile_signatures',
           'example', 'records', 'signatures']

# Vehicles per chunk: every sample of a chunk is taken before the next chunk starts, so
# its rows (about 90 values per vehicle) stay in the core's L2 cache.
CHUNK = 2048
# Rows of the running figures (metrics.start()'s values).
RUNNING = len(metrics.start())

IDENTITY = (0.0, 0.0, 0.0, 1.0)
ZERO = (0.0, 0.0, 0.0)

# Rows of Loop.scratch: saved state (10), acting torque, measured rate, last rate,
# integral, disturbance (3 each), attitude error (4), its scale, torque command, applied
# torque, acceleration (3 each), energy; and of Loop.flags: the step's clamp, the
# controller's cut, the step's saturation.
SCRATCH = 40
FLAGS = 3


class Run(NamedTuple):
    """What every vehicle's run shares, and its setpoint: the steps, the step, the step time."""

    steps: int               # n: samples 0 .. n, steps 0 .. n - 1
    step_ns: int             # h, integer ns
    step_time: np.ndarray    # (N,) s: the target from then on, level before
    target: np.ndarray       # (4, N) unit quaternions
    band: float              # the figures' settling band (rad)
    transient: float         # s after the step time that the figures leave out


class Law(NamedTuple):
    """The reference cascade's gains and switches (controller.control_law)."""

    gains: np.ndarray        # (24, N), module docstring
    feed_forward: bool
    anti_windup: bool
    max_interval_ns: int     # the controller's max_update_interval


class Disturbance(NamedTuple):
    """The run's disturbance: a window torque, or the turbulence profile's path."""

    window: np.ndarray             # (2, N) start, end s
    window_torque: np.ndarray      # (3, N) N m on start <= t < end
    turbulent: bool                # the turbulence profile instead of the window
    turbulence: np.ndarray         # (3 (M + 1), N) each path's normals, down a column
    turbulence_index: np.ndarray   # (steps,) int64: the path's sample at each step
    phi: np.ndarray                # (3, N) the path's coefficients
    kick: np.ndarray               # (3, N)
    sigma: np.ndarray              # (3, N)


class Gyro(NamedTuple):
    """The gyro of N vehicles (Simulator's): its normals, densities, bias and rate."""

    on: bool                 # some vehicle's gyro is on
    normals: np.ndarray      # (6 S, N) for S samples, down a column
    noise: np.ndarray        # (2, N) rows N (rad/s/sqrt(Hz)) and B (rad/s^2/sqrt(Hz))
    bias: np.ndarray         # (3, N) rad/s, advanced in place
    active: np.ndarray       # (N,) bool: an inactive gyro reads the truth
    decimation: int          # a sample every decimation-th step


class Loop(NamedTuple):
    """The loop's figures (written) and work rows."""

    running: np.ndarray      # (RUNNING, N) metrics.sample's values after the last sample
    clamped: np.ndarray      # (N,) bool: the rate clamp acted in some step
    axis: np.ndarray         # (3, N), written first (metrics.levels)
    levels: np.ndarray       # (3, N) rows low, high, inside
    angle: np.ndarray        # (N,) rad
    scratch: np.ndarray      # (SCRATCH, N) float
    flags: np.ndarray        # (FLAGS, N) bool


class Sample(NamedTuple):
    """One sample k of vehicles first..last: its time, the disturbance's and gyro's step."""

    k: int
    time: float              # s, k step_size
    turbulence_from: int     # the turbulence path moves from this sample ...
    turbulence_to: int       # ... to this one before the step
    sampling: bool           # the gyro samples after the step
    offset: int              # the gyro's normals from this row
    sample_dt: float         # s since the gyro's last reading
    first: int               # the vehicles of the chunk
    last: int


class Rows(NamedTuple):
    """The records every closed loop takes whatever its models: the always-on rows."""

    run: Run
    state: PlantState
    model: PlantModel
    disturbance: Disturbance
    gyro: Gyro
    loop: Loop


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

def start_chunk(run, state, disturbance, loop, first, last):
    """Set the loop's state of vehicles first..last before their first sample."""
    omega, target, sigma, turbulence = state.omega, run.target, disturbance.sigma, \
        disturbance.turbulence
    turbulent, running, axis, levels, angle = (disturbance.turbulent, loop.running, loop.axis,
                                               loop.levels, loop.angle)
    scratch = loop.scratch
    measured, last_omega, integral, rows = (scratch[13:16], scratch[16:19], scratch[19:22],
                                            scratch[22:25])
    begin = metrics.start()
    for k in range(first, last):
        i = numba.uint64(k)
        a, angle[i], levels[0, i], levels[1, i], levels[2, i] = metrics.levels(
            quaternion_of(target, i), run.band)
        axis[0, i], axis[1, i], axis[2, i] = a
        state.diverged[i] = False
        loop.clamped[i] = False
        for c in range(3):
            measured[c, i] = omega[c, i]
            last_omega[c, i] = omega[c, i]
            integral[c, i] = 0.0
            # The path's x_0 from its first 3 normals, as the profile draws it.
            rows[c, i] = sigma[c, i] * turbulence[c, i] if turbulent else 0.0
        store_running(running, i, begin)


def setpoint_of(time, step_time, target, i):
    """Return vehicle i's attitude setpoint at time s: level, or its target from step_time."""
    if time < step_time[i]:
        return IDENTITY
    return (target[0, i], target[1, i], target[2, i], target[3, i])


def _error_chunk(time, q, run, error, first, last):
    """Write the attitude error q_e of vehicles first..last (controller.attitude_error)."""
    step_time, target = run.step_time, run.target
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


def _rate_chunk(timing, law, measured, loop, faults, first, last):
    """
    Write the torque, integral and cut of vehicles first..last: rate command and PID.

    timing: (time_ns, fresh, dt) of the sample, the controller's update_timing;
    measured (3, N): the rate it reads. faults (a :class:`.rotor_loop.SensorFaults`,
    None without them): a vehicle whose imu was dropped keeps its torque, integral and
    cut, and each update's timing runs from the vehicle's own last one.
    """
    time_ns, fresh, dt = timing
    gains, feed_forward, anti_windup = law.gains, law.feed_forward, law.anti_windup
    scratch, cut = loop.scratch, loop.flags[1]
    last_omega, integral, error, scale, torque = (scratch[16:19], scratch[19:22],
                                                  scratch[25:29], scratch[29], scratch[30:33])
    for k in range(first, last):
        i = numba.uint64(k)
        if faults is not None:
            if faults.dropped[i]:
                continue
            previous = faults.last_update[i]
            if previous < 0:
                fresh, dt = True, 0.0
            else:
                fresh, dt = controller.update_timing(time_ns, previous, law.max_interval_ns)
            faults.last_update[i] = time_ns
        g = gains_of(gains, i)
        command = controller.rate_command(quaternion_of(error, i), scale[i], g[0], g[5])
        out, new_integral, saturated = controller.rate_control(
            (fresh, dt), command, row3(measured, i), (row3(last_omega, i), row3(integral, i)),
            g, (feed_forward, anti_windup))
        torque[0, i], torque[1, i], torque[2, i] = out
        integral[0, i], integral[1, i], integral[2, i] = new_integral
        last_omega[0, i], last_omega[1, i], last_omega[2, i] = row3(measured, i)
        cut[i] = saturated[0] or saturated[1] or saturated[2]


def _metrics_chunk(sample, run, q, loop, first, last):
    """Fold sample k of vehicles first..last into their running figures."""
    k, time, cut, steps, transient = sample.k, sample.time, loop.flags[1], run.steps, \
        run.transient
    step_time, target, axis, levels, running = (run.step_time, run.target, loop.axis,
                                                loop.levels, loop.running)
    for j in range(first, last):
        i = numba.uint64(j)
        stepped = not time < step_time[i]
        hold = not (stepped and time < step_time[i] + transient)
        store_running(running, i, metrics.sample(
            running_of(running, i), k, time, quaternion_of(q, i),
            setpoint_of(time, step_time, target, i), (stepped, hold, k < steps and cut[i]),
            (row3(axis, i), levels[0, i], levels[1, i], levels[2, i])))


def _turbulence_chunk(disturbance, m, rows, first, last):
    """Move each vehicle's turbulence path from its sample m to m + 1."""
    turbulence, phi, kick = disturbance.turbulence, disturbance.phi, disturbance.kick
    for k in range(first, last):
        i = numba.uint64(k)
        x = profiles.gauss_markov_next(
            row3(rows, i), row3(phi, i), row3(kick, i),
            (turbulence[3 + 3 * m, i], turbulence[4 + 3 * m, i], turbulence[5 + 3 * m, i]))
        rows[0, i], rows[1, i], rows[2, i] = x


def _window_chunk(time, disturbance, rows, first, last):
    """Write each vehicle's window disturbance at time s: its torque on start <= t < end."""
    window, window_torque = disturbance.window, disturbance.window_torque
    for k in range(first, last):
        i = numba.uint64(k)
        d = row3(window_torque, i) if window[0, i] <= time < window[1, i] else ZERO
        rows[0, i], rows[1, i], rows[2, i] = d


def _gyro_chunk(sample, run, state, gyro, loop, faults, first, last):
    """
    After the step: the run's clamp flag, then the gyro's reading of vehicles first..last.

    faults (a :class:`.rotor_loop.SensorFaults`, None without them): the axes that stick
    at sample k hold the reading of t_k, the stuck axes hold theirs in this reading, and
    whether the imu of t_{k+1} is dropped. With faults the reading row always holds what
    the imu gives (the truth for a vehicle whose gyro is off, with its stuck axes);
    without, it holds the gyro's reading only while some vehicle's gyro is on.
    """
    omega, step_clamped, clamped = state.omega, loop.flags[0], loop.clamped
    measured, offset, k = loop.scratch[13:16], sample.offset, sample.k
    on, normals, noise, bias, active = gyro.on, gyro.normals, gyro.noise, gyro.bias, gyro.active
    for j in range(first, last):
        i = numba.uint64(j)
        if step_clamped[i]:
            clamped[i] = True
        if faults is not None and faults.stuck_step[i] == k:
            for c in range(3):
                faults.stuck[c, i] = measured[c, i]
        if on and active[i]:
            if sample.sampling:
                reading, new_bias = sensors.gyro_sample(
                    row3(omega, i), row3(bias, i),
                    (normals[offset, i], normals[offset + 1, i], normals[offset + 2, i],
                     normals[offset + 3, i], normals[offset + 4, i], normals[offset + 5, i]),
                    sample.sample_dt, noise[0, i], noise[1, i])
                measured[0, i], measured[1, i], measured[2, i] = reading
                bias[0, i], bias[1, i], bias[2, i] = new_bias
        elif on or faults is not None:
            measured[0, i], measured[1, i], measured[2, i] = omega[0, i], omega[1, i], \
                omega[2, i]
        if faults is not None:
            if faults.stuck_step[i] <= k:
                for c in range(3):
                    if faults.stuck_axes[c, i]:
                        measured[c, i] = faults.stuck[c, i]
            faults.dropped[i] = (faults.drop_first[i] <= k < faults.drop_end[i]
                                 and (k + 1) * run.step_ns <= faults.drop_until[i])


def after_control(sample, rows, tensor, lag, rotors, faults, estimator):
    """
    Take the sample's body after the controller, for vehicles sample.first..sample.last.

    The closed loops' one per-sample body on the always-on records rows (a
    :class:`Rows`): fold sample k into the figures; for k < n the disturbance, the
    plant step under the controller's torque (the command rows of loop.scratch; its cut
    in loop.flags) (:func:`..sim.batch.plant_chunk`, with the divergence hold), the
    run's clamp flag and the gyro's reading. A pass that joins the loop is one more bare
    argument here, None when off, called where it acts in this body. rotors
    (:class:`.rotor_loop.Rotors`): the motor fault of sample k starts before the step,
    and the command is the rotor speeds (:func:`.rotor_loop.fault_chunk`). faults
    (:class:`.rotor_loop.SensorFaults`): the gyro's reading holds its stuck axes, and
    the dropout's flag of the next sample (:func:`_gyro_chunk`). estimator: its sensors
    read after the gyro (:func:`.estimation_kernel.read_chunk`).
    """
    run, state, model, disturbance, loop = rows.run, rows.state, rows.model, \
        rows.disturbance, rows.loop
    first, last = sample.first, sample.last
    _metrics_chunk(sample, run, state.q, loop, first, last)
    if sample.k == run.steps:
        return
    scratch, flags = loop.scratch, loop.flags
    torques = scratch[22:25]
    if disturbance.turbulent:
        for m in range(sample.turbulence_from, sample.turbulence_to):
            _turbulence_chunk(disturbance, m, torques, first, last)
    else:
        _window_chunk(sample.time, disturbance, torques, first, last)
    if rotors is None:
        step = PlantStep(scratch[30:33], torques, scratch[33:36], scratch[36:39], scratch[39],
                         flags[2], flags[0], scratch[10:13])
        plant_batch.plant_chunk(state, model, step, scratch[0:10], tensor, lag, None, first,
                                last)
    else:
        rotor_loop.fault_chunk(sample.k, rotors, first, last)
        step = PlantStep(rotors.command, torques, scratch[33:36], scratch[36:39], scratch[39],
                         flags[2], flags[0], scratch[10:13])
        plant_batch.plant_chunk(state, model, step, scratch[0:10], tensor, lag, rotors.plant,
                                first, last)
    _gyro_chunk(sample, run, state, rows.gyro, loop, faults, first, last)
    if estimator is not None:
        estimation_kernel.read_chunk(estimator, state, sample)


compiled.jitable(start_chunk, setpoint_of, _error_chunk, _scale_chunk, _rate_chunk,
                 _metrics_chunk, _turbulence_chunk, _window_chunk, _gyro_chunk, after_control)


def sample_at(k, run, disturbance, gyro, counters, first, last):
    """
    Return (the Sample of k, the counters after it) in a whole run of vehicles first..last.

    counters: (the turbulence path's sample, the gyro's samples taken, the time of its last
    reading in ns), (0, 0, 0) before sample 0.
    """
    cursor, samples, last_sample_ns = counters
    time_ns = k * run.step_ns
    now_ns = time_ns + run.step_ns
    upto = disturbance.turbulence_index[k] if k < run.steps else cursor
    sampling = (k + 1) % gyro.decimation == 0
    sample = Sample(k, time_ns / 1e9, cursor, upto, sampling, 6 * samples,
                    (now_ns - last_sample_ns) / 1e9, first, last)
    if k < run.steps:
        cursor = max(cursor, upto)
        if sampling:
            samples += 1
            last_sample_ns = now_ns
    return sample, (cursor, samples, last_sample_ns)


def chunk_of(sample, first, last):
    """Return sample for the vehicles first..last."""
    return Sample(sample.k, sample.time, sample.turbulence_from, sample.turbulence_to,
                  sample.sampling, sample.offset, sample.sample_dt, first, last)


compiled.jitable(sample_at, chunk_of)


@compiled.jit
def closed_loop_rows(rows, law, tensor, lag, rotors, faults, estimator):
    """
    Run the closed loop of N vehicles for run.steps steps, in place; keep only the figures.

    rows: the always-on records of the module docstring (a :class:`Rows`): the run and
    its setpoint (:class:`Run`), the state advanced in place
    (:class:`..sim.batch.PlantState`: omega, q, diverged written), the plant
    (:class:`..sim.batch.PlantModel`, h = step_ns / 1e9), the :class:`Disturbance`, the
    :class:`Gyro` and the figures and scratch (:class:`Loop`); law: the cascade
    (:class:`Law`). The models, None when off: tensor (9, N) rows
    (:func:`..physics.compiled.tensor_of`), lag a :class:`..sim.batch.Lag`, rotors the
    rotors and the motor fault (:class:`.rotor_loop.Rotors`; the controller allocates
    to them), faults the gyro's stuck axes and the imu dropouts
    (:class:`.rotor_loop.SensorFaults`; always with the rotors, and alone with the
    ideal plant: a dropped sample leaves the controller as it was), estimator an
    :class:`.estimation_kernel.Estimation` (the controller flies on its estimate; with
    faults the estimator, as the controller, sees nothing of a dropped sample).
    """
    run, state, model, gyro, loop = rows.run, rows.state, rows.model, rows.gyro, rows.loop
    n = state.omega.shape[1]
    scratch, measured = loop.scratch, loop.scratch[13:16]
    error, scale = scratch[25:29], scratch[29]
    for first in range(0, n, CHUNK):
        last = min(first + CHUNK, n)
        start_chunk(run, state, rows.disturbance, loop, first, last)
        counters = (0, 0, 0)
        for k in range(run.steps + 1):
            sample, counters = sample_at(k, run, rows.disturbance, gyro, counters, first,
                                         last)
            time_ns = k * run.step_ns
            if k == 0:
                fresh, dt = True, 0.0
            else:
                fresh, dt = controller.update_timing(time_ns, time_ns - run.step_ns,
                                                     law.max_interval_ns)
            # Without a gyro the controller reads the true rate, omega itself; with the
            # faults the reading row holds it (with its stuck axes).
            seen_q, seen_rate = state.q, measured if gyro.on else state.omega
            if faults is not None:
                seen_rate = measured
            if estimator is not None:
                if faults is None:
                    estimation_kernel.filter_chunk(estimator, seen_rate, k == 0, model.h,
                                                   first, last)
                else:
                    estimation_kernel.filter_held_chunk(estimator, seen_rate, time_ns,
                                                        faults.dropped, first, last)
                seen_q, seen_rate = estimator.attitude, estimator.rates
            _error_chunk(sample.time, seen_q, run, error, first, last)
            _scale_chunk(error, scale, first, last)
            if rotors is None:
                _rate_chunk((time_ns, fresh, dt), law, seen_rate, loop, faults, first, last)
            else:
                rotor_loop.control_chunk(time_ns, law, seen_rate, loop, rotors, faults, first,
                                         last)
            after_control(sample, rows, tensor, lag, rotors, faults, estimator)


def records(g, steps, step_ns, band, transient, decimation, index_of_turbulence):
    """
    Return the kernels' records of a group's rows g, with new scratch rows.

    g: a namespace of the rows by their field names (:func:`..campaign.runs.group_inputs`).
    Returns (run, state, model, disturbance, gyro, loop, tensor, lag), the arguments of
    the closed loops around their controller's (:func:`closed_loop_rows`).
    """
    n = g.n
    lag = None if g.actuator is None else Lag(g.actuator, g.time_constant)
    step_ns = int(step_ns)
    return (Run(int(steps), step_ns, g.step_time, g.target, float(band), float(transient)),
            PlantState(g.omega, g.q, g.diverged),
            PlantModel(g.inertia, g.max_torque, g.limit, step_ns / 1e9),
            Disturbance(g.window, g.window_torque, bool(g.turbulent), g.turbulence,
                        index_of_turbulence, g.phi, g.kick, g.sigma),
            Gyro(bool(g.gyro_on), g.gyro_normals, g.gyro, g.bias, g.gyro_active,
                 int(decimation)),
            Loop(g.running, g.clamped, g.axis, g.levels, g.angle, np.zeros((SCRATCH, n)),
                 np.zeros((FLAGS, n), dtype=np.bool_)),
            g.tensor, lag)


def signatures(combinations=((False, False), (False, True), (True, False), (True, True)),
               estimator=False, rotors=False, faults=False):
    """
    Return (kernel, arguments) of :func:`closed_loop_rows` for each (tensor, lag) combination.

    combinations: (full inertia tensor, actuator lag) pairs, by default all four the
    package uses (:func:`..physics.compiled.prepare`); estimator: with the estimator
    (an :class:`.estimation_kernel.Estimation`); rotors: with the rotors and their
    sensor faults (:mod:`.rotor_loop`); faults: with the sensor faults (stuck axes,
    dropouts) alone. The variants with any are compiled where a campaign first needs
    them (:func:`..campaign.runner.prepare_kernels`), not warmed.
    """
    examples = []
    for full, lagged in combinations:
        run, state, model, disturbance, gyro, loop, tensor, lag = example(full, lagged)
        law = Law(np.ones((24, 1)), True, True, 500_000_000)
        examples.append((closed_loop_rows, (
            Rows(run, state, model, disturbance, gyro, loop), law, tensor, lag,
            rotor_loop.example() if rotors else None,
            rotor_loop.faults_example() if rotors or faults else None,
            estimation_kernel.example() if estimator else None)))
    return examples


def example(full=False, lagged=False):
    """Return records (as :func:`records`) of one vehicle with these models, for signatures."""
    from types import SimpleNamespace
    n = 1
    one = np.ones((3, n))
    q = np.zeros((4, n))
    q[3] = 1.0
    tensor = np.zeros((9, n))
    tensor[3:6] = 1.0
    g = SimpleNamespace(
        n=n, omega=np.zeros((3, n)), q=q.copy(), inertia=one, tensor=tensor if full else None,
        actuator=np.zeros((3, n)) if lagged else None,
        time_constant=np.ones(n) if lagged else None, max_torque=one, limit=one,
        step_time=np.zeros(n), target=q.copy(), window=np.zeros((2, n)),
        window_torque=np.zeros((3, n)), turbulent=False, turbulence=np.zeros((0, n)),
        phi=one, kick=one, sigma=one, gyro_on=False, gyro_normals=np.zeros((0, n)),
        gyro=np.zeros((2, n)), bias=np.zeros((3, n)), gyro_active=np.zeros(n, dtype=np.bool_),
        axis=np.zeros((3, n)), levels=np.zeros((3, n)), angle=np.zeros(n),
        running=np.zeros((RUNNING, n)), diverged=np.zeros(n, dtype=np.bool_),
        clamped=np.zeros(n, dtype=np.bool_))
    return records(g, 2, 12_500_000, 0.02, 1.0, 1, np.zeros(2, dtype=np.int64))


def compile_signatures(progress=False):
    """Compile (or load) each signature of :func:`closed_loop_rows` the package uses."""
    return compiled.prepare(signatures(), progress=progress)
