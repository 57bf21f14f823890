"""
The plant of N vehicles stepped as one batch, each exactly as a Simulator steps its body.

Free of ROS. :class:`BatchPlant` holds the state of N vehicles as rows (:mod:`..physics.
compiled`) and takes one zero-order-hold RK4 step of all of them per
:meth:`BatchPlant.step`, in one compiled call of the plant step of :mod:`.plant`: torque
saturation, the disturbance, the full inertia tensor, the actuator lag, the rate clamp,
and the hold of a diverged vehicle's last finite state. Vehicle i's angular velocity,
attitude, applied torque, angular acceleration, kinetic energy and flags are bit for
bit those of a :class:`.simulator.Simulator` made from the same parameters and given the
same commands and disturbances (a test compares them). What a node adds around a
Simulator's step (the command watchdog, the gyro's sampling at the published rate,
the invariants' drift) stays with the node; :class:`.sensors.GyroBank` is the gyro
for N vehicles.

Each vehicle is a validated :class:`.params.SimParams` of its own (its inertia,
products, limits, initial state), with two rules for the batch: one step size for
all, and each model on for all vehicles or for none (the full tensor: some product
non-zero; the lag: actuator_time_constant > 0; the rotors: actuation motors), because
one compiled step serves the whole batch.

With the rotors the command rows are 4 rotor speeds per vehicle (rad/s), clamped to
each vehicle's speed range, and each vehicle has its own mixer (its geometry,
coefficients and motor efficiencies), time constants and rotor inertia.

Units: rad/s, kg m^2, N m, s, J. Arrays are rows: (3, N), (4, N) for quaternions
[x, y, z, w], (N,) per vehicle.
"""

from typing import NamedTuple

import numba
import numba.extending
import numpy as np

from . import plant
from ..physics import compiled, quaternion, rigid_body
from ..physics.compiled import (lag_of, mixer_of, principal_of, quaternion_of, row3, row4,
                                state_of, tensor_of)

__all__ = ['BatchPlant', 'BatchStep', 'Lag', 'PlantModel', 'PlantState', 'PlantStep', 'Rotors',
           'compile_signatures', 'plant_chunk', 'plant_rows', 'signatures']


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
    rotor_speeds: np.ndarray = None   # (4, N) rad/s with the rotors, else None
    thrust: np.ndarray = None         # (N,) N, the rotors' collective thrust, else None


# The records of a plant step ----------------------------------------------------------------

class PlantState(NamedTuple):
    """The state of N vehicles' plants, advanced in place (rows)."""

    omega: np.ndarray        # (3, N) rad/s
    q: np.ndarray            # (4, N) unit quaternions [x, y, z, w]
    diverged: np.ndarray     # (N,) bool: held at the last finite state until reset


class PlantModel(NamedTuple):
    """The plant of N vehicles that every model shares (rows), and the step size."""

    inertia: np.ndarray      # (3, N) kg m^2, the principal moments (or the diagonal)
    max_torque: np.ndarray   # (3, N) N m, the saturation
    limit: np.ndarray        # (3, N) rad/s, the rate clamp
    h: float                 # s


class PlantStep(NamedTuple):
    """
    One plant step's inputs and outputs of N vehicles (rows, written in place).

    Without the divergence hold (saved None) an output may be None: not kept.
    """

    command: np.ndarray       # (3, N) N m, or (4, N) rad/s rotor speeds with the rotors
    disturbance: np.ndarray   # (3, N) N m, added after saturation (not lagged)
    applied: np.ndarray       # (3, N) N m written: the control torque on the body
    acceleration: np.ndarray  # (3, N) rad/s^2 written (kept for a held vehicle)
    energy: np.ndarray        # (N,) J written (kept for a held vehicle)
    saturated: np.ndarray     # (N,) bool written: the command was cut
    clamped: np.ndarray       # (N,) bool written: the rate clamp acted in this step
    acting: np.ndarray        # (3, N) N m scratch: the torque acting at the step's end


class Lag(NamedTuple):
    """The actuator lag of N vehicles: its state and time constants (a bare model)."""

    actuator: np.ndarray        # (3, N) N m, tau_a, advanced in place
    time_constant: np.ndarray   # (N,) s, each > 0


class Rotors(NamedTuple):
    """The rotors of N vehicles (a bare model): state, ranges, mixers, thrust."""

    speeds: np.ndarray       # (4, N) rad/s, advanced in place
    up: np.ndarray           # (N,) s, the time constant while speeding up
    down: np.ndarray         # (N,) s, while slowing down
    low: np.ndarray          # (N,) rad/s, the speed range
    high: np.ndarray         # (N,) rad/s
    mixer: np.ndarray        # (12, N) rows b_x, b_y, b_z of 4 each (N m s^2)
    gyroscopic: np.ndarray   # (4, N) J_r s_i (kg m^2)
    thrust_row: np.ndarray   # (4, N) e_i k_f (N s^2)
    thrust: np.ndarray       # (N,) N written: the collective thrust (None: not kept)
    redo: np.ndarray         # (N,) bool scratch: the vehicles stepped again one by one


def lag_rows(lag):
    """Return (actuator, time_constant) rows of a Lag record, or (None, None) without one."""


@numba.extending.overload(lag_rows, jit_options=compiled._OPTIONS)
def _lag_rows(lag):
    if compiled._absent(lag):
        return lambda lag: (None, None)
    return lambda lag: (lag.actuator, lag.time_constant)


def holds(saved):
    """Return True when the step holds diverged vehicles (saved rows given), else False."""
    if saved is None:
        return False
    return True


def put3(rows, i, values):
    """Write 3 values into column i of rows (3, N); nothing when rows is None (not kept)."""


@numba.extending.overload(put3, jit_options=compiled._OPTIONS)
def _put3(rows, i, values):
    if compiled._absent(rows):
        return lambda rows, i, values: None

    def put(rows, i, values):
        rows[0, i], rows[1, i], rows[2, i] = values[0], values[1], values[2]
    return put


def put1(row, i, value):
    """Write value into row[i] (N,); nothing when row is None (not kept)."""


@numba.extending.overload(put1, jit_options=compiled._OPTIONS)
def _put1(row, i, value):
    if compiled._absent(row):
        return lambda row, i, value: None

    def put(row, i, value):
        row[i] = value
    return put


def take4(rows, row, i):
    """Return (rows[0..2, i], row[i]), or zeros when rows is None (nothing kept)."""


@numba.extending.overload(take4, jit_options=compiled._OPTIONS)
def _take4(rows, row, i):
    if compiled._absent(rows):
        return lambda rows, row, i: (0.0, 0.0, 0.0, 0.0)
    return lambda rows, row, i: (rows[0, i], rows[1, i], rows[2, i], row[i])


# The compiled step -----------------------------------------------------------------------

def _torque_chunk(state, model, step, saved, tensor, lag, first, last):
    """Saturate, step and clamp vehicles first..last; keep their state before in saved."""
    omega, q = state.omega, state.q
    actuator, time_constant = lag_rows(lag)
    inertia, max_torque, limit, h = model.inertia, model.max_torque, model.limit, model.h
    command, disturbance, applied = step.command, step.disturbance, step.applied
    saturated, clamped, acting = step.saturated, step.clamped, step.acting
    for k in range(first, last):
        i = numba.uint64(k)
        applied_i, cut = plant.saturate(row3(command, i), row3(max_torque, i))
        put1(saturated, i, cut)
        dx, dy, dz = row3(disturbance, i)
        total = (applied_i[0] + dx, applied_i[1] + dy, applied_i[2] + dz)
        omega_i, q_i = row3(omega, i), quaternion_of(q, i)
        if saved is not None:
            compiled.save_state(saved, omega, q, actuator, i)
        new_omega, clamped_i, new_q, _, _, control, torque = plant.advance(
            omega_i, q_i, (applied_i, total), (h, principal_of(inertia, i), row3(limit, i)),
            tensor_of(inertia, tensor, i), lag_of(actuator, time_constant, disturbance, i),
            None)
        put1(clamped, i, clamped_i)
        omega[0, i], omega[1, i], omega[2, i] = new_omega
        q[0, i], q[1, i], q[2, i], q[3, i] = new_q
        put3(actuator, i, control)
        put3(applied, i, control)
        put3(acting, i, torque)


def _output_or_hold_chunk(state, model, step, saved, tensor, actuator, first, last):
    """Take the outputs of vehicles first..last, or hold those not finite at their last state."""
    omega, q, diverged, inertia = state.omega, state.q, state.diverged, model.inertia
    acting, applied, clamped = step.acting, step.applied, step.clamped
    acceleration, energy = step.acceleration, step.energy
    for k in range(first, last):
        i = numba.uint64(k)
        omega_i, q_i = row3(omega, i), quaternion_of(q, i)
        lag = state_of(actuator, i)
        a, e = plant.outputs(omega_i, row3(acting, i), principal_of(inertia, i),
                             tensor_of(inertia, tensor, i))
        if diverged[i] or not plant.is_finite_state(omega_i, q_i, a, e, lag):
            diverged[i] = True
            clamped[i] = False
            compiled.restore_state(saved, omega, q, actuator, i)
            if actuator is not None:
                applied[0, i], applied[1, i], applied[2, i] = row3(actuator, i)
        else:
            acceleration[0, i], acceleration[1, i], acceleration[2, i] = a
            energy[i] = e


def _rotor_step(omega_i, q_i, speeds_i, rotors, step, model, tensor, i):
    """Return vehicle i's step with the rotors: commands clamped, advanced (plant.advance)."""
    commands_i, saturated = plant.clamp_speeds(row4(step.command, i), rotors.low[i],
                                               rotors.high[i])
    d = row3(step.disturbance, i)
    models = (speeds_i, commands_i,
              plant.rotor_time_constants(speeds_i, commands_i, rotors.up[i], rotors.down[i]),
              mixer_of(rotors.mixer, i), row4(rotors.gyroscopic, i), d)
    inertia_i, tensor_i = principal_of(model.inertia, i), tensor_of(model.inertia, tensor, i)
    stepped = plant.advance(omega_i, q_i, ((0.0, 0.0, 0.0), d),
                            (model.h, inertia_i, row3(model.limit, i)), tensor_i, None, models)
    return stepped, saturated, inertia_i, tensor_i


def _rotor_chunk(state, model, step, saved, tensor, rotors, first, last):
    """
    Take the whole plant step with the rotors of vehicles first..last in one pass.

    The three passes of the torque step (advance, normalise, outputs or hold) in one loop,
    each row read and written once: a vehicle whose quaternion is ordinary (so that the
    vectorised norm is the exact one) and, with the hold (saved given), not diverged and
    whose new values sum to a finite number (:func:`.plant.finite_sum`, branch-free)
    takes its new state and outputs; the others keep their state and outputs and are
    marked in redo for :func:`_rotor_redo`, which decides them exactly. The stores are
    unconditional (the new or the kept values), so that the loop vectorises.
    """
    omega, q, diverged = state.omega, state.q, state.diverged
    speeds, thrust, redo = rotors.speeds, rotors.thrust, rotors.redo
    applied, acceleration, energy = step.applied, step.acceleration, step.energy
    saturated, clamped = step.saturated, step.clamped
    hold = holds(saved)
    for k in range(first, last):
        i = numba.uint64(k)
        omega_i, q_i, speeds_i = row3(omega, i), quaternion_of(q, i), row4(speeds, i)
        stepped, cut, inertia_i, tensor_i = _rotor_step(
            omega_i, q_i, speeds_i, rotors, step, model, tensor, i)
        put1(saturated, i, cut)
        new_omega, clamped_i, new_q, _, new_rotors, control, torque = stepped
        qx, qy, qz, qw = new_q
        ax, ay, az, aw = abs(qx), abs(qy), abs(qz), abs(qw)
        scale, ordinary = compiled.ordinary_scale(ax, ay, az, aw)
        norm = compiled.norm4_scaled(ax, ay, az, aw, scale)
        unit = (qx / norm, qy / norm, qz / norm, qw / norm)
        a, e = plant.outputs(new_omega, torque, inertia_i, tensor_i)
        if hold:
            # '&', not 'and': no branch, so that the loop vectorises.
            good = ordinary & (not diverged[i]) & plant.finite_sum(new_omega, unit, a, e, None)
        else:
            good = ordinary
        redo[i] = not good
        w = new_rotors[0]
        kept = take4(acceleration, energy, i)
        omega[0, i] = new_omega[0] if good else omega_i[0]
        omega[1, i] = new_omega[1] if good else omega_i[1]
        omega[2, i] = new_omega[2] if good else omega_i[2]
        q[0, i] = unit[0] if good else q_i[0]
        q[1, i] = unit[1] if good else q_i[1]
        q[2, i] = unit[2] if good else q_i[2]
        q[3, i] = unit[3] if good else q_i[3]
        speeds[0, i] = w[0] if good else speeds_i[0]
        speeds[1, i] = w[1] if good else speeds_i[1]
        speeds[2, i] = w[2] if good else speeds_i[2]
        speeds[3, i] = w[3] if good else speeds_i[3]
        put3(applied, i, control)
        put3(acceleration, i, (a[0] if good else kept[0], a[1] if good else kept[1],
                               a[2] if good else kept[2]))
        put1(energy, i, e if good else kept[3])
        put1(clamped, i, clamped_i and good)
        put1(thrust, i, plant.rotor_thrust(w, row4(rotors.thrust_row, i)))


def _rotor_redo(state, model, step, saved, tensor, rotors, first, last):
    """
    Step again, one by one, the vehicles :func:`_rotor_chunk` marked, from their kept state.

    With the exact normalisation (:func:`.quaternion.normalize`); with the hold (saved
    given) a state that is not finite, or one already diverged, is held: the rotors'
    torque and thrust at the held state, as Simulator reports them.
    """
    omega, q, diverged = state.omega, state.q, state.diverged
    speeds, thrust, redo = rotors.speeds, rotors.thrust, rotors.redo
    applied, acceleration, energy, clamped = (step.applied, step.acceleration, step.energy,
                                              step.clamped)
    hold = holds(saved)
    for k in range(first, last):
        i = numba.uint64(k)
        if not redo[i]:
            continue
        omega_i, q_i, speeds_i = row3(omega, i), quaternion_of(q, i), row4(speeds, i)
        mixer_i, gyroscopic_i = mixer_of(rotors.mixer, i), row4(rotors.gyroscopic, i)
        if not (hold and diverged[i]):
            stepped, _, inertia_i, tensor_i = _rotor_step(
                omega_i, q_i, speeds_i, rotors, step, model, tensor, i)
            new_omega, clamped_i, new_q, _, new_rotors, control, torque = stepped
            unit = quaternion.normalize(new_q[0], new_q[1], new_q[2], new_q[3])
            a, e = plant.outputs(new_omega, torque, inertia_i, tensor_i)
            if not hold or plant.is_finite_state(new_omega, unit, a, e, None):
                omega[0, i], omega[1, i], omega[2, i] = new_omega
                q[0, i], q[1, i], q[2, i], q[3, i] = unit
                w = new_rotors[0]
                speeds[0, i], speeds[1, i], speeds[2, i], speeds[3, i] = w
                put3(applied, i, control)
                put3(acceleration, i, a)
                put1(energy, i, e)
                put1(clamped, i, clamped_i)
                put1(thrust, i, plant.rotor_thrust(w, row4(rotors.thrust_row, i)))
                continue
            diverged[i] = True
        put1(clamped, i, False)
        put3(applied, i, rigid_body.rotor_torque(omega_i[0], omega_i[1], omega_i[2], speeds_i,
                                                 mixer_i, gyroscopic_i))
        put1(thrust, i, plant.rotor_thrust(speeds_i, row4(rotors.thrust_row, i)))


def plant_chunk(state, model, step, saved, tensor, lag, rotors, first, last):
    """
    Take the plant step of vehicles first..last in place: every rule around the RK4, once.

    The held command saturated (or with the rotors, clamped to their speed range), the
    disturbance added, the RK4 step and the rate clamp (:func:`.plant.advance`), the
    quaternion renormalised, the outputs at the new state, and the divergence hold: with
    saved (10, N) rows, a vehicle whose new state is not finite, or that diverged before,
    keeps its last finite state (saved None: no hold, the env's rule). The records:
    :class:`PlantState`, :class:`PlantModel`, :class:`PlantStep`; the models, each a bare
    argument None when off: tensor (9, N) rows (:func:`.compiled.tensor_of`), lag a
    :class:`Lag`, rotors a :class:`Rotors` (the command is then 4 rotor speeds).
    """
    if rotors is None:
        _torque_chunk(state, model, step, saved, tensor, lag, first, last)
        compiled.normalize_chunk(state.q, first, last)
        if saved is not None:
            actuator = lag_rows(lag)[0]
            _output_or_hold_chunk(state, model, step, saved, tensor, actuator, first, last)
    else:
        _rotor_chunk(state, model, step, saved, tensor, rotors, first, last)
        _rotor_redo(state, model, step, saved, tensor, rotors, first, last)


compiled.jitable(holds, _torque_chunk, _output_or_hold_chunk, _rotor_step, _rotor_chunk,
                 _rotor_redo, plant_chunk, plant.saturate, plant.clamp_rates, plant.advance,
                 plant.outputs, plant.finite_sum, plant.is_finite_state, plant.clamp_speeds,
                 plant.rotor_time_constants, plant.rotor_thrust)


@compiled.jit
def plant_rows(state, model, step, saved, tensor, lag, rotors):
    """
    One plant step of N vehicles in place: :class:`BatchPlant`'s compiled step.

    The records and models of :func:`plant_chunk`, over every vehicle in chunks of
    :data:`.compiled.CHUNK`. With the rotors the step is one pass over the rows
    (:func:`_rotor_chunk`), and the rare vehicles it cannot finish (a quaternion far
    from unit norm, a state that is not finite) a second, one by one (:func:`_rotor_redo`).
    """
    n = state.omega.shape[1]
    for first in range(0, n, compiled.CHUNK):
        plant_chunk(state, model, step, saved, tensor, lag, rotors, first,
                    min(first + compiled.CHUNK, n))


def signatures():
    """
    Return (kernel, arguments) of each signature of :func:`plant_rows` the package uses.

    Principal axes or the full tensor, each with no actuator model, the torque lag or
    the rotors: 6 signatures (:func:`.compiled.prepare`).
    """
    from .params import defaults
    examples = []
    for products in ([0.0, 0.0, 0.0], [1e-5, 0.0, 0.0]):
        for changes in ({'actuator_time_constant': 0.0}, {'actuator_time_constant': 0.02},
                        {'actuation': 'motors'}):
            vehicle = defaults().with_changes(inertia_products=products, **changes)
            examples += BatchPlant([vehicle]).signatures()
    return examples


def compile_signatures(progress=False):
    """Compile (or load) each signature of :func:`plant_rows` the package uses."""
    return compiled.prepare(signatures(), progress=progress)


# The batch ---------------------------------------------------------------------------------

def _same(name, vehicles, value_of):
    first = value_of(vehicles[0])
    for i, p in enumerate(vehicles):
        if value_of(p) != first:
            raise ValueError(f'vehicle {i}: {name} must be the same for every vehicle of a '
                             f'batch ({value_of(p)!r} against {first!r})')
    return first


class BatchPlant:
    """N vehicles' plants as rows; :meth:`step` is N Simulator steps in one compiled call."""

    def __init__(self, vehicles):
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
        self._saved, self._acting = np.zeros((10, n)), np.zeros((3, n))
        # The rotors' state (rad/s) and thrust (N), with the rotors.
        self.rotor_speeds = np.zeros((4, n)) if self.motors else None
        self._thrust = np.zeros(n) if self.motors else None
        self._redo = np.zeros(n, dtype=np.bool_) if self.motors else None
        self._entry = None
        # The step's outputs besides the state, written in place by every step.
        self._applied = np.zeros((3, n))
        self._saturated = np.zeros(n, dtype=np.bool_)
        self._clamped = np.zeros(n, dtype=np.bool_)
        self._no_disturbance = np.zeros((3, n))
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
        motors = _same('actuation', vehicles, lambda p: p.actuation) == 'motors'
        if getattr(self, 'motors', motors) != motors:
            raise ValueError('the actuation of a batch cannot change')
        self.motors = motors

        def rows(name):
            return np.array([getattr(p, name) for p in vehicles], dtype=float).T.copy()

        self.vehicles = vehicles
        self.inertia = rows('inertia')
        self.max_torque = rows('max_torque')
        self.limit = rows('max_angular_velocity')
        self.tensor = None
        if full:
            # Each vehicle's factor was made (and checked) when its parameters were
            # validated; the rows are its fields after the diagonal.
            fields = np.array([tuple(p.inertia_model) for p in vehicles]).T
            self.tensor = np.ascontiguousarray(fields[3:])
        self.time_constant = (np.array([p.actuator_time_constant for p in vehicles])
                              if lagged else None)
        if not lagged:
            self.actuator = None
        elif self.actuator is None:
            self.actuator = np.clip(command, -self.max_torque, self.max_torque)
        self._configure_rotors(vehicles, rows)

    def _configure_rotors(self, vehicles, rows):
        """Take the rotors' rows of the vehicles (None, each, without the rotors)."""
        self.rotor_rows = None
        if not self.motors:
            return
        models = [p.rotor_model for p in vehicles]
        mixer = np.array([sum(m.mixer, ()) for m in models]).T.copy()
        self.rotor_rows = (
            rows('rotor_time_constant_up'), rows('rotor_time_constant_down'),
            rows('rotor_min_speed'), rows('rotor_max_speed'), mixer,
            np.array([m.gyroscopic for m in models]).T.copy(),
            np.array([m.thrust for m in models]).T.copy())

    def _models(self, index):
        """Return (inertia, tensor) arguments of the plant functions for vehicles index."""
        j = self.inertia[:, index]
        tensor = None
        if self.tensor is not None:
            tensor = tuple(j) + tuple(self.tensor[:, index])
        return rigid_body.principal(tuple(j)), tensor

    def reset(self, index=None):
        """Return vehicles index (all by default) to their initial state, as Simulator.reset."""
        index = np.arange(self.n) if index is None else np.atleast_1d(index)
        for i in index.tolist():
            p = self.vehicles[i]
            self.omega[:, i] = p.initial_angular_velocity
            self.orientation[:, i] = quaternion.normalize_quaternion(p.initial_orientation)
            if self.motors:
                self.rotor_speeds[:, i] = p.initial_rotor_speeds
                self._thrust[i] = plant.rotor_thrust(p.initial_rotor_speeds,
                                                     p.rotor_model.thrust)
        if self.actuator is not None:
            self.actuator[:, index] = 0.0
        self.diverged[index] = False
        omega = tuple(self.omega[:, index])
        with np.errstate(all='ignore'):
            # Simulator's formulas on arrays, one vehicle per element.
            acceleration, energy = plant.outputs(omega, (0.0, 0.0, 0.0), *self._models(index))
        self._acceleration[:, index] = np.array(acceleration)
        self._energy[index] = energy

    def signatures(self):
        """Return [(kernel, arguments)] of this batch's step, for :func:`.compiled.prepare`."""
        return [(plant_rows, self._arguments(np.zeros((4 if self.motors else 3, self.n)),
                                             None)[0])]

    def prepare(self, progress=False):
        """Compile (or load) this batch's step before its first one; say so if compiling."""
        compiled.prepare(self.signatures(), progress=progress)

    def _arguments(self, command, disturbance):
        """Return plant_rows' arguments of a step, and (applied, saturated, clamped, d)."""
        command = np.ascontiguousarray(command, dtype=float)
        if disturbance is None:
            d = self._no_disturbance
        else:
            d = np.ascontiguousarray(disturbance, dtype=float)
        width = 4 if self.motors else 3
        if command.shape != (width, self.n) or d.shape != (3, self.n):
            raise ValueError(f'command must have shape ({width}, {self.n}) and disturbance '
                             f'(3, {self.n})')
        applied, saturated, clamped = self._applied, self._saturated, self._clamped
        lag = None if self.actuator is None else Lag(self.actuator, self.time_constant)
        rotors = None
        if self.rotor_rows is not None:
            rotors = Rotors(self.rotor_speeds, *self.rotor_rows, self._thrust, self._redo)
        rows = (PlantState(self.omega, self.orientation, self.diverged),
                PlantModel(self.inertia, self.max_torque, self.limit, self.h),
                PlantStep(command, d, applied, self._acceleration, self._energy, saturated,
                          clamped, self._acting), self._saved, self.tensor, lag, rotors)
        return rows, (applied, saturated, clamped, d)

    def step(self, command, disturbance=None):
        """
        Advance every vehicle one RK4 step of step_size with its command and disturbance.

        command: (3, N) N m, each vehicle's held torque command (saturated here to
        its max_torque), or with the rotors (4, N) rad/s, rotor speed commands (clamped
        here to the speed range); disturbance: (3, N) N m or None for zero, added after
        saturation (not lagged). Diverged vehicles stay held until :meth:`reset`.

        Returns a :class:`BatchStep` of the batch's own rows, not copies: the state
        (omega, orientation, diverged, rotor speeds) and the step's outputs, each valid
        until the next step, :meth:`reset` or :meth:`configure` writes it in place, and
        disturbance_torque the disturbance given (or zeros). Copy what must outlive it.
        """
        rows, outputs = self._arguments(command, disturbance)
        # The compiled step of these models, called without the dispatcher's typing.
        models = (self.tensor is None, self.actuator is None)
        if self._entry is None or self._entry[0] != models:
            self._entry = (models, compiled.entry(plant_rows, rows))
        self._entry[1](*rows)
        applied, saturated, clamped, d = outputs
        return BatchStep(
            angular_velocity=self.omega, orientation=self.orientation, applied_torque=applied,
            disturbance_torque=d, angular_acceleration=self._acceleration,
            kinetic_energy=self._energy, saturated=saturated, clamped=clamped,
            diverged=self.diverged, rotor_speeds=self.rotor_speeds, thrust=self._thrust)
