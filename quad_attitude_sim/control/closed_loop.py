"""
The offline closed loop: the attitude controller driving the simulator, free of ROS.

The very control-law code of the ``attitude_controller`` node
(:class:`~.control.AttitudeController`) drives :class:`~.simulator.Simulator`,
with the simulator's state and integer time, and its torque held over the next
zero-order-hold RK4 step. The lockstep loop over DDS (attitude_sim and
attitude_controller in two processes) gives the same trajectory, bit for bit;
a test compares them.

One sample k = 0 .. n of the loop is: the state at t_k, the setpoints at t_k,
the controller's update at t_k, then (for k < n) the torque and the
disturbance at t_k held over the step to t_{k+1}. The last sample's torque is
the answer to the final state, as the DDS loop also computes it.

The controller sees what attitude_sim publishes on ``imu``
(:meth:`~.simulator.Simulator.current_result`: the step's result, or the
initial state): the attitude, and the gyro's reading as the rate, which is
the truth while the gyro model is off and carries its noise and bias when it
is on. The plant's fidelity models (inertia tensor, actuator lag) act as in
the node.

With ``actuation: motors`` the controller (``output: motors``) allocates its torque to
4 rotor speeds, held over the step as attitude_sim holds motor_cmd. During an imu
dropout (the step's result has ``imu_dropped``) the controller sees nothing: no update,
and the plant steps on with the held command, as in the lockstep handshake.
"""

import math
from typing import NamedTuple

import numpy as np

from .controller import AttitudeController
from .estimator import AttitudeEstimator
from ..physics import limits
from ..sim.simulator import Simulator

__all__ = ['ClosedLoopRun', 'run_closed_loop', 'sine_gain', 'step_response', 'StepResponse']


class ClosedLoopRun(NamedTuple):
    """The samples of one closed-loop run; row k is time t_k, n + 1 rows in all."""

    time_ns: np.ndarray           # (n + 1,) int64, simulated ns from 0
    time: np.ndarray              # (n + 1,) s
    orientation: np.ndarray       # (n + 1, 4) quaternion [x, y, z, w], body relative to world
    angular_velocity: np.ndarray  # (n + 1, 3) rad/s, body frame
    attitude_setpoint: np.ndarray  # (n + 1, 4) the controller's unit setpoint quaternion
    rate_command: np.ndarray      # (n + 1, 3) rad/s, the rate setpoint the rate loop followed
    torque_cmd: np.ndarray        # (n + 1, 3) N m, the controller's output at t_k
    applied_torque: np.ndarray    # (n + 1, 3) N m, torque_cmd saturated by the simulator
    disturbance: np.ndarray       # (n + 1, 3) N m, external torque held from t_k
    integral: np.ndarray          # (n + 1, 3) N m, the rate integral after the update
    saturated: np.ndarray         # (n + 1, 3) bool, the controller's output was cut
    # (n + 1, 3) rad/s, the rate the controller saw at t_k: the imu's, the gyro's
    # reading (the truth while the gyro is off), or what measure returned.
    measured_angular_velocity: np.ndarray
    # (n + 1, 3) N m, the control torque acting on the body at t_k: applied_torque, or
    # with an actuator lag the lagged torque tau_a at t_k (a state of the plant), or with
    # the motors the rotors' torque at t_k.
    control_torque: np.ndarray
    # (n + 1, 4) the attitude the controller flew on at t_k: the estimator's estimate
    # (world frame ENU), or the imu's attitude (the truth) without an estimator.
    seen_orientation: np.ndarray = None
    # Motors (actuation motors), else None: (n + 1, 4) rad/s, the commands held from t_k
    # and the rotor speeds at t_k; (n + 1,) N, the rotors' collective thrust at t_k.
    motor_commands: np.ndarray = None
    rotor_speeds: np.ndarray = None
    thrust: np.ndarray = None
    # (n + 1,) bool: the imu of t_k was dropped (a dropout): the controller saw nothing.
    imu_dropped: np.ndarray = None
    diverged: np.ndarray = None   # (n + 1,) bool, the plant holds its last finite state at t_k
    clamped: np.ndarray = None    # (n + 1,) bool, the rate clamp acted in the step to t_k


def _schedule(value):
    """Return a function of t (s) for None, a constant, or a callable."""
    if value is None or callable(value):
        return value
    constant = tuple(float(v) for v in value)
    return lambda t: constant


def run_closed_loop(sim_params, controller_params, steps, attitude_setpoint=None,
                    rate_setpoint=None, disturbance=None, angular_velocity=None,
                    orientation=None, measure=None, estimator=None, faults=None,
                    controller=None):
    """
    Run the controller and the simulator in a closed loop for steps steps; return a run.

    sim_params: a validated :class:`~.params.SimParams` (step_size, inertia,
    limits; its initial_angular_velocity and initial_orientation are the initial
    state unless angular_velocity (rad/s) or orientation ([x, y, z, w]) are
    given). controller_params: a validated :class:`~.params.ControllerParams`.
    attitude_setpoint, rate_setpoint, disturbance: each None (the controller's
    initial setpoint; no disturbance), a constant, or a function of t in s
    (a :class:`~.profiles.Profile` is one) evaluated at t_k; quaternions
    [x, y, z, w], rates in rad/s, the disturbance in N m, held over the step.
    measure: optional ``measure(time_ns, orientation, angular_velocity) ->
    (orientation, angular_velocity)``, what the controller sees of the true
    state (a sensor model of its own, in place of the imu's attitude and gyro
    reading); by default what attitude_sim publishes on imu.
    estimator: optional :class:`~.params.EstimatorParams`: the controller flies on the
    estimate of :class:`~.estimator.AttitudeEstimator` (the attitude_estimator node's
    code) fed what attitude_sim publishes on imu/data_raw and imu/mag at t_k (the gyro,
    the accelerometer and, with use_mag, the magnetometer), as the three-process
    lockstep loop sim -> estimator -> controller does; with world_frame 'enu'.
    faults: optional ``faults(t) -> {parameter: value}``, the fault parameters of the
    simulator at t (a :class:`~..sim.profiles.FaultSchedule`), applied at t_k before
    the step from t_k, as the scenario node sets them on attitude_sim.
    controller: optional object flown in place of ``AttitudeController(controller_params)``
    (a controller of the user's, :class:`~..campaign.single.Vehicle`), with its
    interface: ``set_attitude_setpoint``, ``update(time_ns, orientation,
    angular_velocity) -> torque``, ``attitude_setpoint``, ``rate_command``, ``integral``,
    ``saturated`` and, with ``output: motors``, ``motor_commands`` and ``allocation``.
    Returns a :class:`ClosedLoopRun`; with ``actuation: motors`` the controller must have
    ``output: motors``, and the other way round.
    """
    steps = int(steps)
    if steps < 0:
        raise ValueError(f'steps must be >= 0, got {steps}')
    if estimator is not None and measure is not None:
        raise ValueError('give measure or estimator, not both')
    motors = sim_params.motors
    if motors != (controller_params.output == 'motors'):
        raise ValueError(f"actuation '{sim_params.actuation}' needs the controller's output "
                         f"'{sim_params.actuation}', got '{controller_params.output}'")
    changes = {}
    if angular_velocity is not None:
        changes['initial_angular_velocity'] = list(angular_velocity)
    if orientation is not None:
        changes['initial_orientation'] = list(orientation)
    if changes:
        sim_params = sim_params.with_changes(**changes)
    sim = Simulator(sim_params)
    filter_ = None
    if estimator is not None:
        if estimator.world_frame != 'enu':
            raise ValueError("the closed loop's estimator must have world_frame 'enu'")
        filter_ = AttitudeEstimator(estimator)
        sim.sample_imu = True
    if controller is None:
        controller = AttitudeController(controller_params)
    attitude_of, rate_of = _schedule(attitude_setpoint), _schedule(rate_setpoint)
    disturbance_of = _schedule(disturbance)
    max_torque = sim_params.max_torque

    rows = steps + 1
    time_ns = np.empty(rows, dtype=np.int64)
    q = np.empty((rows, 4))
    omega = np.empty((rows, 3))
    q_sp = np.empty((rows, 4))
    rate_cmd = np.empty((rows, 3))
    torque = np.empty((rows, 3))
    applied = np.empty((rows, 3))
    external = np.zeros((rows, 3))
    integral = np.empty((rows, 3))
    saturated = np.empty((rows, 3), dtype=bool)
    measured = np.empty((rows, 3))
    control = np.empty((rows, 3))
    seen_q = np.empty((rows, 4))
    diverged = np.zeros(rows, dtype=bool)
    clamped = np.zeros(rows, dtype=bool)
    lagged = sim_params.actuator_time_constant > 0.0
    if motors:
        commands, speeds, thrust = np.empty((rows, 4)), np.empty((rows, 4)), np.empty(rows)
    dropped = np.zeros(rows, dtype=bool)
    command = (0.0, 0.0, 0.0)
    for k in range(rows):
        now = sim.time_ns
        t = now / 1e9
        current = sim.current_result()
        state = (current.orientation, current.angular_velocity)
        if not dropped[k]:
            if attitude_of is not None:
                controller.set_attitude_setpoint(attitude_of(t))
            if rate_of is not None:
                controller.set_rate_setpoint(rate_of(t))
            if filter_ is not None:
                seen = filter_.update(now, current.measured_angular_velocity,
                                      current.measured_specific_force,
                                      current.measured_magnetic_field if estimator.use_mag
                                      else None)
            elif measure is None:
                seen = (current.orientation, current.measured_angular_velocity)
            else:
                seen = measure(now, *state)
            command = controller.update(now, *seen)
            measured[k], seen_q[k] = seen[1], seen[0]
        else:
            # A dropout: nothing reached the controller (nor the estimator).
            measured[k] = current.measured_angular_velocity
            seen_q[k] = seen_q[k - 1] if k else current.orientation
        time_ns[k] = now
        q[k], omega[k] = state
        q_sp[k] = controller.attitude_setpoint
        rate_cmd[k] = controller.rate_command
        torque[k] = command
        integral[k] = controller.integral
        saturated[k] = controller.saturated
        if motors:
            applied[k] = controller.allocation.torque
            commands[k], speeds[k], thrust[k] = (controller.motor_commands,
                                                 current.rotor_speeds, current.thrust)
        else:
            applied[k] = limits.clamp(command, max_torque)
        control[k] = current.applied_torque if lagged or motors else applied[k]
        diverged[k] = current.diverged
        if k == steps:
            break
        if faults is not None:
            changes = {name: value for name, value in faults(t).items()
                       if _value(getattr(sim.params, name)) != _value(value)}
            if changes:
                sim.params = sim.params.with_changes(**changes)
        if dropped[k]:
            pass   # no update: the held command stays
        elif motors:
            sim.command_motors(controller.motor_commands)
        else:
            sim.command_torque(command)
        if disturbance_of is not None:
            external[k] = sim_external = tuple(float(v) for v in disturbance_of(t))
            sim.apply_disturbance(sim_external)
        step_result = sim.step()
        dropped[k + 1] = step_result.imu_dropped
        clamped[k + 1] = step_result.clamped
    extra = (commands, speeds, thrust) if motors else (None, None, None)
    return ClosedLoopRun(time_ns, time_ns / 1e9, q, omega, q_sp, rate_cmd, torque, applied,
                         external, integral, saturated, measured, control, seen_q, *extra,
                         dropped, diverged, clamped)


def _value(value):
    """Return a parameter value comparable with a validated one (lists as tuples)."""
    return tuple(value) if isinstance(value, (list, tuple)) else value


class StepResponse(NamedTuple):
    """Figures of one step response; times in s, from the step; NaN when not reached."""

    rise_time: float           # 10 % to 90 % of the step, linearly interpolated
    overshoot: float           # largest excursion past the target, % of the step
    settling_time: float       # from the step until it stays within +-2 % of the step
    steady_state_error: float  # mean of (value - target) over the last 10 % of the window
    peak_time: float           # time of the largest value in the step's direction


def _crossing(t, y, level, direction):
    """Return the first time y reaches level (going in direction), interpolated; NaN if never."""
    reached = np.nonzero((y - level) * direction >= 0.0)[0]
    if len(reached) == 0:
        return math.nan
    i = reached[0]
    if i == 0:
        return t[0]
    return t[i - 1] + (level - y[i - 1]) / (y[i] - y[i - 1]) * (t[i] - t[i - 1])


def step_response(t, y, start, end, target, band=0.02):
    """
    Return the :class:`StepResponse` of samples y(t) to a step at start towards target.

    The window is start <= t < end; the step is from y's value at start to target.
    Rise time is 10 % to 90 % of the step (linear interpolation between samples);
    overshoot the largest excursion past target in % of the step; settling time
    the time from start after which |y - target| stays within band (2 %) of the
    step until the window ends (NaN if it never does, or only at its last
    sample); steady-state error the mean of y - target over the window's last
    10 %.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    inside = (t >= start) & (t < end)
    t, y = t[inside], y[inside]
    step = target - y[0]
    if step == 0.0 or len(t) < 2:
        return StepResponse(math.nan, math.nan, math.nan, math.nan, math.nan)
    direction = 1.0 if step > 0.0 else -1.0
    rise = (_crossing(t, y, y[0] + 0.9 * step, direction)
            - _crossing(t, y, y[0] + 0.1 * step, direction))
    excursion = (y - target) * direction
    overshoot = max(0.0, float(excursion.max()) / abs(step) * 100.0)
    outside = np.nonzero(np.abs(y - target) > band * abs(step))[0]
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] + 1 < len(t) - 1:
        settling = float(t[outside[-1] + 1] - start)
    else:
        settling = math.nan
    tail = t >= t[-1] - 0.1 * (t[-1] - t[0])
    steady = float(np.mean(y[tail] - target))
    peak = float(t[int(np.argmax(y * direction))] - start)
    return StepResponse(float(rise), overshoot, settling, steady, peak)


def sine_gain(t, y, frequency, settle):
    """
    Return the gain |Y| of y(t) at frequency (Hz), fitted over whole periods after settle s.

    A least-squares fit of a + b sin(2 pi f t) + c cos(2 pi f t) over the
    largest whole number of periods after t = settle; returns (sqrt(b^2 + c^2),
    phase in rad of b sin + c cos against sin).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    period = 1.0 / frequency
    periods = math.floor((t[-1] - settle) / period + 1e-9)
    if periods < 1:
        raise ValueError(f'no whole period of {frequency:g} Hz after {settle:g} s')
    use = (t >= t[-1] - periods * period - 1e-12)
    w = 2.0 * math.pi * frequency * t[use]
    basis = np.column_stack([np.ones_like(w), np.sin(w), np.cos(w)])
    (_, b, c), *_ = np.linalg.lstsq(basis, y[use], rcond=None)
    return math.hypot(b, c), math.atan2(c, b)
