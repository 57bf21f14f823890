"""
The stateful stepper that a node or a script drives, free of ROS.

It holds the angular velocity and attitude quaternion, the held torque command
and disturbance, the step count and the simulated time (an integer count of
nanoseconds). Each :meth:`Simulator.step` advances exactly one zero-order-hold
RK4 step and returns one :class:`StepResult`, from which every published topic
of that step is made. The same parameters and the same calls give the same
bits.
"""

import math
from typing import NamedTuple, Optional

from . import dynamics

__all__ = ['Simulator', 'StepResult']

ZERO = (0.0, 0.0, 0.0)


class StepResult(NamedTuple):
    """Everything one step produced; vectors are 3-tuples in the body frame."""

    step: int                   # steps taken since start or reset, this one included
    time_ns: int                # simulated time at the end of the step, ns
    angular_velocity: tuple     # rad/s, after the rate clamp
    orientation: tuple          # unit quaternion [x, y, z, w], body relative to world
    applied_torque: tuple       # N m, the saturated control torque used over the step
    disturbance_torque: tuple   # N m, the external torque used over the step
    angular_acceleration: tuple  # rad/s^2 at the new state with the step's torques
    kinetic_energy: float       # J
    saturated: bool             # the command was cut to max_torque on some axis
    clamped: bool               # the rate clamp acted on some axis
    command_expired: bool       # the command timed out at the start of this step
    diverged: bool              # the state is held at its last finite value
    energy_drift: Optional[float]    # relative, over the current torque-free stretch
    momentum_drift: Optional[float]  # relative |J omega| drift, same stretch


def _finite(values):
    return all(math.isfinite(v) for v in values)


def _momentum(omega, inertia):
    return math.hypot(*dynamics.angular_momentum(omega, inertia))


def _relative(value, reference):
    return abs(value - reference) / reference if reference > 0.0 else 0.0


class Simulator:
    """One rigid body under Euler's equations, stepped with zero-order-hold RK4."""

    def __init__(self, params):
        self._params = params
        self.reset()

    @property
    def params(self):
        """Return the validated parameter set in use (a :class:`~.params.SimParams`)."""
        return self._params

    @params.setter
    def params(self, params):
        # Takes effect at the next step; the state is untouched. New inertia changes the
        # invariants, so a torque-free stretch restarts its reference.
        self._params = params
        self._invariant_reference = None

    def reset(self):
        """Return to the initial state, clear inputs, restart time and the step count."""
        p = self._params
        self.angular_velocity = p.initial_angular_velocity
        self.orientation = dynamics.normalize_quaternion(p.initial_orientation)
        self.command = ZERO
        self.command_time_ns = None
        self.disturbance = ZERO
        self.step_count = 0
        self.time_ns = 0
        self.diverged = False
        # (energy, |J omega|) at the start of the current torque-free stretch, or None.
        self._invariant_reference = None
        # The latest drift seen in a torque-free stretch: (energy, momentum), relative.
        self.last_drift = None
        # Outputs of the last finite step, held while diverged: (acceleration, energy).
        self._held = (dynamics.angular_acceleration(self.angular_velocity, p.inertia, ZERO),
                      dynamics.kinetic_energy(self.angular_velocity, p.inertia))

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

        Nothing was applied for it: applied torque zero, no flags, no drift. This is
        the state a lockstep controller is offered before the first step (or after
        reset), with the acceleration and energy of the last finite state.
        """
        return self._result(ZERO, False, saturated=False, clamped=False, drift=(None, None))

    def _result(self, applied, expired, saturated, clamped, drift):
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
            saturated=saturated,
            clamped=clamped,
            command_expired=expired,
            diverged=self.diverged,
            energy_drift=drift[0],
            momentum_drift=drift[1],
        )

    def _track_invariants(self, before, after, energy_after, torque_free):
        """Return the relative (energy, momentum) drift of a torque-free stretch, or Nones."""
        if not torque_free:
            self._invariant_reference = None
            return (None, None)
        inertia = self._params.inertia
        if self._invariant_reference is None:
            self._invariant_reference = (dynamics.kinetic_energy(before, inertia),
                                         _momentum(before, inertia))
        energy0, momentum0 = self._invariant_reference
        self.last_drift = (_relative(energy_after, energy0),
                           _relative(_momentum(after, inertia), momentum0))
        return self.last_drift
