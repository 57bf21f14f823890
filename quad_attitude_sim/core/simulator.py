"""
The stateful stepper that a node or a script drives, free of ROS.

It holds the angular velocity and attitude quaternion, the held torque command
and disturbance, the step count and the simulated time (an integer count of
nanoseconds). Each :meth:`Simulator.step` advances exactly one zero-order-hold
RK4 step and returns one :class:`StepResult`, from which every published topic
of that step is made. The same parameters and the same calls give the same
bits.

The plant is the ideal one of the study unless a fidelity parameter turns a
model on (see :meth:`~.params.SimParams.models`): a full inertia tensor
(:func:`.dynamics.rk4_step_model`), a first-order actuator lag whose torque
tau_a is part of the integrated state (:func:`.dynamics.rk4_step_lagged`), and
a gyro (:class:`.sensors.Gyro`) whose reading is ``measured_angular_velocity``;
``angular_velocity`` is always the truth. The ideal plant keeps its own path,
so its bits do not change.
"""

import math
from typing import NamedTuple, Optional

from . import dynamics, sensors

__all__ = ['Simulator', 'StepResult']

ZERO = (0.0, 0.0, 0.0)


class StepResult(NamedTuple):
    """Everything one step produced; vectors are 3-tuples in the body frame."""

    step: int                   # steps taken since start or reset, this one included
    time_ns: int                # simulated time at the end of the step, ns
    angular_velocity: tuple     # rad/s, after the rate clamp
    orientation: tuple          # unit quaternion [x, y, z, w], body relative to world
    applied_torque: tuple       # N m, the control torque: saturated command, or tau_a
    #                             after the step when actuator_time_constant > 0
    disturbance_torque: tuple   # N m, the external torque used over the step
    angular_acceleration: tuple  # rad/s^2 at the new state with the step's torques
    kinetic_energy: float       # J
    saturated: bool             # the command was cut to max_torque on some axis
    clamped: bool               # the rate clamp acted on some axis
    command_expired: bool       # the command timed out at the start of this step
    diverged: bool              # the state is held at its last finite value
    energy_drift: Optional[float]    # relative, over the current torque-free stretch
    momentum_drift: Optional[float]  # relative |J omega| drift, same stretch
    # The gyro's latest sample (rad/s), taken on published steps (every
    # publish_decimation-th); the truth itself while the gyro model is off.
    measured_angular_velocity: tuple = ZERO
    gyro_variance: float = 0.0  # (rad/s)^2, white-noise variance N^2 / dt of that sample


def _finite(values):
    return all(math.isfinite(v) for v in values)


def _momentum(omega, inertia, tensor=None):
    if tensor is not None:
        return math.hypot(*dynamics.angular_momentum_tensor(omega, tensor))
    return math.hypot(*dynamics.angular_momentum(omega, inertia))


def _relative(value, reference):
    return abs(value - reference) / reference if reference > 0.0 else 0.0


class Simulator:
    """One rigid body under Euler's equations, stepped with zero-order-hold RK4."""

    def __init__(self, params):
        self._params = params
        self._gyro = sensors.Gyro()
        self._gyro_on = self._lag_on = False
        self.time_ns = self.step_count = self._last_sample_ns = 0
        self.command = self.actuator_torque = ZERO
        self._configure()
        self.reset()

    def _configure(self):
        """Choose the plant's step for the current parameters; make the gyro follow them."""
        p = self._params
        tensor = p.inertia_model
        self._tensor = tensor
        # None: the ideal plant, today's path. Otherwise the model of the inertia that the
        # fidelity steps take (the tensor's factor was made once, when p was validated).
        self._model = None
        if tensor is not None or p.actuator_time_constant > 0.0:
            self._model = tensor if tensor is not None else dynamics.PrincipalInertia.of(
                p.inertia)
        lag_was_on, self._lag_on = self._lag_on, p.actuator_time_constant > 0.0
        if self._lag_on and not lag_was_on:
            # Switched on at runtime: the lag starts from the torque acting now, so the
            # applied torque stays continuous (at start and reset the command is zero).
            self.actuator_torque = dynamics.clamp(self.command, p.max_torque)
        gyro = self._gyro
        gyro.noise_density = p.gyro_noise_density
        gyro.bias_random_walk = p.gyro_bias_random_walk
        # Seed and initial bias are initial conditions: they act at the next reset.
        gyro.seed, gyro.initial_bias = p.noise_seed, p.gyro_bias
        was_on, self._gyro_on = self._gyro_on, gyro.active
        if self._gyro_on and not was_on:
            # Switched on at runtime: the first interval starts at the last published step.
            self._last_sample_ns = self.time_ns - (
                self.step_count % p.publish_decimation) * p.step_ns

    @property
    def params(self):
        """Return the validated parameter set in use (a :class:`~.params.SimParams`)."""
        return self._params

    @params.setter
    def params(self, params):
        # Takes effect at the next step; the state is untouched. New inertia changes the
        # invariants, so a torque-free stretch restarts its reference.
        self._params = params
        self._configure()
        self._invariant_reference = None

    def reset(self):
        """Return to the initial state, clear inputs, restart time and the step count."""
        p = self._params
        self.angular_velocity = p.initial_angular_velocity
        self.orientation = dynamics.normalize_quaternion(p.initial_orientation)
        self.command = ZERO
        self.command_time_ns = None
        self.disturbance = ZERO
        # The lagged control torque tau_a (N m), a state when actuator_time_constant > 0.
        self.actuator_torque = ZERO
        self._gyro.reset()
        self._gyro_on = self._gyro.active
        self._measured = self.angular_velocity
        self._gyro_variance = 0.0
        self._last_sample_ns = 0
        self.step_count = 0
        self.time_ns = 0
        self.diverged = False
        # (energy, |J omega|) at the start of the current torque-free stretch, or None.
        self._invariant_reference = None
        # The latest drift seen in a torque-free stretch: (energy, momentum), relative.
        self.last_drift = None
        # Outputs of the last finite step, held while diverged: (acceleration, energy).
        self._held = (self._acceleration(self.angular_velocity, ZERO),
                      self._energy(self.angular_velocity))

    def _acceleration(self, omega, torque):
        if self._model is None:
            return dynamics.angular_acceleration(omega, self._params.inertia, torque)
        return dynamics.angular_acceleration_model(omega, self._model, torque)

    def _energy(self, omega):
        if self._tensor is None:
            return dynamics.kinetic_energy(omega, self._params.inertia)
        return dynamics.kinetic_energy_tensor(omega, self._tensor)

    @property
    def measured_angular_velocity(self):
        """Return the gyro's latest reading in rad/s (the truth while the gyro is off)."""
        return self._measured

    @property
    def gyro_bias(self):
        """Return the gyro's current bias in rad/s."""
        return self._gyro.bias

    def command_torque(self, torque):
        """Hold a control torque command (N m, unsaturated) from the current simulated time."""
        self.command = tuple(float(v) for v in torque)
        self.command_time_ns = self.time_ns

    def apply_disturbance(self, torque):
        """Hold an external torque (N m); it is added after saturation until replaced."""
        self.disturbance = tuple(float(v) for v in torque)

    def command_age_ns(self):
        """Return simulated ns since the held command arrived, or None when none is held."""
        if self.command_time_ns is None:
            return None
        return self.time_ns - self.command_time_ns

    def _expire_command(self, timeout_s):
        if self.command_time_ns is None or timeout_s <= 0.0:
            return False
        if self.time_ns - self.command_time_ns < round(timeout_s * 1e9):
            return False
        self.command = ZERO
        self.command_time_ns = None
        return True

    def step(self):
        """Advance one RK4 step of step_size with the held inputs and return its result."""
        p = self._params
        expired = self._expire_command(p.command_timeout)
        applied = dynamics.clamp(self.command, p.max_torque)
        dx, dy, dz = self.disturbance
        total = (applied[0] + dx, applied[1] + dy, applied[2] + dz)
        step_ns = p.step_ns
        self.step_count += 1
        self.time_ns += step_ns

        before = self.angular_velocity
        if self._model is not None:
            return self._step_model(p, applied, expired, before)
        if not self.diverged:
            free, orientation = dynamics.rk4_step_attitude(
                before, self.orientation, p.inertia, total, step_ns / 1e9)
            omega = dynamics.clamp(free, p.max_angular_velocity)
            acceleration = dynamics.angular_acceleration(omega, p.inertia, total)
            energy = dynamics.kinetic_energy(omega, p.inertia)
            if _finite(omega + orientation + acceleration + (energy,)):
                self.angular_velocity, self.orientation = omega, orientation
                self._held = (acceleration, energy)
            else:
                # Hold the last finite state until reset: nothing non-finite leaves here.
                self.diverged = True
        if self.diverged:
            return self._result(applied, expired, saturated=applied != self.command,
                                clamped=False, drift=(None, None))

        clamped = omega != free
        drift = self._track_invariants(before, omega, energy, total == ZERO and not clamped)
        return self._result(applied, expired, applied != self.command, clamped, drift)

    def current_result(self):
        """
        Return the current state as a :class:`StepResult` of no step (step and time unchanged).

        No command was applied for it: no flags, no drift, and the applied torque is
        zero, or with an actuator lag the lagged torque tau_a acting now (N m, a state
        of the plant). This is the state a lockstep controller is offered before the
        first step (or after reset, or again on resume), with the acceleration and
        energy of the last finite state. The gyro takes no sample for it, so asking
        changes no random stream: the reading is its latest sample with that sample's
        variance (the truth before the first sample, at start and after reset), or
        the truth with variance zero while the gyro is off.
        """
        applied = self.actuator_torque if self._lag_on else ZERO
        if self._gyro_on:
            measured, variance = self._measured, self._gyro_variance
        else:
            measured, variance = self.angular_velocity, 0.0
        acceleration, energy = self._held
        return StepResult(
            step=self.step_count,
            time_ns=self.time_ns,
            angular_velocity=self.angular_velocity,
            orientation=self.orientation,
            applied_torque=applied,
            disturbance_torque=self.disturbance,
            angular_acceleration=acceleration,
            kinetic_energy=energy,
            saturated=False,
            clamped=False,
            command_expired=False,
            diverged=self.diverged,
            energy_drift=None,
            momentum_drift=None,
            measured_angular_velocity=measured,
            gyro_variance=variance,
        )

    def _step_model(self, p, applied, expired, before):
        """Take the step of a non-ideal plant: a full inertia tensor, an actuator lag, or both."""
        lag = p.actuator_time_constant
        actuator = self.actuator_torque
        disturbance = self.disturbance
        h = p.step_ns / 1e9
        if not self.diverged:
            if lag > 0.0:
                free, orientation, actuator = dynamics.rk4_step_lagged(
                    before, self.orientation, actuator, self._model, applied, disturbance,
                    lag, h)
                # Torque-free only if tau_a was zero and stays zero over the whole step.
                torque_free = (self.actuator_torque == ZERO and applied == ZERO
                               and disturbance == ZERO)
            else:
                total = (applied[0] + disturbance[0], applied[1] + disturbance[1],
                         applied[2] + disturbance[2])
                free, orientation = dynamics.rk4_step_model(
                    before, self.orientation, self._model, total, h)
                actuator = applied
                torque_free = total == ZERO
            omega = dynamics.clamp(free, p.max_angular_velocity)
            acceleration = self._acceleration(omega, (
                actuator[0] + disturbance[0], actuator[1] + disturbance[1],
                actuator[2] + disturbance[2]))
            energy = self._energy(omega)
            if _finite(omega + orientation + actuator + acceleration + (energy,)):
                self.angular_velocity, self.orientation = omega, orientation
                self.actuator_torque = actuator
                self._held = (acceleration, energy)
            else:
                self.diverged = True
        if self.diverged:
            return self._result(self._applied(applied), expired,
                                saturated=applied != self.command, clamped=False,
                                drift=(None, None))
        clamped = omega != free
        drift = self._track_invariants(before, omega, energy, torque_free and not clamped)
        return self._result(self._applied(applied), expired, applied != self.command, clamped,
                            drift)

    def _applied(self, saturated):
        # The control torque acting at the end of the step: tau_a when lagged.
        return self.actuator_torque if self._params.actuator_time_constant > 0.0 else saturated

    def _sample_gyro(self):
        """Take a gyro sample on published steps (every publish_decimation-th)."""
        if self.step_count % self._params.publish_decimation:
            return
        dt = (self.time_ns - self._last_sample_ns) / 1e9
        self._last_sample_ns = self.time_ns
        self._measured = self._gyro.measure(self.angular_velocity, dt)
        self._gyro_variance = self._gyro.variance(dt)

    def _result(self, applied, expired, saturated, clamped, drift):
        acceleration, energy = self._held
        if self._gyro_on:
            self._sample_gyro()
        else:
            # Gyro off: the reading is the truth, at no cost.
            self._measured = self.angular_velocity
        return StepResult(
            step=self.step_count,
            time_ns=self.time_ns,
            angular_velocity=self.angular_velocity,
            orientation=self.orientation,
            applied_torque=applied,
            disturbance_torque=self.disturbance,
            angular_acceleration=acceleration,
            kinetic_energy=energy,
            saturated=saturated,
            clamped=clamped,
            command_expired=expired,
            diverged=self.diverged,
            energy_drift=drift[0],
            momentum_drift=drift[1],
            measured_angular_velocity=self._measured,
            gyro_variance=self._gyro_variance,
        )

    def _track_invariants(self, before, after, energy_after, torque_free):
        """Return the relative (energy, momentum) drift of a torque-free stretch, or Nones."""
        if not torque_free:
            self._invariant_reference = None
            return (None, None)
        inertia, tensor = self._params.inertia, self._tensor
        if self._invariant_reference is None:
            self._invariant_reference = (self._energy(before), _momentum(before, inertia, tensor))
        energy0, momentum0 = self._invariant_reference
        self.last_drift = (_relative(energy_after, energy0),
                           _relative(_momentum(after, inertia, tensor), momentum0))
        return self.last_drift
