"""
A fleet: N vehicles stepped as one batch, each exactly as a Simulator steps its body.

Free of ROS. :class:`Fleet` is what the fleet_sim node drives: the held
commands and disturbances of N vehicles, the command watchdog, the gyros and
the step count and simulated time, around one :class:`.batch.BatchPlant`
(the compiled kernel). Given the same commands, vehicle i's step results
are bit for bit those of a :class:`.simulator.Simulator` with vehicle i's
parameters (a test compares them), its gyro seeded with ``noise_seed + i``, its
accelerometer and magnetometer with the same seed and their own spawn keys
(:mod:`.sensors`), so vehicle i's sensors are those of a Simulator whose noise_seed
is noise_seed + i, and no two vehicles' streams meet; a vehicle that sets its own
``<name>.noise_seed`` is the Simulator of that seed.

Parameters (:func:`validate_fleet`, :class:`FleetParams`): attitude_sim's, shared by
every vehicle (:data:`SHARED`: all but the lockstep pair and tf_rate, which the
fleet does not have), the vehicle list (:data:`FLEET_PARAMETERS`), and per-vehicle
overrides ``<name>.<key>`` for the keys of :data:`OVERRIDES`. Each vehicle's set
is attitude_sim's rules applied to the shared values with its overrides, so a
rule has one wording; a broken one names the vehicle (``uav1.inertia``).

The IMU's sensors' figures (each sensor's own parameter section, :data:`.sensors.SENSORS`)
and the faults (motor_efficiency, gyro_stuck_axes, imu_dropout) are overrides too: a
vehicle's figures are rows of its bank, and its faults follow a runtime change as a
Simulator's do (stuck axes hold the reading of then; a dropout runs from then), so a
FaultSchedule applied to one vehicle flies as on its Simulator (a test compares them).
What a fleet does not keep, unlike a Simulator: the invariant drift of torque-free
stretches (diagnostics of attitude_sim only). A vehicle reset on its own restarts its
state, inputs, sensor streams and faults while fleet time goes on.

With ``actuation: motors`` each vehicle's held command is 4 rotor speeds (rad/s,
:meth:`Fleet.command_motors`), idle at rotor_min_speed until one arrives or after it
expires.
"""

from dataclasses import dataclass
import re
from typing import NamedTuple

import numpy as np

from .params import ParameterError, PARAMETERS, ParameterSpec, validate
from .sensors import SENSORS

__all__ = ['FLEET_PARAMETERS', 'Fleet', 'FleetParams', 'FleetStep', 'OVERRIDES', 'SHARED',
           'validate_fleet']

# attitude_sim's parameters that a fleet has, shared by all vehicles.
_NO_LOCKSTEP = ("the Fleet steps when told, no lockstep of its own (fleet_sim's node "
                'parameter lockstep has it)')
_NOT_SHARED = {'lockstep': _NO_LOCKSTEP, 'lockstep_handshake': _NO_LOCKSTEP,
               'tf_rate': 'fleet_sim has no /tf (each vehicle has pose)'}
# A sensor a fleet does not model says why (its FLEET_RULE): its parameters are not shared.
_NOT_SHARED.update({spec.name: sensor.FLEET_RULE for sensor in SENSORS
                    if getattr(sensor, 'FLEET_RULE', None) for spec in sensor.Params.SPECS})
SHARED = tuple(spec for spec in PARAMETERS if spec.name not in _NOT_SHARED)
_SHARED_SPECS = {spec.name: spec for spec in SHARED}

DEFAULT_VEHICLE_COUNT = 2
MAX_VEHICLES = 100_000

FLEET_PARAMETERS = (
    ParameterSpec(
        'vehicles', ['uav0'],
        'Vehicle names, each a namespace of its topics (/<name>/torque_cmd ...): letters, '
        'digits and underscores, not starting with a digit, no repeats. Give vehicles or '
        f'vehicle_count, not both; neither: {DEFAULT_VEHICLE_COUNT} vehicles. Read-only.',
        read_only=True, optional=True),
    ParameterSpec(
        'vehicle_count', DEFAULT_VEHICLE_COUNT,
        'Number of vehicles, named <vehicle_prefix>0 ... <vehicle_prefix>(N-1); an integer '
        f'from 1 to {MAX_VEHICLES}. Read-only.',
        read_only=True, bounds=(1, MAX_VEHICLES), optional=True),
    ParameterSpec(
        'vehicle_prefix', 'uav',
        'Name prefix of vehicles given by vehicle_count: a name as for vehicles. Read-only.',
        read_only=True),
)
_FLEET_SPECS = {spec.name: spec for spec in FLEET_PARAMETERS}

# Keys a vehicle may set for itself, as <name>.<key>; unset, the shared value holds.
OVERRIDES = ('inertia', 'initial_angular_velocity', 'initial_orientation', 'inertia_products',
             'actuator_time_constant', 'max_torque', 'max_angular_velocity', 'noise_seed',
             # The rotors (with actuation motors), each vehicle its own.
             'rotor_geometry', 'rotor_arm_length', 'rotor_arm_angles', 'rotor_arm_lengths',
             'rotor_spins', 'thrust_coefficient', 'drag_coefficient', 'rotor_min_speed',
             'rotor_max_speed', 'rotor_time_constant_up', 'rotor_time_constant_down',
             'rotor_inertia', 'initial_rotor_speeds',
             # The faults, each vehicle its own (a FaultSchedule per vehicle).
             'motor_efficiency', 'gyro_stuck_axes', 'imu_dropout') + tuple(
    # The IMU's sensors' figures, from each sensor's own parameter section.
    spec.name for sensor in SENSORS if getattr(sensor, 'IMU', False)
    for spec in sensor.Params.SPECS)

_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*\Z')


def override_specs(name):
    """Return the ParameterSpecs of vehicle name's overrides (optional: unset = shared)."""
    return tuple(ParameterSpec(
        f'{name}.{key}', _SHARED_SPECS[key].default,
        f'Vehicle {name} only: {_SHARED_SPECS[key].description} Unset: the shared {key}.',
        optional=True) for key in OVERRIDES)


def _check_name(parameter, value):
    if not isinstance(value, str) or not _NAME.match(value):
        raise ParameterError(parameter, value, 'must be letters, digits and underscores, '
                             'not starting with a digit')
    return value


def vehicle_names(values):
    """Return the vehicle names given by values ('vehicles', 'vehicle_count', 'vehicle_prefix')."""
    names, count = values.get('vehicles'), values.get('vehicle_count')
    prefix = _check_name('vehicle_prefix', values.get('vehicle_prefix', 'uav'))
    if names is not None and count is not None:
        raise ParameterError('vehicle_count', count, 'give vehicles or vehicle_count, not both')
    if names is None:
        count = DEFAULT_VEHICLE_COUNT if count is None else count
        if not isinstance(count, int) or isinstance(count, bool) or not (
                1 <= count <= MAX_VEHICLES):
            raise ParameterError('vehicle_count', count,
                                 f'must be an integer from 1 to {MAX_VEHICLES}')
        return tuple(f'{prefix}{i}' for i in range(count))
    if isinstance(names, str) or not hasattr(names, '__len__') or not (
            1 <= len(names) <= MAX_VEHICLES):
        raise ParameterError('vehicles', names,
                             f'must be a list of 1 to {MAX_VEHICLES} vehicle names')
    names = tuple(_check_name('vehicles', name) for name in names)
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ParameterError('vehicles', list(names), f'names repeat: {", ".join(repeated)}')
    return names


@dataclass(frozen=True)
class FleetParams:
    """A validated fleet parameter set; build it with :func:`validate_fleet`."""

    shared: object          # SimParams of the shared values
    names: tuple            # vehicle names, in batch order
    overrides: tuple        # per vehicle: {key: value} of the overrides it sets
    vehicles: tuple         # per vehicle: its SimParams (shared values with its overrides)
    vehicle_prefix: str
    by_count: bool          # the names came from vehicle_count

    def as_dict(self):
        """Return the plain values by parameter name, as :func:`validate_fleet` takes them."""
        values = {name: value for name, value in self.shared.as_dict().items()
                  if name in _SHARED_SPECS}
        values['vehicle_prefix'] = self.vehicle_prefix
        if self.by_count:
            values['vehicle_count'] = len(self.names)
        else:
            values['vehicles'] = list(self.names)
        for name, given in zip(self.names, self.overrides):
            values.update({f'{name}.{key}': list(value) if isinstance(value, tuple) else value
                           for key, value in given.items()})
        return values

    def with_changes(self, **changes):
        """Return a new validated set with some values changed (None unsets an override)."""
        merged = self.as_dict()
        merged.update(changes)
        return validate_fleet(merged)


def validate_fleet(values):
    """
    Validate a mapping of fleet parameter values and return a :class:`FleetParams`.

    Shared names take attitude_sim's defaults and rules; ``<name>.<key>`` sets
    vehicle name's key of :data:`OVERRIDES` (None: unset). An unknown name, the
    lockstep pair among them, is an error; so is any vehicle's broken rule.
    """
    names = vehicle_names(values)
    known = {f'{name}.{key}' for name in names for key in OVERRIDES}
    shared = {}
    for key, value in values.items():
        if key in _SHARED_SPECS:
            shared[key] = value
        elif key not in _FLEET_SPECS and key not in known:
            rule = _NOT_SHARED.get(key) or (
                f'unknown parameter; known: {", ".join(_SHARED_SPECS)}, '
                f'{", ".join(_FLEET_SPECS)} and <vehicle>.{{{", ".join(OVERRIDES)}}}')
            raise ParameterError(key, value, rule)
    shared_params = validate(shared)
    overrides, vehicles = [], []
    for name in names:
        given = {key: values[f'{name}.{key}'] for key in OVERRIDES
                 if values.get(f'{name}.{key}') is not None}
        try:
            vehicle = shared_params.with_changes(**given) if given else shared_params
        except ParameterError as error:
            raise ParameterError(f'{name}.{error.name}', error.value,
                                 f'{error.rule} (vehicle {name})') from None
        overrides.append({key: getattr(vehicle, key) for key in given})
        vehicles.append(vehicle)
    _same_models(names, vehicles)
    return FleetParams(shared_params, names, tuple(overrides), tuple(vehicles),
                       values.get('vehicle_prefix', 'uav'), values.get('vehicles') is None)


def _same_models(names, vehicles):
    # One arithmetic for the whole batch (see BatchPlant): a full tensor for all or none.
    full = [p.inertia_model is not None for p in vehicles]
    if any(full) and not all(full):
        name = names[full.index(not full[0])]
        raise ParameterError(f'{name}.inertia', list(vehicles[names.index(name)].inertia),
                             'with inertia_products set, every vehicle must have a full '
                             'inertia tensor (products not zero)')
    lagged = [p.actuator_time_constant > 0.0 for p in vehicles]
    if any(lagged) and not all(lagged):
        i = lagged.index(not lagged[0])
        raise ParameterError(f'{names[i]}.actuator_time_constant',
                             vehicles[i].actuator_time_constant,
                             'with an actuator lag on any vehicle, every vehicle must have one '
                             '(actuator_time_constant > 0)')


def defaults():
    """Return the validated default fleet set (two study vehicles)."""
    return validate_fleet({})


class FleetStep(NamedTuple):
    """One fleet step: the plant's :class:`.batch.BatchStep` and what the fleet adds."""

    step: int                   # fleet steps since start or the last fleet reset
    time_ns: int                # simulated time at the end of the step, ns
    plant: object               # BatchStep: rows (3, N), (4, N), (N,)
    command_expired: np.ndarray  # (N,) the command timed out at the start of this step
    measured_angular_velocity: np.ndarray  # (3, N) rad/s: the gyros' latest samples
    # The variances below are one float when every vehicle's is the same, else (N,).
    gyro_variance: float        # (rad/s)^2 of those samples (0 where the gyro is off)
    # The accelerometers' and magnetometers' latest samples (3, N), m/s^2 and T, with
    # their variances; None while not sampled (noise off and Fleet.sample_imu False).
    measured_specific_force: np.ndarray = None
    accelerometer_variance: float = 0.0
    measured_magnetic_field: np.ndarray = None
    magnetometer_variance: float = 0.0
    imu_dropped: np.ndarray = None  # (N,) an imu dropout: imu not published for this step

    def variances(self, i):
        """Return vehicle i's (gyro, accelerometer, magnetometer) variances, floats."""
        return tuple(value if isinstance(value, float) else float(value[i]) for value in (
            self.gyro_variance, self.accelerometer_variance, self.magnetometer_variance))


def _one(values):
    # One float for a value every vehicle shares (the common case), else the (N,) array.
    if np.ndim(values) == 0:
        return float(values)
    return float(values[0]) if (values == values[0]).all() else values


_NO_COMMAND = np.iinfo(np.int64).max
_NO_DROPOUT = -1
# The BatchPlant's state rows (None where a model is off), what a held vehicle keeps.
_PLANT_STATE = ('omega', 'orientation', '_acceleration', '_energy', 'diverged', 'actuator',
                'rotor_speeds', '_thrust')


def _noise_seeds(params):
    # Vehicle i's sensor seed: its own noise_seed where it sets one, else noise_seed + i.
    shared = params.shared.noise_seed
    return np.array([given.get('noise_seed', shared + i)
                     for i, given in enumerate(params.overrides)], dtype=np.int64)


class Fleet:
    """
    N vehicles' held inputs, watchdogs, IMU sensors and faults around one BatchPlant.

    ``dropout_until_ns`` (N,): the simulated ns up to which each vehicle's imu dropout
    lasts, -1 for none (a step's ``imu_dropped`` says whether its imu is silent).
    """

    def __init__(self, params):
        from .batch import BatchPlant
        from .sensors import accelerometer, gyro, magnetometer
        self._params = params
        self.n = n = len(params.names)
        self.plant = BatchPlant(params.vehicles)
        shared = params.shared
        # The IMU's sensors as banks of n, each from its module (sensors.SENSORS), with
        # each vehicle's own figures as rows.
        self.gyros = gyro.bank(n, shared)
        self.accelerometers = accelerometer.bank(n, shared)
        self.magnetometers = magnetometer.bank(n, shared)
        self._sensor_rows(params.vehicles)
        # As Simulator.sample_imu: sample the accelerometers and magnetometers while their
        # noise is off too.
        self.sample_imu = False
        self.motors = shared.motors
        # What a vehicle holds with no command: zero torque, or its motors idle.
        self._idle = (np.array([[p.rotor_min_speed] * 4 for p in params.vehicles]).T.copy()
                      if self.motors else np.zeros((3, n)))
        self.command = self._idle.copy()
        self.disturbance = np.zeros((3, n))
        # Simulated ns at which each held command arrived; _NO_COMMAND: none held.
        self.command_time_ns = np.full(n, _NO_COMMAND, dtype=np.int64)
        self._everyone = np.arange(n)
        self._timeouts(params)
        self._seeds = _noise_seeds(params)
        self._faults = params.vehicles
        self.reset()

    def _sensor_rows(self, vehicles):
        # Each vehicle's figures as a row of its bank (the initial biases act at reset).
        def rows(key):
            return np.array([getattr(p, key) for p in vehicles], dtype=float).T

        self.gyros.set_rows(rows('gyro_noise_density'), rows('gyro_bias_random_walk'),
                            rows('gyro_bias'))
        self.accelerometers.set_rows(
            rows('accelerometer_noise_density'), rows('accelerometer_bias_random_walk'),
            rows('accelerometer_bias'), rows('imu_offset'), rows('gravity'))
        m = self.magnetometers
        m.set_rows(rows('magnetometer_noise_density'), rows('magnetometer_bias'),
                   rows('magnetic_field'))
        # A hard-iron bias is constant: it acts at once.
        m.bias[:] = m.initial_bias

    def _follow_faults(self, vehicles):
        # A runtime change of a vehicle's sensor faults, as Simulator._configure_faults.
        for i, (old, new) in enumerate(zip(self._faults, vehicles)):
            if new.gyro_stuck_axes != old.gyro_stuck_axes:
                # Newly stuck axes hold the reading of now; the others read again.
                mask = np.array([axis in new.gyro_stuck_axes for axis in 'xyz'])
                self._stuck_values[:, i] = np.where(self._stuck_mask[:, i],
                                                    self._stuck_values[:, i],
                                                    self._measured[:, i])
                self._stuck_mask[:, i] = mask
            if new.imu_dropout != old.imu_dropout:
                self.dropout_until_ns[i] = (self.time_ns + round(new.imu_dropout * 1e9)
                                            if new.imu_dropout > 0.0 else _NO_DROPOUT)
        self._faults = vehicles
        self._any_stuck = bool(self._stuck_mask.any())

    def _timeouts(self, params):
        # The watchdog's timeout in integer ns (None: commands never expire), once per set.
        timeout = params.shared.command_timeout
        self._timeout_ns = round(timeout * 1e9) if timeout > 0.0 else None

    @property
    def params(self):
        """Return the :class:`FleetParams` in use."""
        return self._params

    @params.setter
    def params(self, params):
        # From the next step on; the state stays (as Simulator.params).
        if params.names != self._params.names:
            raise ValueError('the vehicles of a fleet cannot change')
        self.plant.configure(params.vehicles, self.command)
        if self.motors:
            self._idle = np.array([[p.rotor_min_speed] * 4 for p in params.vehicles]).T.copy()
        # Seeds and the initial biases are initial conditions: they act at the next reset.
        self._sensor_rows(params.vehicles)
        self._follow_faults(params.vehicles)
        self._timeouts(params)
        self._seeds = _noise_seeds(params)
        self._params = params

    def reset(self, index=None):
        """Return vehicles index (all, and time to zero, by default) to their initial state."""
        every = index is None
        index = np.arange(self.n) if every else np.atleast_1d(index)
        self.plant.reset(index)
        self.command[:, index] = self._idle[:, index]
        self.disturbance[:, index] = 0.0
        self.command_time_ns[index] = _NO_COMMAND
        seeds = self._seeds[index]
        self.gyros.reset(index, seeds)
        self.accelerometers.reset(index, seeds)
        self.magnetometers.reset(index, seeds)
        if every:
            self.time_ns = self.step_count = self._last_sample_ns = 0
            self._measured = self.plant.omega.copy()
            self._variance = np.zeros(self.n)
            self._sensed = (None, 0.0, None, 0.0)
            self._stuck_mask = np.zeros((3, self.n), dtype=bool)
            self._stuck_values = self._measured.copy()
            self.dropout_until_ns = np.full(self.n, _NO_DROPOUT, dtype=np.int64)
        else:
            self._measured[:, index] = self.plant.omega[:, index]
            if self._sensed[0] is not None:
                force, field = self._sensed[0].copy(), self._sensed[2].copy()
                force[:, index], field[:, index] = self._truths(index)
                self._sensed = (force, self._sensed[1], field, self._sensed[3])
        # Faults start at the run's time zero: stuck axes hold the initial reading.
        vehicles = self._params.vehicles
        for i in index.tolist():
            p = vehicles[i]
            self._stuck_mask[:, i] = [axis in p.gyro_stuck_axes for axis in 'xyz']
            self._stuck_values[:, i] = self._measured[:, i]
            self.dropout_until_ns[i] = (self.time_ns + round(p.imu_dropout * 1e9)
                                        if p.imu_dropout > 0.0 else _NO_DROPOUT)
        self._faults = vehicles
        self._any_stuck = bool(self._stuck_mask.any())

    def _truths(self, index):
        # The true readings of vehicles index at their current state (no sample drawn).
        plant = self.plant
        q = plant.orientation[:, index]
        return (self.accelerometers.truth(q, plant.omega[:, index],
                                          plant._acceleration[:, index], index),
                self.magnetometers.truth(q, index))

    def snapshot(self, index):
        """Return vehicles index's state (a list of indices), for :meth:`restore`."""
        plant = self.plant
        rows = [(name, getattr(plant, name)[..., index].copy()) for name in _PLANT_STATE
                if getattr(plant, name) is not None]
        return rows, self._measured[:, index].copy(), self.command_time_ns[index].copy()

    def restore(self, index, snapshot):
        """
        Put vehicles index back to their snapshot after a step: held, as if not stepped.

        Their state, gyro reading and command age are those of the snapshot (their
        sensors' noise streams went on); the other vehicles keep their step.
        """
        rows, measured, command_time = snapshot
        for name, values in rows:
            getattr(self.plant, name)[..., index] = values
        self._measured[:, index] = measured
        held = command_time != _NO_COMMAND
        self.command_time_ns[index] = np.where(held, command_time + self.plant.step_ns,
                                               command_time)

    def command_torque(self, i, torque):
        """Hold vehicle i's control torque command (3 floats, N m) from now on."""
        if self.motors:
            raise ValueError("actuation 'motors' takes rotor speeds: use command_motors")
        self.command[:, i] = torque
        self.command_time_ns[i] = self.time_ns

    def command_motors(self, i, speeds):
        """
        Hold vehicle i's 4 rotor speed commands (rad/s) from now on.

        Raises ValueError, holding nothing new, as :meth:`.simulator.Simulator.
        command_motors` does.
        """
        from .simulator import motor_commands
        if not self.motors:
            raise ValueError("rotor speeds need actuation 'motors'")
        self.command[:, i] = motor_commands(speeds)
        self.command_time_ns[i] = self.time_ns

    def apply_disturbance(self, i, torque):
        """Hold vehicle i's external torque (3 floats, N m), added after saturation."""
        self.disturbance[:, i] = torque

    def command_age_ns(self):
        """Return (N,) simulated ns since each held command arrived; -1 where none is held."""
        held = self.command_time_ns != _NO_COMMAND
        return np.where(held, self.time_ns - self.command_time_ns, -1)

    def step(self):
        """Advance every vehicle one RK4 step with its held inputs; return a FleetStep."""
        p = self._params.shared
        expired = np.zeros(self.n, dtype=bool)
        if self._timeout_ns is not None:
            # Simulator's integer test, time_ns - command_time_ns >= timeout, per vehicle.
            held = self.command_time_ns != _NO_COMMAND
            expired = held & (self.time_ns - self.command_time_ns >= self._timeout_ns)
            if expired.any():
                self.command[:, expired] = self._idle[:, expired]
                self.command_time_ns[expired] = _NO_COMMAND
        self.step_count += 1
        self.time_ns += self.plant.step_ns
        result = self.plant.step(self.command, self.disturbance)
        g = self.gyros
        published = self.step_count % p.publish_decimation == 0
        on = g.active_rows()
        omega = result.angular_velocity
        if published and on.any():
            # As Simulator: a sample on published steps, dt since the last published step;
            # a gyro that is off reads the truth.
            dt = (self.time_ns - self._last_sample_ns) / 1e9
            self._measured = g.measure(omega, dt, self._everyone)
            self._variance = np.where(on, g.variance(dt), 0.0)
        elif not on.all():
            self._measured = np.where(on, self._measured, omega)
            self._variance = np.where(on, self._variance, 0.0)
        if self._any_stuck:
            self._measured = np.where(self._stuck_mask, self._stuck_values, self._measured)
        if published:
            self._sample_imu(result, (self.time_ns - self._last_sample_ns) / 1e9)
            self._last_sample_ns = self.time_ns
        until = self.dropout_until_ns
        force, a_variance, field, m_variance = self._sensed
        return FleetStep(self.step_count, self.time_ns, result, expired, self._measured,
                         _one(self._variance), force, _one(a_variance), field, _one(m_variance),
                         (until != _NO_DROPOUT) & (self.time_ns <= until))

    def _sample_imu(self, result, dt):
        """Sample the accelerometers and magnetometers on a published step, dt s on."""
        a, m = self.accelerometers, self.magnetometers
        if not (a.active or m.active or self.sample_imu):
            self._sensed = (None, 0.0, None, 0.0)
            return
        q, everyone = result.orientation, self._everyone
        force = a.measure(q, result.angular_velocity, result.angular_acceleration, dt, everyone)
        field = m.measure(q, dt, everyone)
        self._sensed = (force, a.variance(dt), field, m.variance(dt))
