"""
The stateful stepper that a node or a script drives, free of ROS.

It holds the angular velocity and attitude quaternion, the held torque command
and disturbance, the step count and the simulated time (an integer count of
nanoseconds). Each :meth:`Simulator.step` advances exactly one zero-order-hold
RK4 step and returns one :class:`StepResult`, from which every published topic
of that step is made. The same parameters and the same calls give the same
bits.

The step is the plant's one step (:func:`.rigid_body.step_body` and the rules of
:mod:`.plant`), interpreted, for one body; the batch kernels compile the same functions.
The plant is the ideal one of the study unless a fidelity parameter turns a model on
(see :meth:`~.params.SimParams.models`): a full inertia tensor, a first-order actuator
lag whose torque tau_a is part of the integrated state, and a gyro
(:class:`.sensors.Gyro`) whose reading is ``measured_angular_velocity``;
``angular_velocity`` is always the truth. The accelerometer and the magnetometer
(:class:`.sensors.Accelerometer`, :class:`.sensors.Magnetometer`) are sampled with the
gyro, outside the RK4 step, on every published step: ``measured_specific_force`` and
``measured_magnetic_field``.

With ``actuation: motors`` the held command is 4 rotor speeds (rad/s, :meth:`Simulator.
command_motors`), clamped to the motors' speed range; the rotor speeds are part of the
RK4 state and their torque is the mixer's (:mod:`.mixer`). Faults, each a parameter: a
motor's efficiency (in the mixer), gyro axes stuck at their reading, and an imu dropout
(:attr:`StepResult.imu_dropped` on the steps whose imu is not published).
"""

import math
from types import MappingProxyType
from typing import NamedTuple, Optional

from . import plant, sensors
from ..physics import quaternion, rigid_body

__all__ = ['Simulator', 'StepResult', 'motor_commands']

ZERO = (0.0, 0.0, 0.0)
_NO_READINGS = MappingProxyType({})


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
    # The sensors' readings by sensor name (sensors.SENSORS). The IMU's, each (value,
    # variance), taken on published steps (every publish_decimation-th): 'gyro' (rad/s,
    # (rad/s)^2; the truth while the gyro model is off), 'accelerometer' (m/s^2 and
    # (m/s^2)^2; R^T (0, 0, g) while its noise is off) and 'magnetometer' (T and T^2;
    # R^T m_world), the last two (None, variance) while not sampled (their noise off and
    # Simulator.sample_imu False). A further sensor's, under its name, while it is on.
    readings: dict = _NO_READINGS
    # Rotors (actuation motors): their speeds (rad/s, rotors 1 to 4) at the end of the
    # step and the collective thrust they give (N); () and 0.0 in torque mode.
    rotor_speeds: tuple = ()
    thrust: float = 0.0
    imu_dropped: bool = False   # an imu dropout: imu is not published for this step

    @property
    def measured_angular_velocity(self):
        """Return the gyro's latest reading in rad/s (``readings['gyro']``'s value)."""
        return self.readings['gyro'][0]

    @property
    def gyro_variance(self):
        """Return the white-noise variance N^2 / dt of that reading in (rad/s)^2."""
        return self.readings['gyro'][1]

    @property
    def measured_specific_force(self):
        """Return the accelerometer's latest reading in m/s^2 (body frame), or None."""
        return self.readings['accelerometer'][0]

    @property
    def accelerometer_variance(self):
        """Return the white-noise variance N_a^2 / dt of that reading in (m/s^2)^2."""
        return self.readings['accelerometer'][1]

    @property
    def measured_magnetic_field(self):
        """Return the magnetometer's latest reading in T (body frame), or None."""
        return self.readings['magnetometer'][0]

    @property
    def magnetometer_variance(self):
        """Return the white-noise variance N_m^2 / dt of that reading in T^2."""
        return self.readings['magnetometer'][1]


def motor_commands(speeds):
    """
    Return 4 rotor speed commands (rad/s) as floats, or raise ValueError saying why not.

    Refused: not 4 values, a value that is not a finite number, a negative speed.
    """
    try:
        values = tuple(float(v) for v in speeds)
    except (TypeError, ValueError):
        raise ValueError(f'motor commands must be 4 numbers (rad/s), got {speeds!r}') from None
    if len(values) != 4:
        raise ValueError(f'motor commands must be 4 rotor speeds (rad/s), got {len(values)}')
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f'motor commands must be finite, got {list(values)}')
    if any(v < 0.0 for v in values):
        raise ValueError(f'motor commands must be speeds >= 0 rad/s, got {list(values)}')
    return values


def _momentum(omega, inertia, tensor=None):
    if tensor is not None:
        return math.hypot(*rigid_body.angular_momentum_tensor(omega, tensor))
    return math.hypot(*rigid_body.angular_momentum(omega, inertia))


def _relative(value, reference):
    return abs(value - reference) / reference if reference > 0.0 else 0.0


# StepResult is built positionally with tuple.__new__: the class's own __new__ with
# twenty-three keywords costs several times more per step. A new field must be added where
# it is built (Simulator.step and Simulator._result), in field order; a test checks
# that every step fills every field.
_new = tuple.__new__
_NO_DRIFT = (None, None)
_UNSAMPLED = (None, 0.0)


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
        self._accelerometer = sensors.Accelerometer()
        self._magnetometer = sensors.Magnetometer()
        self._gyro_on = self._lag_on = self._motors = self._imu_noise = False
        self._sample_imu = False
        self._sensors, self._plugins = {}, ()
        self.time_ns = self.step_count = self._last_sample_ns = 0
        self._command = self.actuator_torque = self._disturbance = ZERO
        self._command_time_ns = None
        self._no_command = ZERO
        # Faults as of the parameters; reset() starts them at time zero.
        self._stuck_axes, self._dropout = params.gyro_stuck_axes, params.imu_dropout
        self.rotor_speeds = ()
        self._configure()
        self.reset()

    def _configure(self):
        """Take what every step reads of the parameters; make the gyro follow them."""
        p = self._params
        tensor = p.inertia_model
        self._tensor = tensor
        # The inertia arguments of the step as plain tuples: CPython unpacks an exact
        # tuple about three times faster than a NamedTuple.
        self._principal = rigid_body.principal(p.inertia)
        self._tensor_fields = None if tensor is None else tuple(tensor)
        self._step_ns = p.step_ns
        self._h = p.step_ns / 1e9
        self._rate_limit = p.max_angular_velocity
        # The body's record of the plant step (plant.step): step, inertia, rate clamp.
        self._body = (self._h, self._principal, self._rate_limit)
        self._timeout_ns = (round(p.command_timeout * 1e9) if p.command_timeout > 0.0
                            else None)
        self._configure_rotors(p)
        self._hold(self._command, self._command_time_ns, self._disturbance)
        lag_was_on, self._lag_on = self._lag_on, p.actuator_time_constant > 0.0
        self._time_constant = p.actuator_time_constant
        if self._lag_on and not lag_was_on:
            # Switched on at runtime: the lag starts from the torque acting now, so the
            # applied torque stays continuous (at start and reset the command is zero).
            self.actuator_torque = self._applied
        self._configure_faults(p)
        gyro = self._gyro
        gyro.noise_density = p.gyro_noise_density
        gyro.bias_random_walk = p.gyro_bias_random_walk
        # Seed and initial bias are initial conditions: they act at the next reset.
        gyro.seed, gyro.initial_bias = p.noise_seed, p.gyro_bias
        accelerometer = self._accelerometer
        accelerometer.noise_density = p.accelerometer_noise_density
        accelerometer.bias_random_walk = p.accelerometer_bias_random_walk
        accelerometer.offset, accelerometer.gravity = p.imu_offset, p.gravity
        accelerometer.seed, accelerometer.initial_bias = p.noise_seed, p.accelerometer_bias
        magnetometer = self._magnetometer
        magnetometer.noise_density, magnetometer.field = (p.magnetometer_noise_density,
                                                          p.magnetic_field)
        magnetometer.seed = p.noise_seed
        # A hard-iron bias is constant: it acts at once.
        magnetometer.initial_bias = magnetometer.bias = p.magnetometer_bias
        # With noise on they are sampled whoever reads them: their streams never depend
        # on sample_imu.
        self._imu_noise = p.accelerometer_active or p.magnetometer_active
        was_on, self._gyro_on = self._gyro_on, gyro.active
        if self._gyro_on and not was_on:
            # Switched on at runtime: the first interval starts at the last published step.
            self._last_sample_ns = self.time_ns - (
                self.step_count % p.publish_decimation) * p.step_ns
        self._decimation = p.publish_decimation
        self._find_quiet()
        self._configure_sensors(p)

    def _configure_sensors(self, p):
        """Make the sensors of their own (not the IMU's) that are on follow the parameters."""
        models = {}
        for sensor in sensors.SENSORS:
            if getattr(sensor, 'IMU', False) or not sensor.on(p):
                continue
            model = self._sensors.get(sensor.NAME)
            if model is None:
                model = sensor.model(p)       # a new one starts as after reset
            else:
                model.configure(p)
            models[sensor.NAME] = model
        self._sensors = models
        self._plugins = tuple(models.items())

    def _configure_rotors(self, p):
        """Take the rotors' arguments of the step from the parameters (actuation motors)."""
        self._motors = p.motors
        if not self._motors:
            self._no_command = ZERO
            return
        rotors = p.rotor_model
        self._mixer, self._gyroscopic, self._thrust_row = (
            rotors.mixer, rotors.gyroscopic, rotors.thrust)
        self._speed_range = (p.rotor_min_speed, p.rotor_max_speed)
        self._time_constants = (p.rotor_time_constant_up, p.rotor_time_constant_down)
        # No command, or an expired one: the motors idle at their lowest speed.
        self._no_command = (p.rotor_min_speed,) * 4
        if len(self._command) != 4:
            self._command = self._motor_commands = self._no_command

    def _configure_faults(self, p):
        """Follow a runtime change of the sensor faults: stuck gyro axes, an imu dropout."""
        if p.gyro_stuck_axes != self._stuck_axes:
            # Newly stuck axes hold the reading of now; the others read again.
            held = getattr(self, '_stuck_values', ZERO)
            now = self._measured
            self._stuck_values = tuple(
                held[k] if axis in self._stuck_axes else now[k]
                for k, axis in enumerate('xyz'))
            self._stuck_axes = p.gyro_stuck_axes
            self._stuck_mask = tuple(axis in self._stuck_axes for axis in 'xyz')
            self._find_quiet()
        if p.imu_dropout != self._dropout:
            self._dropout = p.imu_dropout
            self._dropout_until_ns = (self.time_ns + round(p.imu_dropout * 1e9)
                                      if p.imu_dropout > 0.0 else None)

    def _stick(self, measured):
        """Return the gyro reading with its stuck axes held (rad/s)."""
        mx, my, mz = self._stuck_mask
        vx, vy, vz = self._stuck_values
        return (vx if mx else measured[0], vy if my else measured[1],
                vz if mz else measured[2])

    def _hold(self, command, command_time_ns, disturbance):
        """Hold the inputs (N m or rad/s, ns) and rebuild what every step derives from them."""
        dx, dy, dz = disturbance
        if self._motors:
            low, high = self._speed_range
            self._motor_commands, saturated = plant.clamp_speeds(command, low, high)
            applied, total = ZERO, disturbance
        else:
            applied, saturated = plant.saturate(command, self._params.max_torque)
            total = (applied[0] + dx, applied[1] + dy, applied[2] + dz)
        timeout = self._timeout_ns
        self._command, self._command_time_ns = command, command_time_ns
        self._disturbance = disturbance
        self._applied, self._saturated, self._total = applied, saturated, total
        self._torques = (applied, total)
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
        if params.actuation != self._params.actuation:
            raise ValueError('actuation cannot change on a running Simulator (make a new one)')
        # Takes effect at the next step; the state is untouched. New inertia changes the
        # invariants, so a torque-free stretch restarts its reference.
        self._params = params
        self._configure()
        self._invariant_reference = None

    @property
    def sample_imu(self):
        """
        Return whether the accelerometer and magnetometer are sampled with their noise off.

        Their truth costs a few us a step, so only for whoever reads them (False at start;
        with noise on they are sampled whatever this says).
        """
        return self._sample_imu

    @sample_imu.setter
    def sample_imu(self, on):
        # attitude_sim sets it at every published step; only a change is derived again.
        on = bool(on)
        if on != self._sample_imu:
            self._sample_imu = on
            self._find_quiet()

    def _find_quiet(self):
        # Quiet: no sensor to sample and no fault on the reading after a step, which then
        # is the truth (the fast path of _sample_all).
        self._quiet = not (self._gyro_on or self._imu_noise or self._sample_imu
                           or self._stuck_axes)

    @property
    def command(self):
        """
        Return the held command: the torque (N m, unsaturated; see command_torque).

        With actuation motors: the 4 rotor speeds (rad/s) as given (see command_motors).
        """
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
        self.orientation = quaternion.normalize_quaternion(p.initial_orientation)
        self.rotor_speeds = p.initial_rotor_speeds if self._motors else ()
        self._hold(self._no_command, None, ZERO)
        # The lagged control torque tau_a (N m), a state when actuator_time_constant > 0.
        self.actuator_torque = ZERO
        self._gyro.reset()
        self._gyro_on = self._gyro.active
        self._measured = self.angular_velocity
        self._gyro_variance = 0.0
        self._accelerometer.reset()
        self._magnetometer.reset()
        for model in self._sensors.values():
            model.reset()
        # Faults start at time zero: stuck axes hold the initial reading.
        self._stuck_axes = p.gyro_stuck_axes
        self._stuck_mask = tuple(axis in self._stuck_axes for axis in 'xyz')
        self._stuck_values = self._measured
        self._find_quiet()
        self._dropout = p.imu_dropout
        self._dropout_until_ns = round(p.imu_dropout * 1e9) if p.imu_dropout > 0.0 else None
        self._last_sample_ns = 0
        self.step_count = 0
        self.time_ns = 0
        self.diverged = False
        # (energy, |J omega|) at the start of the current torque-free stretch, or None.
        self._invariant_reference = None
        # The latest drift seen in a torque-free stretch: (energy, momentum), relative.
        self.last_drift = None
        # Outputs of the last finite step, held while diverged: (acceleration, energy).
        self._held = plant.outputs(self.angular_velocity, ZERO, self._principal,
                                   self._tensor_fields)
        # No sample yet: current_result gives the truth. The readings as a step gives them:
        # (value, variance), value None while not sampled.
        self._force_reading = self._field_reading = _UNSAMPLED

    def _energy(self, omega):
        wx, wy, wz = omega
        return rigid_body.energy(wx, wy, wz, self._principal, self._tensor_fields)

    @property
    def dropout_until_ns(self):
        """Return the simulated ns up to which an imu dropout lasts, or None (no dropout)."""
        return self._dropout_until_ns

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
        if self._motors:
            raise ValueError("actuation 'motors' takes rotor speeds: use command_motors")
        self._hold(tuple(float(v) for v in torque), self.time_ns, self._disturbance)

    def command_motors(self, speeds):
        """
        Hold 4 rotor speed commands (rad/s, rotors 1 to 4) from the current simulated time.

        They are clamped to [rotor_min_speed, rotor_max_speed] (``saturated`` in the step's
        result says so). Raises ValueError, holding nothing new, unless actuation is motors
        and speeds are 4 finite numbers >= 0.
        """
        if not self._motors:
            raise ValueError("rotor speeds need actuation 'motors'")
        commands = motor_commands(speeds)
        self._hold(commands, self.time_ns, self._disturbance)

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
        time_ns, deadline = self.time_ns, self._deadline_ns
        expired = deadline is not None and time_ns >= deadline
        if expired:
            self._hold(self._no_command, None, self._disturbance)
        step = self.step_count = self.step_count + 1
        time_ns = self.time_ns = time_ns + self._step_ns
        if self.diverged:
            return self._result(self._applied_now(), expired, False, _NO_DRIFT)
        before, disturbance = self.angular_velocity, self._disturbance
        lag = rotors = None
        torque_free = self._torque_free
        if self._motors:
            # The held torques are (zero, the disturbance): the rotors give the control.
            speeds, commands = self.rotor_speeds, self._motor_commands
            up, down = self._time_constants
            rotors = (speeds, commands, plant.rotor_time_constants(speeds, commands, up, down),
                      self._mixer, self._gyroscopic, disturbance)
            torque_free = False
        elif self._lag_on:
            ux, uy, uz = self.actuator_torque
            dx, dy, dz = disturbance
            lag = (ux, uy, uz, self._time_constant, dx, dy, dz)
            # Torque-free only if tau_a was zero and stays zero over the whole step.
            torque_free = (self.actuator_torque == ZERO and self._applied == ZERO
                           and disturbance == ZERO)
        finite, omega, clamped, orientation, _, rotors, control, acceleration, energy = \
            plant.step(before, self.orientation, self._torques, self._body,
                       self._tensor_fields, lag, rotors)
        if not finite:
            # Hold the last finite state until reset: nothing non-finite leaves here.
            self.diverged = True
            return self._result(self._applied_now(), expired, False, _NO_DRIFT)
        self.angular_velocity, self.orientation = omega, orientation
        self._held = acceleration, energy
        if self._lag_on:
            self.actuator_torque = control
        speeds, thrust = (), 0.0
        if self._motors:
            speeds = self.rotor_speeds = rotors[0]
            thrust = plant.rotor_thrust(speeds, self._thrust_row)
        if torque_free and not clamped:
            energy_drift, momentum_drift = self._track_invariants(before, omega, energy)
        else:
            self._invariant_reference = energy_drift = momentum_drift = None
        if self._quiet:
            # _sample_all's quiet path, inline: only the time of the last published step.
            self._measured = omega
            if not step % self._decimation:
                self._last_sample_ns = time_ns
                if self._force_reading[0] is not None or self._field_reading[0] is not None:
                    self._unsample()
        else:
            self._sample_all(omega)
        readings = {'gyro': (self._measured, self._gyro_variance),
                    'accelerometer': self._force_reading, 'magnetometer': self._field_reading}
        if self._plugins:
            self._sample_plugins(readings)
        until = self._dropout_until_ns
        return _new(StepResult, (
            step, time_ns, omega, orientation, control, disturbance, acceleration, energy,
            self._saturated, clamped, expired, False, energy_drift, momentum_drift,
            readings, speeds, thrust, until is not None and time_ns <= until))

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
        if self._motors:
            applied = self._applied_now()
        if self._gyro_on:
            measured, variance = self._measured, self._gyro_variance
        else:
            measured, variance = self.angular_velocity, 0.0
        if self._stuck_axes:
            measured = self._stick(measured)
        acceleration, energy = self._held
        (force, force_variance), (field, field_variance) = (self._force_reading,
                                                            self._field_reading)
        if force is None:
            force = self._accelerometer.truth(self.orientation, self.angular_velocity,
                                              acceleration)
            field = self._magnetometer.truth(self.orientation)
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
            readings={**self._readings(measured, sample=False), 'gyro': (measured, variance),
                      'accelerometer': (force, force_variance),
                      'magnetometer': (field, field_variance)},
            rotor_speeds=self.rotor_speeds,
            thrust=self._thrust(),
            imu_dropped=False,
        )

    def _applied_now(self):
        # The control torque acting at the end of the step: tau_a when lagged, the
        # rotors' torque at the current state with the motors.
        if self._motors:
            wx, wy, wz = self.angular_velocity
            return rigid_body.rotor_torque(wx, wy, wz, self.rotor_speeds, self._mixer,
                                           self._gyroscopic)
        return self.actuator_torque if self._lag_on else self._applied

    def _thrust(self):
        """Return the rotors' collective thrust now (N), 0.0 in torque mode."""
        return plant.rotor_thrust(self.rotor_speeds, self._thrust_row) if self._motors else 0.0

    @property
    def accelerometer_bias(self):
        """Return the accelerometer's current bias in m/s^2."""
        return self._accelerometer.bias

    def _sample(self):
        """Sample the IMU's sensors on published steps (every publish_decimation-th)."""
        if self.step_count % self._decimation:
            return
        dt = (self.time_ns - self._last_sample_ns) / 1e9
        self._last_sample_ns = self.time_ns
        q, omega = self.orientation, self.angular_velocity
        if self._gyro_on:
            self._measured = self._gyro.measure(omega, dt)
            self._gyro_variance = self._gyro.variance(dt)
        if not (self._imu_noise or self.sample_imu):
            self._unsample()
            return
        accelerometer, magnetometer = self._accelerometer, self._magnetometer
        # The step's own angular acceleration at the new state: omega_dot of the offset term.
        self._force_reading = (accelerometer.measure(q, omega, self._held[0], dt),
                               accelerometer.variance(dt))
        self._field_reading = magnetometer.measure(q, dt), magnetometer.variance(dt)

    def _unsample(self):
        # A published step that samples neither: no value, the last sample's variance.
        if self._force_reading[0] is not None:
            self._force_reading = (None, self._force_reading[1])
        if self._field_reading[0] is not None:
            self._field_reading = (None, self._field_reading[1])

    def _sample_all(self, omega):
        """Take the sensors' samples after a step to omega; return the gyro reading (rad/s)."""
        if self._quiet:
            # _sample with every sensor off: only the time of the last published step.
            if not self.step_count % self._decimation:
                self._last_sample_ns = self.time_ns
                if self._force_reading[0] is not None or self._field_reading[0] is not None:
                    self._unsample()
            self._measured = omega
            return omega
        if not self._gyro_on:
            self._measured = omega
        self._sample()
        if self._stuck_axes:
            self._measured = self._stick(self._measured)
        return self._measured

    def _result(self, applied, expired, clamped, drift):
        acceleration, energy = self._held
        self._sample_all(self.angular_velocity)
        until = self._dropout_until_ns
        # In StepResult's field order (see _new above).
        return _new(StepResult, (
            self.step_count, self.time_ns, self.angular_velocity, self.orientation, applied,
            self._disturbance, acceleration, energy, self._saturated, clamped, expired,
            self.diverged, drift[0], drift[1], self._readings(self._measured),
            self.rotor_speeds, self._thrust(), until is not None and self.time_ns <= until))

    def _readings(self, measured, sample=True):
        """
        Return a step's readings by sensor name: the IMU's latest, then each other sensor's.

        sample False (current_result): the other sensors' latest, no sample taken.
        """
        readings = {'gyro': (measured, self._gyro_variance),
                    'accelerometer': self._force_reading, 'magnetometer': self._field_reading}
        if self._plugins:
            if sample:
                self._sample_plugins(readings)
            else:
                for name, model in self._plugins:
                    readings[name] = model.current()
        return readings

    def _sample_plugins(self, readings):
        """Sample each sensor of its own that is on into readings, under its name."""
        time_ns, q, omega = self.time_ns, self.orientation, self.angular_velocity
        for name, model in self._plugins:
            readings[name] = model.sample(time_ns, q, omega)

    def _track_invariants(self, before, after, energy_after):
        """Return the relative (energy, momentum) drift of a torque-free stretch."""
        inertia, tensor = self._params.inertia, self._tensor
        if self._invariant_reference is None:
            self._invariant_reference = (self._energy(before), _momentum(before, inertia, tensor))
        energy0, momentum0 = self._invariant_reference
        self.last_drift = (_relative(energy_after, energy0),
                           _relative(_momentum(after, inertia, tensor), momentum0))
        return self.last_drift
