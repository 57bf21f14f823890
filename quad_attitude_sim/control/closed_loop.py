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
"""

import math
from typing import NamedTuple

import numpy as np

from .controller import AttitudeController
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
    # with an actuator lag the lagged torque tau_a at t_k (a state of the plant).
    control_torque: np.ndarray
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
                    orientation=None, measure=None):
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
    Returns a :class:`ClosedLoopRun`.
    """
    steps = int(steps)
    if steps < 0:
        raise ValueError(f'steps must be >= 0, got {steps}')
    changes = {}
    if angular_velocity is not None:
        changes['initial_angular_velocity'] = list(angular_velocity)
    if orientation is not None:
        changes['initial_orientation'] = list(orientation)
    if changes:
        sim_params = sim_params.with_changes(**changes)
    sim = Simulator(sim_params)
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
    diverged = np.zeros(rows, dtype=bool)
    clamped = np.zeros(rows, dtype=bool)
    lagged = sim_params.actuator_time_constant > 0.0
    for k in range(rows):
        now = sim.time_ns
        t = now / 1e9
        if attitude_of is not None:
            controller.set_attitude_setpoint(attitude_of(t))
        if rate_of is not None:
            controller.set_rate_setpoint(rate_of(t))
        current = sim.current_result()
        state = (current.orientation, current.angular_velocity)
        seen = ((current.orientation, current.measured_angular_velocity) if measure is None
                else measure(now, *state))
        command = controller.update(now, *seen)
        time_ns[k] = now
        q[k], omega[k] = state
        measured[k] = seen[1]
        q_sp[k] = controller.attitude_setpoint
        rate_cmd[k] = controller.rate_command
        torque[k] = command
        integral[k] = controller.integral
        saturated[k] = controller.saturated
        applied[k] = limits.clamp(command, max_torque)
        control[k] = current.applied_torque if lagged else applied[k]
        diverged[k] = current.diverged
        if k == steps:
            break
        sim.command_torque(command)
        if disturbance_of is not None:
            external[k] = sim_external = tuple(float(v) for v in disturbance_of(t))
            sim.apply_disturbance(sim_external)
        clamped[k + 1] = sim.step().clamped
    return ClosedLoopRun(time_ns, time_ns / 1e9, q, omega, q_sp, rate_cmd, torque, applied,
                         external, integral, saturated, measured, control, diverged, clamped)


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
