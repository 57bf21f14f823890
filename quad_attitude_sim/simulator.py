"""
The stateful stepper that a node or a script drives, free of ROS.

It holds the angular velocity, the held torque command and disturbance, the
step count and the simulated time (an integer count of nanoseconds). Each
:meth:`Simulator.step` advances exactly one zero-order-hold RK4 step and
returns one :class:`StepResult`, from which every published topic of that step
is made. The same parameters and the same calls give the same bits.
"""

from typing import NamedTuple

from . import dynamics

__all__ = ['Simulator', 'StepResult']

ZERO = (0.0, 0.0, 0.0)


class StepResult(NamedTuple):
    """Everything one step produced; vectors are 3-tuples in the body frame."""

    step: int                   # steps taken since start or reset, this one included
    time_ns: int                # simulated time at the end of the step, ns
    angular_velocity: tuple     # rad/s, after the rate clamp
    applied_torque: tuple       # N m, the saturated control torque used over the step
    disturbance_torque: tuple   # N m, the external torque used over the step
    angular_acceleration: tuple  # rad/s^2 at the new state with the step's torques
    kinetic_energy: float       # J
    saturated: bool             # the command was cut to max_torque on some axis
    clamped: bool               # the rate clamp acted on some axis
    command_expired: bool       # the command timed out at the start of this step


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
        # Takes effect at the next step; the state is untouched.
        self._params = params

    def reset(self):
        """Return to initial_angular_velocity, clear inputs, restart time and step count."""
        self.angular_velocity = self._params.initial_angular_velocity
        self.command = ZERO
        self.command_time_ns = None
        self.disturbance = ZERO
        self.step_count = 0
        self.time_ns = 0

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

    def step(self):
        """Advance one RK4 step of step_size with the held inputs and return its result."""
        p = self._params
        expired = False
        if self.command_time_ns is not None and p.command_timeout > 0.0:
            if self.time_ns - self.command_time_ns >= round(p.command_timeout * 1e9):
                self.command = ZERO
                self.command_time_ns = None
                expired = True
        applied = dynamics.clamp(self.command, p.max_torque)
        dx, dy, dz = self.disturbance
        total = (applied[0] + dx, applied[1] + dy, applied[2] + dz)
        step_ns = p.step_ns
        free = dynamics.rk4_step(self.angular_velocity, p.inertia, total, step_ns / 1e9)
        omega = dynamics.clamp(free, p.max_angular_velocity)
        self.angular_velocity = omega
        self.step_count += 1
        self.time_ns += step_ns
        return StepResult(
            step=self.step_count,
            time_ns=self.time_ns,
            angular_velocity=omega,
            applied_torque=applied,
            disturbance_torque=self.disturbance,
            angular_acceleration=dynamics.angular_acceleration(omega, p.inertia, total),
            kinetic_energy=dynamics.kinetic_energy(omega, p.inertia),
            saturated=applied != self.command,
            clamped=omega != free,
            command_expired=expired,
        )
