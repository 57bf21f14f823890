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
(:func:`.rigid_body.rk4_step_model`), a first-order actuator lag whose torque
tau_a is part of the integrated state (:func:`.rigid_body.rk4_step_lagged`), and
a gyro (:class:`.sensors.Gyro`) whose reading is ``measured_angular_velocity``;
``angular_velocity`` is always the truth. The ideal plant keeps its own path,
so its bits do not change.
"""

import math
from typing import NamedTuple, Optional

from . import sensors
from ..physics import rigid_body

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
    # NaN and inf propagate through a sum, so a finite sum settles it in one test; only a
    # sum that overflowed, or a non-finite term, is looked at term by term.
    return math.isfinite(sum(values)) or all(math.isfinite(v) for v in values)


def _rate_clamp(free, bounds, limit):
    """Return (omega, clamped): free (rad/s) under the rate clamp, and whether it acted."""
    wx, wy, wz = free
    lx, ly, lz, nx, ny, nz = bounds
    # Inside the limits the clamp would hand back the same values; a NaN fails every
    # comparison and goes to the clamp, which keeps it.
    if nx <= wx <= lx and ny <= wy <= ly and nz <= wz <= lz:
        return free, False
    omega = rigid_body.clamp(free, limit)
    return omega, omega != free


def _momentum(omega, inertia, tensor=None):
    if tensor is not None:
        return math.hypot(*rigid_body.angular_momentum_tensor(omega, tensor))
    return math.hypot(*rigid_body.angular_momentum(omega, inertia))


def _relative(value, reference):
    return abs(value - reference) / reference if reference > 0.0 else 0.0


# StepResult is built positionally with tuple.__new__: the class's own __new__ with
# sixteen keywords costs several times more per step. A new field must be added in both
# places that build it (Simulator.step and Simulator._result), in field order; a test
# checks that every step fills every field.
_new = tuple.__new__
_isfinite = math.isfinite
_NO_DRIFT = (None, None)


class Simulator:
    """
    One rigid body under Euler's equations, stepped with zero-order-hold RK4.

    What a step derives from the parameters and the held inputs (the step in s, the
    saturated command and whether it was cut, the total torque, the command's expiry
    time) is rebuilt when one of them changes (:meth:`command_torque`,
    :meth:`apply_disturbance`, :meth:`reset`, a new :attr:`params`, an expiry), never
    in :meth:`step`; so ``command``, ``command_time_ns`` and ``disturbance`` are read-only
    here and change only through those calls.
    """

    def __init__(self, params):
        self._params = params
        self._gyro = sensors.Gyro()
        self._gyro_on = self._lag_on = False
        self.time_ns = self.step_count = self._last_sample_ns = 0
        self._command = self.actuator_torque = self._disturbance = ZERO
        self._command_time_ns = None
        self._configure()
        self.reset()

    def _configure(self):
        """Choose the plant's step for the current parameters; make the gyro follow them."""
        p = self._params
        tensor = p.inertia_model
        self._tensor = tensor
        # None: the ideal plant, today's path. Otherwise the model of the inertia that the
        # fidelity steps take (the tensor's factor was made once, when p was validated).
        principal = rigid_body.PrincipalInertia.of(p.inertia)
        # The ideal step's copy as a plain tuple: CPython unpacks an exact tuple about three
        # times faster than a NamedTuple.
        self._principal = tuple(principal)
        self._model = None
        if tensor is not None or p.actuator_time_constant > 0.0:
            self._model = tensor if tensor is not None else principal
        # What every step reads of p, taken once per parameter set.
        self._step_ns = p.step_ns
        self._h = p.step_ns / 1e9
        self._inertia = p.inertia
        self._rate_limit = limit = p.max_angular_velocity
        self._rate_bounds = (limit[0], limit[1], limit[2], -limit[0], -limit[1], -limit[2])
        self._timeout_ns = (round(p.command_timeout * 1e9) if p.command_timeout > 0.0
                            else None)
        self._hold(self._command, self._command_time_ns, self._disturbance)
        lag_was_on, self._lag_on = self._lag_on, p.actuator_time_constant > 0.0
        if self._lag_on and not lag_was_on:
            # Switched on at runtime: the lag starts from the torque acting now, so the
            # applied torque stays continuous (at start and reset the command is zero).
            self.actuator_torque = self._applied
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

    def _hold(self, command, command_time_ns, disturbance):
        """Hold the inputs (N m, ns) and rebuild what every step derives from them."""
        applied = rigid_body.clamp(command, self._params.max_torque)
        dx, dy, dz = disturbance
        total = (applied[0] + dx, applied[1] + dy, applied[2] + dz)
        timeout = self._timeout_ns
        self._command, self._command_time_ns = command, command_time_ns
        self._disturbance = disturbance
        self._applied, self._saturated, self._total = applied, applied != command, total
        self._torque_free = total == ZERO
        # The first step that starts at or after this simulated time finds the command
        # expired: the same integer test as time_ns - command_time_ns >= timeout.
        self._deadline_ns = (None if command_time_ns is None or timeout is None
                             else command_time_ns + timeout)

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

    @property
    def command(self):
        """Return the held control torque command, N m, unsaturated (see command_torque)."""
        return self._command

    @property
    def command_time_ns(self):
        """Return the simulated time in ns at which the held command arrived, or None."""
        return self._command_time_ns

    @property
    def disturbance(self):
        """Return the held external torque, N m (see apply_disturbance)."""
        return self._disturbance

    def reset(self):
        """Return to the initial state, clear inputs, restart time and the step count."""
        p = self._params
        self.angular_velocity = p.initial_angular_velocity
        self.orientation = rigid_body.normalize_quaternion(p.initial_orientation)
        self._hold(ZERO, None, ZERO)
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
            return rigid_body.angular_acceleration(omega, self._params.inertia, torque)
        return rigid_body.angular_acceleration_model(omega, self._model, torque)

    def _energy(self, omega):
        if self._tensor is None:
            return rigid_body.kinetic_energy(omega, self._params.inertia)
        return rigid_body.kinetic_energy_tensor(omega, self._tensor)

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
        self._hold(tuple(float(v) for v in torque), self.time_ns, self._disturbance)

    def apply_disturbance(self, torque):
        """Hold an external torque (N m); it is added after saturation until replaced."""
        self._hold(self._command, self._command_time_ns, tuple(float(v) for v in torque))

    def command_age_ns(self):
        """Return simulated ns since the held command arrived, or None when none is held."""
        if self._command_time_ns is None:
            return None
        return self.time_ns - self._command_time_ns

    def step(self):
        """Advance one RK4 step of step_size with the held inputs and return its result."""
        # The ideal plant's step is most runs' hot loop: it reads what _hold and _configure
        # derived, keeps values in locals and writes _result's tuple out (same fields).
        time_ns, deadline = self.time_ns, self._deadline_ns
        expired = deadline is not None and time_ns >= deadline
        if expired:
            self._hold(ZERO, None, self._disturbance)
        step = self.step_count = self.step_count + 1
        time_ns = self.time_ns = time_ns + self._step_ns
        if self._model is not None:
            return self._step_model(expired)
        if self.diverged:
            return self._result(self._applied, expired, False, _NO_DRIFT)

        before, total = self.angular_velocity, self._total
        free, orientation = rigid_body.rk4_step_attitude(
            before, self.orientation, self._inertia, total, self._h)
        # _rate_clamp and _finite written out: their calls and the tuple they would need
        # cost a tenth of the step.
        wx, wy, wz = free
        lx, ly, lz, nx, ny, nz = self._rate_bounds
        if nx <= wx <= lx and ny <= wy <= ly and nz <= wz <= lz:
            omega, clamped = free, False
        else:
            omega = rigid_body.clamp(free, self._rate_limit)
            clamped = omega != free
        held = acceleration, energy = rigid_body.acceleration_and_energy(
            omega, self._principal, total)
        ax, ay, az = acceleration
        qx, qy, qz, qw = orientation
        # omega is in the sum through the energy, 0.5 sum(J_i w_i^2) with every J_i > 0: a
        # NaN or infinite component makes it NaN or infinite.
        if not (_isfinite(energy + ax + ay + az + qx + qy + qz + qw)
                or _finite(omega + orientation + acceleration + (energy,))):
            # Hold the last finite state until reset: nothing non-finite leaves here.
            self.diverged = True
            return self._result(self._applied, expired, False, _NO_DRIFT)
        self.angular_velocity, self.orientation, self._held = omega, orientation, held
        if self._torque_free and not clamped:
            energy_drift, momentum_drift = self._track_invariants(before, omega, energy)
        else:
            self._invariant_reference = energy_drift = momentum_drift = None
        if self._gyro_on:
            self._sample_gyro()
            measured = self._measured
        else:
            measured = self._measured = omega
        return _new(StepResult, (
            step, time_ns, omega, orientation, self._applied, self._disturbance,
            acceleration, energy, self._saturated, clamped, expired, False, energy_drift,
            momentum_drift, measured, self._gyro_variance))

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

    def _step_model(self, expired):
        """Take the step of a non-ideal plant: a full inertia tensor, an actuator lag, or both."""
        if self.diverged:
            return self._result(self._applied_now(), expired, False, _NO_DRIFT)
        lag = self._params.actuator_time_constant
        before = self.angular_velocity
        actuator = self.actuator_torque
        applied, disturbance = self._applied, self._disturbance
        if lag > 0.0:
            free, orientation, actuator = rigid_body.rk4_step_lagged(
                before, self.orientation, actuator, self._model, applied, disturbance,
                lag, self._h)
            # Torque-free only if tau_a was zero and stays zero over the whole step.
            torque_free = (self.actuator_torque == ZERO and applied == ZERO
                           and disturbance == ZERO)
        else:
            free, orientation = rigid_body.rk4_step_model(
                before, self.orientation, self._model, self._total, self._h)
            actuator = applied
            torque_free = self._torque_free
        omega, clamped = _rate_clamp(free, self._rate_bounds, self._rate_limit)
        acceleration = self._acceleration(omega, (
            actuator[0] + disturbance[0], actuator[1] + disturbance[1],
            actuator[2] + disturbance[2]))
        energy = self._energy(omega)
        if not _finite(omega + orientation + actuator + acceleration + (energy,)):
            self.diverged = True
            return self._result(self._applied_now(), expired, False, _NO_DRIFT)
        self.angular_velocity, self.orientation = omega, orientation
        self.actuator_torque = actuator
        self._held = (acceleration, energy)
        if torque_free and not clamped:
            drift = self._track_invariants(before, omega, energy)
        else:
            self._invariant_reference = None
            drift = _NO_DRIFT
        return self._result(self._applied_now(), expired, clamped, drift)

    def _applied_now(self):
        # The control torque acting at the end of the step: tau_a when lagged.
        return self.actuator_torque if self._lag_on else self._applied

    def _sample_gyro(self):
        """Take a gyro sample on published steps (every publish_decimation-th)."""
        if self.step_count % self._params.publish_decimation:
            return
        dt = (self.time_ns - self._last_sample_ns) / 1e9
        self._last_sample_ns = self.time_ns
        self._measured = self._gyro.measure(self.angular_velocity, dt)
        self._gyro_variance = self._gyro.variance(dt)

    def _result(self, applied, expired, clamped, drift):
        acceleration, energy = self._held
        if self._gyro_on:
            self._sample_gyro()
        else:
            # Gyro off: the reading is the truth, at no cost.
            self._measured = self.angular_velocity
        # In StepResult's field order (see _new above).
        return _new(StepResult, (
            self.step_count, self.time_ns, self.angular_velocity, self.orientation, applied,
            self._disturbance, acceleration, energy, self._saturated, clamped, expired,
            self.diverged, drift[0], drift[1], self._measured, self._gyro_variance))

    def _track_invariants(self, before, after, energy_after):
        """Return the relative (energy, momentum) drift of a torque-free stretch."""
        inertia, tensor = self._params.inertia, self._tensor
        if self._invariant_reference is None:
            self._invariant_reference = (self._energy(before), _momentum(before, inertia, tensor))
        energy0, momentum0 = self._invariant_reference
        self.last_drift = (_relative(energy_after, energy0),
                           _relative(_momentum(after, inertia, tensor), momentum0))
        return self.last_drift
