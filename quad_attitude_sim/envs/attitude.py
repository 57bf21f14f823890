"""
The attitude-tracking task as Gymnasium environments: one vehicle, and N as one batch.

Physics: the simulator's own plant step. Each step is one zero-order-hold RK4 step
of Euler's equations and the attitude quaternion with the torque saturated to
``max_torque`` and the rate clamp at ``max_angular_velocity``, the plant step of
``Simulator.step`` compiled for N vehicles (:mod:`.task`), so the states are bit for
bit the node's (a test compares them). Physics in float64; observations float32.

The fidelity models are options, each off by default and each the simulator's own:
``inertia_products`` (kg m^2, the full inertia tensor), ``actuator_time_constant`` (s,
the lag of the applied torque), ``gyro_noise_density`` (rad/s/sqrt(Hz)),
``gyro_bias_random_walk`` (rad/s^2/sqrt(Hz)) and ``gyro_bias`` (rad/s) for the gyro
whose reading is then the observed rates (the reward and the termination keep the
truth), and ``turbulence`` = {sigma: [3] N m, correlation_time: [3] s}, the turbulence
profile sampled every step as the disturbance. ``actuation: motors`` (with the rotor
options of attitude_sim: geometry, coefficients, speed range, time constants, rotor
inertia, initial speeds, motor efficiency) makes the action 4 rotor speed commands:
each in [-1, 1], mapped linearly onto [rotor_min_speed, rotor_max_speed]; the
observation then ends with those 4 values (10 in all) and the effort term sums the 4.
The plant's models run in the same kernel call; the gyro and the turbulence draw from
per-vehicle streams (:class:`~quad_attitude_sim.sim.sensors.GyroBank`,
:class:`~quad_attitude_sim.sim.profiles.TurbulenceBank`) seeded per episode with
integers drawn from the ``reset(seed=...)`` generator after the episode's other
draws, so a vehicle with a model on is bit for bit a Simulator with that model and
those seeds (tests compare them).

``observation='sensors'`` replaces the observation by what an IMU gives, shape (16,)
(17 with the rotors) float32: ``[f / g (3), m / |m_world| (3), omega_m (3), u (3 or 4),
q_ref (4)]``, the
accelerometer's specific force over gravity and the magnetometer's field over its
norm (both unit vectors in the body frame without noise; the IMU sits at the pivot),
the gyro's rates, the previous action and the setpoint quaternion, then the
observation of each sensor of its own (not the IMU's) in
:data:`~quad_attitude_sim.sim.sensors.SENSORS` that is on for the options, in the
registry's order: the module's ``OBSERVATION`` values, each within
+-``OBSERVATION_BOUND``, from ``observation(bank)`` of its ``bank(n, params)``, reset
with the episode's noise seed, sampled after every step (zeros before its first
sample; docs/sensing.md lists them). The IMU's noise options are attitude_sim's
(``accelerometer_noise_density``, ``accelerometer_bias_random_walk``,
``accelerometer_bias``, ``magnetometer_noise_density``, ``magnetometer_bias``,
``magnetic_field``, ``gravity``), each sensor's stream its own
(:mod:`~quad_attitude_sim.sim.sensors`) from the episode's noise seed, so a vehicle's
readings are bit for bit a Simulator's with that noise_seed. The reward and the
termination keep the truth.

Task (the controller issue's job: hold a commanded attitude):

* observation, float32, shape (9,): ``[e_x, e_y, e_z, omega_x, omega_y, omega_z,
  u_x, u_y, u_z]``. e = 2 sign(w) vec(q_ref^-1 (x) q) is the attitude error
  (body q relative to the setpoint q_ref, the shorter way round; |e| =
  2 sin(angle/2), about the rotation vector in rad for small errors), omega the
  body rates in rad/s, u the previous (applied) action in [-1, 1].
* action: Box [-1, 1]^3 (float32; any float is accepted and clipped), the
  torque command as a fraction of ``max_torque`` per axis, held over the step.
* reward: -(attitude_weight |e|^2 + rate_weight |omega|^2 + effort_weight |u|^2)
  per step. The step that terminates also costs termination_penalty for every
  step left until the time limit; by default that is the largest cost a step
  can have (attitude_weight 4 + rate_weight |max_angular_velocity|^2 +
  effort_weight 3), so ending an episode early never beats flying it out.
* terminated: the state diverged (not finite) or the rate clamp holds an axis
  (|omega_i| >= max_angular_velocity_i: the vehicle left its rate envelope).
* truncated: after ``duration`` simulated seconds (default 5 s, 400 steps at
  h = 0.0125 s).

Each reset draws a setpoint (a rotation by an angle in [0, setpoint_angle] about
a random axis), the initial attitude (the setpoint turned by an angle in [0,
initial_angle] about a random axis), initial rates (uniform in +-initial_rate
per axis) and the inertia (domain randomisation: uniform per axis in
``inertia_range``, if given, times a common factor uniform in ``inertia_scale``),
all from the generator seeded by ``reset(seed=...)``.

The vector env auto-resets in Gymnasium's ``AutoresetMode.NEXT_STEP`` (the
default of Gymnasium's own vector envs, stated in ``metadata["autoreset_mode"]``):
the step after a vehicle's episode ended resets that vehicle, ignores its
action and returns its first observation with reward 0 and neither flag set.
"""

import dataclasses
from dataclasses import dataclass
import math

import gymnasium
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
import numpy as np

from . import task
from .render import frame as _frame, Renderer as _Renderer
from ..physics import quaternion
from ..sim import batch
from ..sim import params as sim_params
from ..sim import profiles, sensors
from ..sim.params import ParameterError

__all__ = ['AttitudeEnv', 'AttitudeVectorEnv', 'TaskConfig']

OBSERVATION_SIZE = task.OBSERVATION_SIZE
OBSERVATIONS = ('attitude_error', 'sensors')
# observation='sensors': [f / g (3), m / |m_world| (3), gyro (3), u (3, or 4 with the
# rotors), setpoint (4)].
SENSOR_OBSERVATION_SIZE = 16
RENDER_FPS = 20


def _number(name, value, rule, check, unit):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not check(value):
        raise ParameterError(name, value, f'must be {rule} ({unit})')
    return float(value)


def _pair(name, value, check, rule):
    if (not hasattr(value, '__len__') or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       for v in value)):
        raise ParameterError(name, value, 'must be a pair [low, high]')
    low, high = float(value[0]), float(value[1])
    if not (check(low) and check(high) and low <= high):
        raise ParameterError(name, list(value), rule)
    return (low, high)


@dataclass(frozen=True)
class TaskConfig:
    """The validated options of the task (``gymnasium.make`` keyword arguments)."""

    sim: sim_params.SimParams
    duration: float = 5.0
    initial_angle: float = 1.0
    initial_rate: float = 1.0
    setpoint_angle: float = math.pi
    inertia_range: tuple = None
    inertia_scale: tuple = (1.0, 1.0)
    attitude_weight: float = 1.0
    rate_weight: float = 0.01
    effort_weight: float = 0.01
    termination_penalty: float = None
    # (sigma (3,) N m, correlation_time (3,) s) of the turbulence torque, or None.
    turbulence: tuple = None
    # What the agent observes: 'attitude_error' (the task's 9 values) or 'sensors' (the
    # IMU's readings and the setpoint, SENSOR_OBSERVATION_SIZE values).
    observation: str = 'attitude_error'

    # Options that are simulator parameters, checked by core/params' own rules: the
    # plant and its limits, and the fidelity models (each off at its default).
    SIM_OPTIONS = ('inertia', 'max_torque', 'max_angular_velocity', 'step_size',
                   'inertia_products', 'actuator_time_constant', 'gyro_noise_density',
                   'gyro_bias_random_walk', 'gyro_bias', 'gravity',
                   'accelerometer_noise_density', 'accelerometer_bias_random_walk',
                   'accelerometer_bias', 'magnetic_field', 'magnetometer_noise_density',
                   'magnetometer_bias', 'actuation',
                   *(spec.name for spec in sim_params.MIXER_PARAMETERS),
                   'rotor_time_constant_up', 'rotor_time_constant_down', 'rotor_inertia',
                   'initial_rotor_speeds', 'motor_efficiency',
                   # Each sensor of its own in the registry, observed with the sensors.
                   *(spec.name for sensor in sensors.SENSORS if not sensor.IMU
                     for spec in sensor.Params.SPECS))

    @classmethod
    def from_options(cls, **options):
        """Validate keyword options; raise ParameterError naming the first bad one."""
        sim = sim_params.defaults().with_changes(
            **{k: options.pop(k) for k in cls.SIM_OPTIONS if k in options})
        finite_positive = ('finite and > 0', lambda v: math.isfinite(v) and v > 0)
        finite_non_negative = ('finite and >= 0', lambda v: math.isfinite(v) and v >= 0)
        rules = {
            'duration': (*finite_positive, 's'),
            'initial_angle': ('in [0, pi]', lambda v: 0 <= v <= math.pi, 'rad'),
            'initial_rate': (*finite_non_negative, 'rad/s'),
            'setpoint_angle': ('in [0, pi]', lambda v: 0 <= v <= math.pi, 'rad'),
            'attitude_weight': (*finite_non_negative, '1/rad^2'),
            'rate_weight': (*finite_non_negative, 's^2/rad^2'),
            'effort_weight': (*finite_non_negative, 'per unit action^2'),
            'termination_penalty': (*finite_non_negative, 'reward units per step left'),
        }
        values = {}
        for name, (rule, check, unit) in rules.items():
            if name in options:
                values[name] = _number(name, options.pop(name), rule, check, unit)
        if 'inertia_scale' in options:
            values['inertia_scale'] = _pair(
                'inertia_scale', options.pop('inertia_scale'),
                lambda v: math.isfinite(v) and v > 0, 'must be finite, > 0 and low <= high')
        if options.get('inertia_range') is not None:
            values['inertia_range'] = _inertia_range(options.pop('inertia_range'),
                                                     sim.inertia_products)
        options.pop('inertia_range', None)
        if options.get('turbulence') is not None:
            values['turbulence'] = _turbulence(options.pop('turbulence'), sim.step_size)
        options.pop('turbulence', None)
        if 'observation' in options:
            values['observation'] = options.pop('observation')
            if values['observation'] not in OBSERVATIONS:
                raise ParameterError('observation', values['observation'], 'must be one of '
                                     + ', '.join(repr(o) for o in OBSERVATIONS))
        if options:
            name = sorted(options)[0]
            raise ParameterError(name, options[name], 'unknown option; known: ' + ', '.join(
                cls.SIM_OPTIONS + tuple(rules) + ('inertia_scale', 'inertia_range',
                                                  'turbulence', 'observation')))
        config = cls(sim=sim, **values)
        if config.termination_penalty is None:
            config = dataclasses.replace(config, termination_penalty=config.worst_step_cost)
        if round(config.duration / sim.step_size) < 1:
            raise ParameterError('duration', config.duration, 'must be at least one step_size')
        return config

    @property
    def action_size(self):
        """Return the number of action values: 3 torques, or 4 rotor speeds (motors)."""
        return 4 if self.sim.motors else 3

    @property
    def worst_step_cost(self):
        """Return the largest cost one step can have (|e| <= 2, |u_i| <= 1, clamped rates)."""
        rates = sum(v * v for v in self.sim.max_angular_velocity)
        return (4.0 * self.attitude_weight + rates * self.rate_weight
                + self.action_size * self.effort_weight)

    @property
    def max_steps(self):
        """Return the episode length in steps (duration / step_size, rounded)."""
        return round(self.duration / self.sim.step_size)


def _inertia_range(value, products=(0.0, 0.0, 0.0)):
    """Check [[low_x, low_y, low_z], [high_x, high_y, high_z]] kg m^2; every draw a rigid body."""
    if not hasattr(value, '__len__') or len(value) != 2:
        raise ParameterError('inertia_range', value, 'must be [low (3 values), high (3 values)]')
    low, high = (sim_params.validate({'inertia': v}).inertia for v in value)
    if any(lo > hi for lo, hi in zip(low, high)):
        raise ParameterError('inertia_range', [list(low), list(high)], 'needs low <= high')
    # The triangle inequalities are linear, so the box holds only rigid bodies when all
    # of its corners are rigid bodies. With products of inertia too: the tensor is
    # positive definite on the whole box when it is at the low corner (a larger diagonal
    # adds a positive semi-definite matrix), and the principal moments' triangle
    # inequality, lambda_max(J) <= trace(J) / 2 up to the slack, is a convex condition
    # (lambda_max is convex, the trace linear), so it too holds on the box when it holds
    # at the corners. A common scale factor keeps both.
    for corner in range(8):
        sim_params.validate({'inertia': [high[a] if corner >> a & 1 else low[a]
                                         for a in range(3)],
                             'inertia_products': list(products)})
    return (low, high)


def _turbulence(value, step_size):
    """Check the turbulence option {sigma: [3] N m, correlation_time: [3] s} by profiles' rules."""
    if not hasattr(value, 'get'):
        raise ParameterError('turbulence', value,
                             'must be a mapping {sigma: [3] N m, correlation_time: [3] s}')
    extra = sorted(set(value) - {'sigma', 'correlation_time', 'profile'})
    if extra:
        raise ParameterError(f'turbulence.{extra[0]}', value[extra[0]],
                             'not a value of the environment turbulence; it takes sigma '
                             'and correlation_time (sampled every step_size, seeded by '
                             'reset(seed=...))')
    if value.get('profile', 'turbulence') != 'turbulence':
        raise ParameterError('turbulence.profile', value['profile'], "must be 'turbulence'")
    profile = profiles.from_dict({'profile': 'turbulence', 'sample_time': step_size,
                                  **{k: v for k, v in value.items() if k != 'profile'}},
                                 prefix='turbulence.')
    return (profile.values['sigma'], profile.values['correlation_time'])


def _rotations(rng, count, max_angle):
    """Return (count, 4) quaternions [x, y, z, w]: random axes, angles uniform in [0, max]."""
    axis = rng.normal(size=(count, 3))
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-300)
    half = 0.5 * rng.uniform(0.0, max_angle, size=(count, 1))
    return np.concatenate([np.sin(half) * axis, np.cos(half)], axis=1)


def _plug_ins(config):
    """
    Return the sensors of their own that config observes: modules of sensors.SENSORS.

    Each plug-in that is not the IMU's and is on for config.sim, in the registry's order,
    while the observation is 'sensors' (none otherwise). A module gives ``bank(n,
    params)``, whose ``reset(index, seeds)`` seeds bodies and ``sample(time_ns, q, omega,
    index)`` takes a step's samples (time_ns (n,) int ns, q (4, n), omega (3, n) rad/s,
    index the bodies stepped), ``OBSERVATION`` (its width), ``OBSERVATION_BOUND`` (of
    each value's magnitude) and ``observation(bank)``, its (OBSERVATION, n) rows.
    """
    if config.observation != 'sensors':
        return ()
    return tuple(sensor for sensor in sensors.SENSORS
                 if not sensor.IMU and sensor.on(config.sim))


def _observation_space(config):
    limit = np.array(config.sim.max_angular_velocity)
    if config.sim.gyro_active:
        # The rates observed are the gyro's: Gaussian noise on the truth has no bound.
        limit = np.full(3, np.inf)
    if config.observation == 'sensors':
        sim = config.sim
        # Unit vectors without noise; with it, no bound.
        force = np.inf if sim.accelerometer_active else 1.0
        field = np.inf if sim.magnetometer_active else 1.0
        # Then each sensor of its own that is on, its declared width and bound.
        plug_ins = [[sensor.OBSERVATION_BOUND] * sensor.OBSERVATION
                    for sensor in _plug_ins(config)]
        high = np.concatenate([[force] * 3, [field] * 3, limit,
                               [1.0] * (config.action_size + 4), *plug_ins]).astype(np.float32)
        return spaces.Box(-high, high, dtype=np.float32)
    high = np.concatenate([[2.0] * 3, limit, [1.0] * config.action_size]).astype(np.float32)
    return spaces.Box(-high, high, dtype=np.float32)


class _Fleet:
    """The state of N vehicles as kernel rows, and one task step through the kernel."""

    def __init__(self, config, n):
        from ..physics import compiled
        self.compiled = compiled
        self.config = config
        self.n = n
        sim = config.sim
        self.omega = np.zeros((3, n))
        self.orientation = np.zeros((4, n))
        self.orientation[3] = 1.0
        self.setpoint = self.orientation.copy()
        self.inertia = np.array(np.broadcast_to(np.array(sim.inertia)[:, None], (3, n)))
        self.action = np.zeros((n, config.action_size))
        self.active = np.ones(n, dtype=np.bool_)
        self.steps = np.zeros(n, dtype=np.int64)
        self.saved = np.zeros((14, n))
        self.obs = np.zeros((n, OBSERVATION_SIZE + config.action_size - 3), dtype=np.float32)
        self.reward = np.zeros(n)
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.max_torque = np.array(sim.max_torque)
        self.limit = np.array(sim.max_angular_velocity)
        # The step in s as Simulator takes it, from its integer nanoseconds (the same float
        # as step_size whenever step_size is a whole number of ns).
        self.h = sim.step_ns / 1e9
        self.weights = np.array([config.attitude_weight, config.rate_weight,
                                 config.effort_weight])
        # The fidelity models, each None while off (the kernel then leaves it out).
        self.products = np.array(sim.inertia_products)
        self.tensor = np.zeros((9, n)) if any(sim.inertia_products) else None
        lag = sim.actuator_time_constant
        self.actuator = np.zeros((3, n)) if lag > 0.0 else None
        self.time_constant = np.full(n, lag) if lag > 0.0 else None
        self.gyro = None
        if sim.gyro_active:
            self.gyro = sensors.GyroBank(n, sim.gyro_noise_density, sim.gyro_bias_random_walk,
                                         sim.gyro_bias)
            self.measured = self.omega.copy()
        self.accelerometers = self.magnetometers = None
        if config.observation == 'sensors':
            # The IMU at the pivot: the specific force is R^T (0, 0, g).
            self.accelerometers = sensors.AccelerometerBank(
                n, sim.accelerometer_noise_density, sim.accelerometer_bias_random_walk,
                sim.accelerometer_bias, gravity=sim.gravity)
            self.magnetometers = sensors.MagnetometerBank(
                n, sim.magnetometer_noise_density, sim.magnetometer_bias, sim.magnetic_field)
            self.readings = np.zeros((6, n))
            self.field_norm = math.sqrt(sum(v * v for v in sim.magnetic_field)) or 1.0
        # The sensors of their own (sensors.SENSORS) that are on, observed after the IMU's
        # and the setpoint: ((module, its bank), ...), in the registry's order.
        self.plug_ins = tuple((sensor, sensor.bank(n, sim)) for sensor in _plug_ins(config))
        if config.observation == 'sensors':
            self.sensor_obs = np.zeros(
                (n, SENSOR_OBSERVATION_SIZE + config.action_size - 3
                 + sum(sensor.OBSERVATION for sensor, _ in self.plug_ins)), dtype=np.float32)
        # Noise seeds are drawn when some sensor is noisy.
        self.noisy = self.gyro is not None or (self.accelerometers is not None and (
            sim.accelerometer_active or sim.magnetometer_active)) or bool(self.plug_ins)
        self.turbulence = None
        if config.turbulence is not None:
            self.turbulence = profiles.TurbulenceBank(n, *config.turbulence, sim.step_size)
        self.noise_seed = np.zeros(n, dtype=np.uint64)
        self.turbulence_seed = np.zeros(n, dtype=np.uint64)
        # The disturbance rows: the turbulence's torque, or zero.
        self.disturbance = (np.zeros((3, n)) if self.turbulence is None
                            else self.turbulence.torque)
        # The rotors (actuation motors): speeds (4, N) rad/s and the step's rotor rows.
        self.speeds, self.rotors, self.speed_range = None, None, (0.0, 0.0)
        if sim.motors:
            model = sim.rotor_model

            def full(value):
                return np.full(n, float(value))
            self.speeds = np.zeros((4, n))
            self.speed_range = (float(sim.rotor_min_speed), float(sim.rotor_max_speed))
            self.rotors = batch.Rotors(
                self.speeds, full(sim.rotor_time_constant_up),
                full(sim.rotor_time_constant_down), full(sim.rotor_min_speed),
                full(sim.rotor_max_speed),
                np.array(np.broadcast_to(np.array(sum(model.mixer, ()))[:, None], (12, n))),
                np.array(np.broadcast_to(np.array(model.gyroscopic)[:, None], (4, n))),
                np.zeros((4, n)), None, np.zeros(n, dtype=np.bool_))
        # The plant step's rows: the command (its outputs are not kept: the task holds no
        # diverged vehicle, its observation does) and the shared bounds as rows.
        self.command = np.zeros((4 if sim.motors else 3, n))
        self.outputs = (None,) * 6
        self.diverged = np.zeros(n, dtype=np.bool_)
        self.bounds = (np.array(np.broadcast_to(self.max_torque[:, None], (3, n))),
                       np.array(np.broadcast_to(self.limit[:, None], (3, n))))
        # The kernel's records, built once: they hold these same arrays for the vehicles'
        # life (everything that changes is written into them in place).
        self._arguments = self._step_arguments()
        self._entry = None
        # Compiled (or loaded) now, before the first step, with progress on stderr.
        compiled.prepare(self.signatures(), progress=True, processes=compiled.cores())

    def signatures(self):
        """Return [(kernel, arguments)] of the kernels these vehicles call (compiled.prepare)."""
        return [(task.step_rows, self._arguments),
                (task.observe_rows, (self.omega, self.orientation, self.setpoint, self.obs)),
                (self.compiled.normalize_rows, (self.orientation,))]

    def draw(self, rng, index):
        """Draw new episodes for the vehicles at index (an integer array) from rng."""
        c = self.config
        count = len(index)
        setpoint = _rotations(rng, count, c.setpoint_angle)
        start = quaternion.multiply_arrays(setpoint, _rotations(rng, count, c.initial_angle))
        omega = rng.uniform(-c.initial_rate, c.initial_rate, size=(count, 3))
        if c.inertia_range is None:
            inertia = np.broadcast_to(np.array(c.sim.inertia), (count, 3))
        else:
            inertia = rng.uniform(c.inertia_range[0], c.inertia_range[1], size=(count, 3))
        scale = rng.uniform(*c.inertia_scale, size=(count, 1))
        inertia = inertia * scale
        # The models' seeds come after every other draw, so that turning a model on
        # leaves the episodes' states as they were.
        self.place(index, omega, start, setpoint, inertia, self.products * scale,
                   *self.draw_seeds(rng, count))

    def draw_seeds(self, rng, count):
        """Return (noise seeds, turbulence seeds) for count episodes: None for a model off."""
        noise = rng.integers(0, 2**63, size=count) if self.noisy else None
        gusts = rng.integers(0, 2**63, size=count) if self.turbulence is not None else None
        return noise, gusts

    def place(self, index, omega, orientation, setpoint, inertia, products=None,
              noise_seed=None, turbulence_seed=None):
        """
        Set vehicles' state: (k, 3) rad/s, (k, 4) quaternions (normalised here), kg m^2.

        products (k, 3) kg m^2 (with inertia_products on; default the option's) and the
        models' seeds (k,) as Simulator's noise_seed and the turbulence profile's seed.
        """
        inertia = np.asarray(inertia, dtype=float)
        if self.tensor is not None:
            # Factorised first: a tensor that is not positive definite changes nothing.
            off = self.products if products is None else products
            try:
                tensor = self.compiled.tensor_rows(inertia.T,
                                                   np.broadcast_to(off, inertia.shape).T)
            except ValueError as error:
                raise ParameterError('inertia', inertia.tolist(), str(error)) from None
            self.tensor[:, index] = tensor
        q = np.array(np.asarray(orientation, dtype=float).T, order='C')
        r = np.array(np.asarray(setpoint, dtype=float).T, order='C')
        self.compiled.normalize_rows(q)
        self.compiled.normalize_rows(r)
        self.omega[:, index] = np.asarray(omega, dtype=float).T
        self.orientation[:, index] = q
        self.setpoint[:, index] = r
        self.inertia[:, index] = inertia.T
        self.steps[index] = 0
        if self.actuator is not None:
            self.actuator[:, index] = 0.0
        if self.speeds is not None:
            self.speeds[:, index] = np.array(self.config.sim.initial_rotor_speeds)[:, None]
        if self.gyro is not None:
            self.gyro.reset(index, noise_seed)
            self.measured[:, index] = self.omega[:, index]
        if self.noisy:
            self.noise_seed[index] = noise_seed
        if self.accelerometers is not None:
            seeds = np.zeros(len(index), dtype=np.uint64) if noise_seed is None else noise_seed
            self.accelerometers.reset(index, seeds)
            self.magnetometers.reset(index, seeds)
            # Before the first sample they read their truth (as Simulator.current_result).
            q = self.orientation[:, index]
            self.readings[:3, index] = self.accelerometers.truth(q, None, None)
            self.readings[3:, index] = self.magnetometers.truth(q)
        for _, bank in self.plug_ins:
            bank.reset(index, seeds)
        if self.turbulence is not None:
            self.turbulence.reset(index, turbulence_seed)
            self.turbulence_seed[index] = turbulence_seed

    def observe(self):
        task.observe_rows(self.omega, self.orientation, self.setpoint, self.obs)
        return self.observation

    @property
    def observation(self):
        """Return the agent's observation rows: the task's, or the sensors' (observation)."""
        if self.accelerometers is None:
            return self.obs
        rates = self.measured if self.gyro is not None else self.omega
        o = self.sensor_obs
        o[:, 0:3] = (self.readings[:3] / self.config.sim.gravity).T
        o[:, 3:6] = (self.readings[3:] / self.field_norm).T
        o[:, 6:9] = rates.T
        a = self.config.action_size
        o[:, 9:9 + a] = self.obs[:, 6:6 + a]
        o[:, 9 + a:13 + a] = self.setpoint.T
        start = 13 + a
        for sensor, bank in self.plug_ins:
            o[:, start:start + sensor.OBSERVATION] = sensor.observation(bank).T
            start += sensor.OBSERVATION
        # Nothing non-finite leaves: a diverged vehicle observes zeros.
        o[~np.isfinite(o).all(axis=1)] = 0.0
        return o

    def step(self, actions):
        np.copyto(self.action, actions)
        arguments = self._arguments
        if self._entry is None:
            # The compiled step of these models, called without the dispatcher's typing.
            self._entry = self.compiled.entry(task.step_rows, arguments)
        self._entry(*arguments)
        if (self.turbulence is not None or self.gyro is not None
                or self.accelerometers is not None):
            self._sense(np.flatnonzero(self.active))

    def _step_arguments(self):
        """Return task.step_rows' arguments of a step of these vehicles (its records)."""
        c = self.config
        lag = None if self.actuator is None else batch.Lag(self.actuator, self.time_constant)
        return (batch.PlantState(self.omega, self.orientation, self.diverged),
                batch.PlantModel(self.inertia, *self.bounds, self.h),
                batch.PlantStep(self.command, self.disturbance, *self.outputs),
                task.Task(self.setpoint, self.action, self.active, self.max_torque, self.limit,
                          self.weights, float(c.termination_penalty), int(c.max_steps),
                          *self.speed_range),
                task.Episode(self.steps, self.obs, self.reward, self.terminated,
                             self.truncated, self.saved),
                self.tensor, lag, self.rotors)

    def _sense(self, index):
        """After a step: the next turbulence sample; the gyro's reading as the observed rates."""
        if self.turbulence is not None:
            self.turbulence.advance(index)
        if self.accelerometers is not None:
            rows = index if index.size < self.n else slice(None)
            q = self.orientation[:, rows]
            self.readings[:3, rows] = self.accelerometers.measure(q, None, None, self.h, index)
            self.readings[3:, rows] = self.magnetometers.measure(q, self.h, index)
        for _, bank in self.plug_ins:
            bank.sample(self.steps * self.config.sim.step_ns, self.orientation, self.omega,
                        index)
        if self.gyro is None:
            return
        rows = index if index.size < self.n else slice(None)
        measured = self.gyro.measure(self.omega[:, rows], self.h, index)
        self.measured[:, rows] = measured
        # The kernel zeroed the observation of a diverged vehicle; the others observe the
        # gyro's rates (the reward and the termination stay on the truth).
        seen = np.isfinite(measured).all(axis=0) & np.isfinite(self.orientation[:, rows]).all(
            axis=0)
        if seen.all():
            self.obs[rows, 3:6] = measured.T
        else:
            self.obs[index[seen], 3:6] = measured[:, seen].T


_SEED_KEYS = ('noise_seed', 'turbulence_seed')


def _explicit_state(options, fleet_count):
    """Return (omega, orientation, setpoint, inertia) from reset options, or None."""
    keys = ('angular_velocity', 'orientation', 'setpoint', 'inertia')
    if not options or not any(k in options for k in keys + _SEED_KEYS):
        return None
    unknown = sorted(set(options) - set(keys + _SEED_KEYS))
    if unknown:
        raise ParameterError(unknown[0], options[unknown[0]],
                             'unknown reset option; known: ' + ', '.join(keys + _SEED_KEYS))
    defaults = {'angular_velocity': (0.0, 0.0, 0.0), 'orientation': (0.0, 0.0, 0.0, 1.0),
                'setpoint': (0.0, 0.0, 0.0, 1.0), 'inertia': None}
    state = []
    for key in keys:
        value = options.get(key, defaults[key])
        if key == 'inertia' and value is None:
            state.append(None)
            continue
        size = 4 if key in ('orientation', 'setpoint') else 3
        array = np.asarray(value, dtype=float)
        if array.shape[-1:] != (size,) or not np.all(np.isfinite(array)):
            raise ParameterError(key, value, f'must be {size} finite values per vehicle')
        state.append(np.broadcast_to(array, (fleet_count, size)))
    return state


def _explicit_seeds(fleet, options, rng, count):
    """Return the models' seeds of an explicit reset: given in options, else drawn from rng."""
    drawn = fleet.draw_seeds(rng, count)
    seeds = []
    for key, default in zip(_SEED_KEYS, drawn):
        if default is None or key not in options:
            seeds.append(default)
            continue
        value = np.asarray(options[key])
        if (value.dtype.kind not in 'iu' or value.ndim > 1 or np.any(value < 0)
                or value.size not in (1, count)):
            raise ParameterError(key, options[key],
                                 f'must be an integer >= 0, or {count} of them (one per vehicle)')
        seeds.append(np.broadcast_to(value.reshape(-1), (count,)).astype(np.uint64))
    return seeds


class AttitudeEnv(gymnasium.Env):
    """One vehicle holding a commanded attitude (see the module documentation)."""

    metadata = {'render_modes': ['rgb_array'], 'render_fps': RENDER_FPS}

    def __init__(self, render_mode=None, **options):
        if render_mode not in (None, 'rgb_array'):
            raise ParameterError('render_mode', render_mode, "must be None or 'rgb_array'")
        self.config = TaskConfig.from_options(**options)
        self.render_mode = render_mode
        self.observation_space = _observation_space(self.config)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.config.action_size,),
                                       dtype=np.float32)
        self._fleet = _Fleet(self.config, 1)
        self._renderer = None

    def reset(self, *, seed=None, options=None):
        """Start an episode: drawn from np_random, or the state given in options."""
        super().reset(seed=seed)
        explicit = _explicit_state(options, 1)
        index = np.arange(1)
        if explicit is None:
            self._fleet.draw(self.np_random, index)
        else:
            omega, q, r, inertia = explicit
            if inertia is None:
                inertia = np.array([self.config.sim.inertia])
            self._fleet.place(index, omega, q, r, inertia, None,
                              *_explicit_seeds(self._fleet, options, self.np_random, 1))
        return self._fleet.observe()[0].copy(), {}

    def step(self, action):
        """Apply action (3 or 4 values in [-1, 1]) for one step; return the 5-tuple."""
        fleet = self._fleet
        fleet.step(np.reshape(action, (1, self.config.action_size)))
        return (fleet.observation[0].copy(), float(fleet.reward[0]), bool(fleet.terminated[0]),
                bool(fleet.truncated[0]), {})

    @property
    def state(self):
        """
        Return the float64 physics state: omega (rad/s), orientation, setpoint, inertia.

        With the models on also: ``actuator_torque`` tau_a (N m, the lag's state),
        ``rotor_speeds`` (rad/s, the rotors' state with actuation motors),
        ``measured_angular_velocity`` (rad/s, the gyro's last reading), ``gyro_bias``
        (rad/s) and ``noise_seed``, ``disturbance`` (N m, the turbulence torque of the
        next step) and ``turbulence_seed``.
        """
        f = self._fleet
        rows = [('angular_velocity', f.omega), ('orientation', f.orientation),
                ('setpoint', f.setpoint), ('inertia', f.inertia)]
        if f.actuator is not None:
            rows.append(('actuator_torque', f.actuator))
        if f.speeds is not None:
            rows.append(('rotor_speeds', f.speeds))
        if f.gyro is not None:
            rows += [('measured_angular_velocity', f.measured), ('gyro_bias', f.gyro.bias)]
        if f.turbulence is not None:
            rows.append(('disturbance', f.turbulence.torque))
        state = {name: tuple(map(float, values[:, 0])) for name, values in rows}
        if f.noisy:
            state['noise_seed'] = int(f.noise_seed[0])
        if f.turbulence is not None:
            state['turbulence_seed'] = int(f.turbulence_seed[0])
        return state

    def render(self):
        """Return an RGB image (H, W, 3) uint8 of the body and setpoint axes, or None."""
        if self.render_mode != 'rgb_array':
            return None
        if self._renderer is None:
            self._renderer = _Renderer()
        return _frame(self._renderer, self._fleet, 0, self.config.sim.step_size)


class AttitudeVectorEnv(VectorEnv):
    """
    N vehicles of the task stepped as one batch in the compiled kernel.

    Auto-reset: ``AutoresetMode.NEXT_STEP``. ``render()`` returns a tuple of
    frames of the first ``render_envs`` vehicles (default 1).
    """

    metadata = {'autoreset_mode': AutoresetMode.NEXT_STEP, 'render_modes': ['rgb_array'],
                'render_fps': RENDER_FPS}

    def __init__(self, num_envs=1, render_mode=None, render_envs=1, **options):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ParameterError('num_envs', num_envs, 'must be an integer >= 1')
        if render_mode not in (None, 'rgb_array'):
            raise ParameterError('render_mode', render_mode, "must be None or 'rgb_array'")
        self.config = TaskConfig.from_options(**options)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.render_envs = min(int(render_envs), num_envs)
        self.single_observation_space = _observation_space(self.config)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(self.config.action_size,),
                                              dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._fleet = _Fleet(self.config, num_envs)
        self._everyone = np.arange(num_envs)
        self._autoreset = np.zeros(num_envs, dtype=np.bool_)
        self._renderers = None

    def reset(self, *, seed=None, options=None):
        """Start every vehicle's episode; seed seeds the generator of all draws."""
        if seed is not None:
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(seed)
        explicit = _explicit_state(options, self.num_envs)
        if explicit is None:
            self._fleet.draw(self.np_random, self._everyone)
        else:
            omega, q, r, inertia = explicit
            if inertia is None:
                inertia = np.broadcast_to(np.array(self.config.sim.inertia), (self.num_envs, 3))
            self._fleet.place(self._everyone, omega, q, r, inertia, None,
                              *_explicit_seeds(self._fleet, options, self.np_random,
                                               self.num_envs))
        self._autoreset[:] = False
        return self._fleet.observe().copy(), {}

    def step(self, actions):
        """Step every vehicle; those whose episode ended last step are reset instead."""
        fleet = self._fleet
        ended = self._autoreset
        if ended.any():
            fleet.draw(self.np_random, np.flatnonzero(ended))
        np.logical_not(ended, out=fleet.active)
        fleet.step(actions)
        np.logical_or(fleet.terminated, fleet.truncated, out=self._autoreset)
        return (fleet.observation.copy(), fleet.reward.copy(), fleet.terminated.copy(),
                fleet.truncated.copy(), {})

    def render(self):
        """Return a tuple of RGB frames of the first render_envs vehicles, or None."""
        if self.render_mode != 'rgb_array':
            return None
        if self._renderers is None:
            self._renderers = [_Renderer() for _ in range(self.render_envs)]
        return tuple(_frame(r, self._fleet, i, self.config.sim.step_size)
                     for i, r in enumerate(self._renderers))
