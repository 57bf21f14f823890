"""
The plant of N vehicles stepped as one batch, each exactly as a Simulator steps its body.

Free of ROS. :class:`BatchPlant` holds the state of N vehicles as the compiled kernel's
rows (:mod:`.compiled`) and takes one zero-order-hold RK4 step of all of them per
:meth:`BatchPlant.step`, with the simulator's plant models: torque saturation, the
disturbance, the full inertia tensor, the actuator lag, the rate clamp, and the hold
of a diverged vehicle's last finite state. Vehicle i's angular velocity, attitude,
applied torque, angular acceleration, kinetic energy and flags are bit for bit those
of a :class:`.simulator.Simulator` made from the same parameters and given the same
commands and disturbances (a test compares them). What a node adds around a
Simulator's step (the command watchdog, the gyro's sampling at the published rate,
the invariants' drift) stays with the node; :class:`.sensors.GyroBank` is the gyro
for N vehicles.

Each vehicle is a validated :class:`.params.SimParams` of its own (its inertia,
products, limits, initial state), with two rules for the batch: one step size for
all, and each model on for all vehicles or for none (the full tensor: some product
non-zero; the lag: actuator_time_constant > 0), because the kernel takes one
arithmetic for the whole batch, as the Simulator takes the principal-axis path for
zero products.

Units: rad/s, kg m^2, N m, s, J. Arrays are rows: (3, N), (4, N) for quaternions
[x, y, z, w], (N,) per vehicle.
"""

from typing import NamedTuple

import numpy as np

from ..physics import rigid_body

__all__ = ['BatchPlant', 'BatchStep']


class BatchStep(NamedTuple):
    """What one step produced for N vehicles; the fields of a StepResult, as rows."""

    angular_velocity: np.ndarray      # (3, N) rad/s, after the rate clamp
    orientation: np.ndarray           # (4, N) unit quaternions [x, y, z, w]
    applied_torque: np.ndarray        # (3, N) N m: the saturated command, or tau_a
    disturbance_torque: np.ndarray    # (3, N) N m, the external torque of the step
    angular_acceleration: np.ndarray  # (3, N) rad/s^2 at the new state
    kinetic_energy: np.ndarray        # (N,) J
    saturated: np.ndarray             # (N,) the command was cut to max_torque
    clamped: np.ndarray               # (N,) the rate clamp acted
    diverged: np.ndarray              # (N,) the state is held at its last finite value


def _same(name, vehicles, value_of):
    first = value_of(vehicles[0])
    for i, p in enumerate(vehicles):
        if value_of(p) != first:
            raise ValueError(f'vehicle {i}: {name} must be the same for every vehicle of a '
                             f'batch ({value_of(p)!r} against {first!r})')
    return first


class BatchPlant:
    """N vehicles' plants as kernel rows; :meth:`step` is N Simulator steps in one call."""

    def __init__(self, vehicles):
        from ..physics import compiled   # numba: loaded by batch users only
        self._compiled = compiled
        vehicles = list(vehicles)
        if not vehicles:
            raise ValueError('a batch needs at least one vehicle')
        self.n = n = len(vehicles)
        self.step_ns = _same('step_size', vehicles, lambda p: p.step_ns)
        self.h = self.step_ns / 1e9
        self.actuator = None
        self._configure(vehicles, np.zeros((3, n)))
        self.omega = np.zeros((3, n))
        self.orientation = np.zeros((4, n))
        self.diverged = np.zeros(n, dtype=bool)
        self._acceleration = np.zeros((3, n))
        self._energy = np.zeros(n)
        self._nothing = np.empty((0, n, 3))
        self._no_limit = np.full(3, np.inf)
        self.reset()

    def configure(self, vehicles, command):
        """
        Take new parameters for the same N vehicles from the next step on; the state stays.

        As a Simulator given new params: an actuator lag switched on starts from the
        held command (3, N) N m saturated to the new max_torque, the torque acting
        until now, so the applied torque is continuous; switched off, tau_a is
        dropped. The step size cannot change.
        """
        vehicles = list(vehicles)
        if len(vehicles) != self.n:
            raise ValueError(f'{len(vehicles)} vehicles given to a batch of {self.n}')
        if _same('step_size', vehicles, lambda p: p.step_ns) != self.step_ns:
            raise ValueError('the step size of a batch cannot change')
        self._configure(vehicles, np.asarray(command, dtype=float))

    def _configure(self, vehicles, command):
        full = _same('the full inertia tensor (inertia_products non-zero)', vehicles,
                     lambda p: p.inertia_model is not None)
        lagged = _same('the actuator lag (actuator_time_constant > 0)', vehicles,
                       lambda p: p.actuator_time_constant > 0.0)

        def rows(name):
            return np.array([getattr(p, name) for p in vehicles], dtype=float).T.copy()

        self.vehicles = vehicles
        self.inertia = rows('inertia')
        self.max_torque = rows('max_torque')
        self.limit = rows('max_angular_velocity')
        self.tensor = None
        self._model = rigid_body.PrincipalInertia.batch(self.inertia.T)
        if full:
            # Each vehicle's factor was made (and checked) when its parameters were
            # validated; the rows are its fields.
            models = [p.inertia_model for p in vehicles]
            self._model = rigid_body.InertiaTensor(*(np.array(f) for f in zip(*models)))
            self.tensor = np.array(self._model[3:])
        self.time_constant = (np.array([p.actuator_time_constant for p in vehicles])
                              if lagged else None)
        if not lagged:
            self.actuator = None
        elif self.actuator is None:
            self.actuator = np.clip(command, -self.max_torque, self.max_torque)

    def reset(self, index=None):
        """Return vehicles index (all by default) to their initial state, as Simulator.reset."""
        index = np.arange(self.n) if index is None else np.atleast_1d(index)
        for i in index.tolist():
            p = self.vehicles[i]
            self.omega[:, i] = p.initial_angular_velocity
            self.orientation[:, i] = rigid_body.normalize_quaternion(p.initial_orientation)
        if self.actuator is not None:
            self.actuator[:, index] = 0.0
        self.diverged[index] = False
        zero = np.zeros((3, len(index)))
        omega = self.omega[:, index]
        with np.errstate(all='ignore'):
            self._acceleration[:, index] = self._rate(omega, zero, index)
            self._energy[index] = self._kinetic(omega, index)

    def _fields(self, index):
        if index is None:
            return self._model
        return type(self._model)(*(f[index] for f in self._model))

    def _rate(self, omega, torque, index=None):
        """Return omega' (3, k) by the vehicles' Euler equations: Simulator's formulas."""
        model = self._fields(index)
        if self.tensor is None:
            return np.array(rigid_body._principal_rhs(*omega, *torque, model))
        return np.array(rigid_body._tensor_rhs(*omega, *torque, model))

    def _kinetic(self, omega, index=None):
        """Return the kinetic energy (k,) in J: Simulator's formulas."""
        model = self._fields(index)
        if self.tensor is None:
            return rigid_body.kinetic_energy(omega.T, np.array(model[:3]).T)
        return rigid_body.kinetic_energy_tensor(omega, model)

    def step(self, command, disturbance=None):
        """
        Advance every vehicle one RK4 step of step_size with its command and disturbance.

        command: (3, N) N m, each vehicle's held torque command (saturated here to
        its max_torque); disturbance: (3, N) N m or None for zero, added after
        saturation (not lagged). Diverged vehicles stay held until :meth:`reset`.
        Returns a :class:`BatchStep` of new arrays.
        """
        command = np.asarray(command, dtype=float)
        if disturbance is None:
            d = np.zeros((3, self.n))
        else:
            d = np.asarray(disturbance, dtype=float)
        if command.shape != (3, self.n) or d.shape != (3, self.n):
            raise ValueError(f'command and disturbance must have shape (3, {self.n})')
        # rigid_body.clamp's rule, NaN kept: np.clip returns the value or the bound.
        applied = np.clip(command, -self.max_torque, self.max_torque)
        before = (self.omega.copy(), self.orientation.copy(),
                  None if self.actuator is None else self.actuator.copy())
        free = self.omega
        if self.actuator is None:
            total = np.ascontiguousarray(applied + d)
            if self.tensor is None:
                self._compiled.rk4_rows(free, self.orientation, self.inertia, total, total, total,
                                        self.h, 1, self._no_limit, self._nothing)
            else:
                self._compiled.rk4_model_rows(free, self.orientation, self.inertia, total, total,
                                              total, self.h, 1, self._no_limit, self._nothing,
                                              self.tensor, None, None, None, None)
            acting = total
        else:
            s = np.ascontiguousarray(applied)
            self._compiled.rk4_model_rows(free, self.orientation, self.inertia, s, s, s, self.h, 1,
                                          self._no_limit, self._nothing, self.tensor,
                                          self.actuator, self.time_constant,
                                          np.ascontiguousarray(d), self._nothing)
            acting = self.actuator + d
        omega = np.clip(free, -self.limit, self.limit)
        clamped = np.any(omega != free, axis=0)
        with np.errstate(all='ignore'):
            # A diverging vehicle overflows here, silently as on the Simulator's floats.
            acceleration = self._rate(omega, acting)
            energy = self._kinetic(omega)
        state = [omega, self.orientation, acceleration, energy[None]]
        if self.actuator is not None:
            state.append(self.actuator)
        finite = np.all(np.isfinite(np.concatenate(state)), axis=0)
        held = self.diverged | ~finite
        self.diverged |= ~finite
        self.omega = omega
        if held.any():
            # Held at the last finite state (and its outputs) until reset, as Simulator.
            omega[:, held] = before[0][:, held]
            self.orientation[:, held] = before[1][:, held]
            if self.actuator is not None:
                self.actuator[:, held] = before[2][:, held]
            acceleration[:, held] = self._acceleration[:, held]
            energy[held] = self._energy[held]
            clamped &= ~held
        self._acceleration, self._energy = acceleration, energy
        return BatchStep(
            angular_velocity=omega.copy(), orientation=self.orientation.copy(),
            applied_torque=(applied if self.actuator is None else self.actuator.copy()),
            disturbance_torque=d.copy(), angular_acceleration=acceleration.copy(),
            kinetic_energy=energy.copy(), saturated=np.any(applied != command, axis=0),
            clamped=clamped, diverged=self.diverged.copy())
