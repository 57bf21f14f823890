"""
A campaign's configuration: what is sampled, how many runs, how long, which seed, pass/fail.

:func:`load` reads a YAML file and :func:`parse` a mapping; either returns a validated
:class:`Config` or raises :class:`~..sim.params.ParameterError` naming the dotted key
(``inertia.ratio``, ``disturbance.duration``, ...), before any run starts. The format,
every key and its unit are in ``docs/campaigns.md``; in short::

    campaign:   {runs, duration (s), seed, block}
    vehicle:    attitude_sim parameters held fixed (max_torque, max_angular_velocity,
                step_size, publish_decimation, command_timeout), actuation and preset
    controller: attitude_controller parameters held fixed (not the sampled gains), and
                the controller flown: {kind, target, parameters: {name: value}, observation}
    inertia:    {scale, jx, jy, ratio, products}   J = scale (jx, jy, ratio (jx + jy))
    actuator_time_constant, gyro: {noise_density, bias_random_walk, bias},
    initial_angular_velocity, disturbance: {profile, ...}, setpoint: {time, roll, pitch,
    yaw}, gains: {attitude_gain, rate_gain, rate_integral_gain, rate_derivative_gain},
    rotors: {thrust_coefficient, ...} (vehicle.actuation motors), faults: {motor_efficiency,
    motor, time, gyro_stuck_axes, gyro_stuck_time, imu_dropout, imu_dropout_time},
    metrics: {settling_band, transient}, pass: {...},
    estimator: the attitude estimator, its sensors and the field (:mod:`.estimation`)

A sampled value is a number (fixed) or a distribution: ``{uniform: [lo, hi]}``,
``{loguniform: [lo, hi]}`` (lo > 0) or ``{choice: [v, ...]}``, each optionally with
``zero: p``, the probability of exactly 0.0 (a model off). A 3-vector is a list of 3
such values, one draw per axis. Every distribution is bounded, so its support is known
and checked against the rules of :mod:`..sim.params` here: in particular the inertia's
parametrisation can only draw rigid bodies, or the configuration is refused.
"""

from dataclasses import dataclass
import math

from . import kinds as controllers, motors
from .draws import (_check_support, _described, _integer, _mapping, _non_negative, _number,
                    _positive, _vector, distribution)
from .draws import AXES, Distribution, KINDS  # noqa: F401  (the configuration's names)
from ..control import params as control_params
from ..sim import params
from ..sim.params import ParameterError

__all__ = ['Config', 'Distribution', 'load', 'parse']

PRODUCT_AXES = ('xy', 'xz', 'yz')
DISTURBANCE_KEYS = {
    'zero': (),
    'constant': ('torque',),
    'step': ('torque', 'time'),
    'gust': ('torque', 'start', 'duration'),
    'turbulence': ('sigma', 'correlation_time', 'sample_time'),
}
# The attitude_sim parameters a campaign may hold fixed (the others are sampled, or are
# the node's own: frames, clocks, pacing).
VEHICLE_KEYS = ('max_torque', 'max_angular_velocity', 'step_size', 'publish_decimation',
                'command_timeout')
GAIN_KEYS = ('attitude_gain', 'rate_gain', 'rate_integral_gain', 'rate_derivative_gain')
METRIC_DEFAULTS = {'settling_band': 0.02, 'transient': 1.0}
# Thresholds of the pass: a run fails when a figure is above its threshold or not
# reached (NaN); diverged always fails; clamped: false fails a run whose rate clamp acted.
PASS_KEYS = ('rise_time', 'overshoot', 'settling_time', 'peak_error', 'final_error',
             'saturation_time', 'clamped')
SECTIONS = ('campaign', 'vehicle', 'controller', 'inertia', 'actuator_time_constant', 'gyro',
            'initial_angular_velocity', 'disturbance', 'setpoint', 'gains', 'rotors', 'faults',
            'metrics', 'pass', 'estimator')
# The vehicle keys of the rotors (docs/campaigns.md, Rotors and faults).
MOTOR_KEYS = ('actuation', 'preset')
# Within the configuration's triangle inequality test, as sim.params allows.
_SLACK = 1e-12


@dataclass(frozen=True)
class Config:
    """A validated campaign; ``sampled`` maps each column name to its Distribution."""

    runs: int
    duration: float          # s
    seed: int
    block: int               # runs per block: the unit of work, of sampling and of resume
    vehicle: object          # SimParams with the fixed values (nominal inertia)
    controller: object       # ControllerParams with the fixed values
    sampled: dict            # column name -> Distribution, in sampling order
    disturbance: str         # the disturbance profile kind
    sample_time: float       # turbulence: its sample time (s)
    motor_efficiency: float  # 1.0: no fault (the neutral value)
    fault_time: float        # s
    settling_band: float     # fraction of the step angle
    transient: float         # s
    thresholds: dict         # pass key -> threshold (clamped: bool)
    source: dict             # the mapping it was parsed from
    kind: str = 'reference'  # the controller: reference, python, compiled, policy
    target: str = None       # 'module:Class', 'module:function' or an ONNX file
    output: str = 'torque'   # what the controller commands: torque (N m) or motors
    # With vehicle.actuation motors (the rotors and faults sections sampled): True.
    motors: bool = False
    estimator: object = None  # EstimatorParams (its fixed values): the controller flies on
    # the estimate; None: on the true attitude
    fleet: int = 8           # node kinds: vehicles per fleet_sim
    lockstep_timeout: float = 10.0   # node kinds: wall-clock s for a node's answer
    startup_timeout: float = 60.0    # node kinds: wall-clock s for the fleet's nodes to start

    @property
    def steps(self):
        """Return the RK4 steps of one run: ceil(duration / step_size)."""
        return math.ceil(self.duration / self.vehicle.step_size - 1e-9)

    @property
    def blocks(self):
        """Return the number of blocks."""
        return -(-self.runs // self.block)


def _inertia(section, sampled, nominal=None):
    """Sample columns of the rigid parametrisation; refuse one that can draw a non-rigid body."""
    section = _mapping('inertia', section or {}, ('scale', 'jx', 'jy', 'ratio', 'products'))
    nominal = params.defaults().inertia if nominal is None else nominal
    if 'ratio' not in section and nominal[2] != nominal[0] + nominal[1]:
        section = dict(section, ratio=nominal[2] / (nominal[0] + nominal[1]))
    dists = {
        'inertia_scale': distribution('inertia.scale', section.get('scale', 1.0)),
        'inertia_jx': distribution('inertia.jx', section.get('jx', nominal[0])),
        'inertia_jy': distribution('inertia.jy', section.get('jy', nominal[1])),
        'inertia_ratio': distribution('inertia.ratio', section.get('ratio', 1.0)),
    }
    for name, key in (('inertia_scale', 'inertia.scale'), ('inertia_jx', 'inertia.jx'),
                      ('inertia_jy', 'inertia.jy')):
        _check_support(key, dists[name], '(0, inf)', _positive)
    _check_support('inertia.ratio', dists['inertia_ratio'],
                   '(0, 1]: J_z = ratio (J_x + J_y) <= J_x + J_y', lambda v: 0.0 < v <= 1.0)
    products = _vector('inertia.products', section.get('products', [0.0, 0.0, 0.0]),
                       PRODUCT_AXES)
    # The triangle slack of the diagonal, smallest over the box of (jx, jy, ratio): each
    # slack is bilinear in them, so its least value is at a corner.
    corners = [(jx, jy, u) for jx in (dists['inertia_jx'].low, dists['inertia_jx'].high)
               for jy in (dists['inertia_jy'].low, dists['inertia_jy'].high)
               for u in (dists['inertia_ratio'].low, dists['inertia_ratio'].high)]
    slack = min(min((1.0 - u) * (jx + jy), jx - jy + u * (jx + jy), jy - jx + u * (jx + jy))
                for jx, jy, u in corners)
    if slack < -_SLACK * 2.0 * max(c[0] + c[1] for c in corners):
        raise ParameterError(
            'inertia.ratio', _described(dists['inertia_ratio']),
            'can draw a body that is not rigid: J_z = ratio (J_x + J_y) < |J_x - J_y| for '
            'some J_x, J_y of the ranges (ratio must be >= |J_x - J_y| / (J_x + J_y) at '
            'every corner of the jx, jy ranges)')
    # Weyl: each principal moment is within ||E||_2 <= ||E||_F of the sorted diagonal, so
    # the principal moments' slack is at least slack - 3 ||E||_F; positive definiteness
    # follows (the smallest moment exceeds the slack).
    largest = math.sqrt(2.0 * sum(max(abs(d.low), abs(d.high)) ** 2 for d in products.values()))
    if 3.0 * largest > max(slack, 0.0):
        raise ParameterError(
            'inertia.products', [_described(d) for d in products.values()],
            f'can draw a tensor whose principal moments break the triangle inequality (or '
            f'that is not positive definite): 3 ||E||_F <= 3 sqrt(2 sum max|product|^2) = '
            f'{3.0 * largest!r} '
            f'must be <= the least triangle slack of the diagonal, {max(slack, 0.0)!r} '
            'kg m^2 before scale (keep ratio below 1 to allow products)')
    sampled.update(dists)
    for name, dist in products.items():
        sampled['inertia_p' + name.rsplit('.', 1)[1]] = dist


def _gyro(section, sampled):
    section = _mapping('gyro', section or {}, ('noise_density', 'bias_random_walk', 'bias'))
    for key, unit in (('noise_density', 'rad/s/sqrt(Hz)'),
                      ('bias_random_walk', 'rad/s^2/sqrt(Hz)')):
        dist = distribution(f'gyro.{key}', section.get(key, 0.0))
        _check_support(f'gyro.{key}', dist, f'[0, inf) {unit}', _non_negative)
        sampled[f'gyro_{key}'] = dist
    for name, dist in _vector('gyro.bias', section.get('bias', [0.0, 0.0, 0.0])).items():
        sampled['gyro_bias.' + name.rsplit('.', 1)[1]] = dist


def _disturbance(section, sampled):
    section = section or {'profile': 'zero'}
    if not isinstance(section, dict) or section.get('profile') not in DISTURBANCE_KEYS:
        raise ParameterError('disturbance.profile', section.get('profile') if isinstance(
            section, dict) else section, f'must be one of {", ".join(DISTURBANCE_KEYS)}')
    kind = section['profile']
    keys = DISTURBANCE_KEYS[kind]
    _mapping('disturbance', section, ('profile',) + keys)
    sample_time = None
    for key in keys:
        if key in ('torque', 'sigma', 'correlation_time'):
            default = {'torque': [0.0, 0.1, 0.0], 'sigma': [0.01] * 3,
                       'correlation_time': [0.2] * 3}[key]
            dists = _vector(f'disturbance.{key}', section.get(key, default))
            for name, dist in dists.items():
                if key == 'sigma':
                    _check_support(name, dist, '[0, inf) N m', _non_negative)
                if key == 'correlation_time':
                    _check_support(name, dist, '(0, inf) s', _positive)
                sampled[name] = dist
        elif key == 'sample_time':
            sample_time = section.get(key)
        else:
            default = {'time': 0.0, 'start': 0.5, 'duration': 0.1}[key]
            dist = distribution(f'disturbance.{key}', section.get(key, default))
            if key == 'duration':
                _check_support('disturbance.duration', dist, '(0, inf) s', _positive)
            sampled[f'disturbance.{key}'] = dist
    return kind, sample_time


def parse(document):
    """Validate a campaign mapping (the YAML's top level); return a :class:`Config`."""
    document = _mapping('', document, SECTIONS)
    campaign = _mapping('campaign', document.get('campaign', {}),
                        ('runs', 'duration', 'seed', 'block') + NODE_CAMPAIGN_KEYS)
    runs = _integer('campaign.runs', campaign.get('runs', 1000), 1)
    duration = _number('campaign.duration', campaign.get('duration', 4.0))
    if not duration > 0.0:
        raise ParameterError('campaign.duration', duration, 'must be > 0 (s)')
    seed = _integer('campaign.seed', campaign.get('seed', 0), 0)
    block = _integer('campaign.block', campaign.get('block', 4096), 1)

    fixed = _mapping('vehicle', document.get('vehicle', {}), VEHICLE_KEYS + MOTOR_KEYS)
    controller_keys = tuple(s.name for s in control_params.CONTROLLER_PARAMETERS
                            if s.name not in GAIN_KEYS + ('mode', 'frame_id'))
    controller_fixed = _mapping('controller', document.get('controller', {}),
                                controller_keys + controllers.KEYS)
    controller_kind, target, parameters = controllers.parse(controller_fixed)
    fixed, controller_fixed, nominal = motors.parse(
        fixed, {k: v for k, v in controller_fixed.items() if k not in controllers.KEYS})
    try:
        vehicle = params.validate(dict(fixed))
    except ParameterError as error:
        raise ParameterError(f'vehicle.{error.name}', error.value, error.rule) from None
    h = vehicle.step_size

    try:
        controller = control_params.validate_controller(dict(controller_fixed))
    except ParameterError as error:
        raise ParameterError(f'controller.{error.name}', error.value, error.rule) from None
    output = (controller.output if vehicle.motors
              else controllers.check_output(controller_kind, controller.output))
    motors.check_controller(vehicle, controller, controller_kind)

    sampled = {}
    _inertia(document.get('inertia'), sampled, nominal)
    lag = distribution('actuator_time_constant', document.get('actuator_time_constant', 0.0))
    if vehicle.motors and not (lag.kind == 'fixed' and lag.values[0] == 0.0):
        raise ParameterError('actuator_time_constant', _described(lag),
                             "must be 0.0 with vehicle.actuation motors: the rotors' own "
                             'time constants (rotors.time_constant_up, .time_constant_down) '
                             'are the lag')
    # Not an interval: a range is within [h / 2, inf), and only the atom may be 0.
    for lo, hi in lag.support():
        if not ((lo == hi == 0.0) or lo >= 0.5 * h):
            raise ParameterError(
                'actuator_time_constant', _described(lag),
                f'can draw values outside 0.0 and [step_size / 2, inf) = [{0.5 * h!r}, inf) s '
                '(a lag is off, or at least half a step: give the off runs with zero: p)')
    sampled['actuator_time_constant'] = lag
    _gyro(document.get('gyro'), sampled)
    sampled.update({'initial_angular_velocity.' + n.rsplit('.', 1)[1]: d for n, d in _vector(
        'initial_angular_velocity', document.get('initial_angular_velocity',
                                                 [0.0, 0.0, 0.0])).items()})
    kind, sample_time = _disturbance(document.get('disturbance'), sampled)
    if kind == 'turbulence':
        sample_time = h if sample_time is None else _number('disturbance.sample_time',
                                                            sample_time)
        if not sample_time > 0.0:
            raise ParameterError('disturbance.sample_time', sample_time, 'must be > 0 (s)')

    setpoint = _mapping('setpoint', document.get('setpoint', {}),
                        ('time', 'roll', 'pitch', 'yaw'))
    defaults = {'time': 0.5, 'roll': math.radians(30.0), 'pitch': 0.0, 'yaw': 0.0}
    for key in ('time', 'roll', 'pitch', 'yaw'):
        sampled[f'setpoint.{key}'] = distribution(f'setpoint.{key}',
                                                  setpoint.get(key, defaults[key]))
    _check_support('setpoint.time', sampled['setpoint.time'], '[0, inf) s', _non_negative)

    gains = _mapping('gains', document.get('gains', {}), GAIN_KEYS)
    for key in GAIN_KEYS:
        for name, dist in _vector(key, gains.get(key, list(getattr(controller, key)))).items():
            _check_support(name, dist, '[0, inf)', _non_negative)
            sampled[name] = dist

    for name, value in parameters.items():
        key = f'controller.parameters.{name}'
        if isinstance(value, (list, tuple)):
            for axis, dist in _vector(key, value).items():
                sampled['parameters.' + axis[len('controller.parameters.'):]] = dist
        else:
            sampled[f'parameters.{name}'] = distribution(key, value)

    if vehicle.motors:
        motors.rotors(document.get('rotors'), vehicle, h, distribution, _check_support, sampled)
    elif document.get('rotors') is not None:
        raise ParameterError('rotors', document['rotors'], 'needs vehicle.actuation motors')
    efficiency, fault_time = 1.0, 0.0
    if not motors.faults(document.get('faults'), vehicle, h, distribution, _check_support,
                         sampled):
        faults = document.get('faults') or {}
        efficiency = _number('faults.motor_efficiency', faults.get('motor_efficiency', 1.0))
        if not 0.0 <= efficiency <= 1.0:
            raise ParameterError('faults.motor_efficiency', efficiency, 'must be in [0, 1]')
        if efficiency != 1.0:
            raise ParameterError('faults.motor_efficiency', efficiency,
                                 'a motor fault acts on the rotors: needs vehicle.actuation '
                                 'motors (only 1.0, no fault, without them)')
        fault_time = _number('faults.time', faults.get('time', 0.0))
        if fault_time < 0.0:
            raise ParameterError('faults.time', fault_time, 'must be >= 0 (s)')
    if controller_kind == 'compiled' and 'faults.imu_dropout' in sampled:
        raise ParameterError('controller.kind', controller_kind,
                             'cannot fly the sensor faults (faults.gyro_stuck_axes, '
                             'faults.imu_dropout) yet: the compiled law has no dropout pass; '
                             'use kind python or the reference cascade')
    from . import estimation
    # Drawn after every other value: the section leaves the other draws as they are.
    estimator = estimation.parse(document.get('estimator'), sampled, h)

    metric = _mapping('metrics', document.get('metrics', {}), tuple(METRIC_DEFAULTS))
    band = _number('metrics.settling_band', metric.get('settling_band', 0.02))
    transient = _number('metrics.transient', metric.get('transient', 1.0))
    if not 0.0 < band < 1.0:
        raise ParameterError('metrics.settling_band', band, 'must be in (0, 1) (of the step)')
    if transient < 0.0:
        raise ParameterError('metrics.transient', transient, 'must be >= 0 (s)')

    checks = _mapping('pass', document.get('pass', {}), PASS_KEYS)
    thresholds = {}
    for key, value in checks.items():
        if key == 'clamped':
            if not isinstance(value, bool):
                raise ParameterError('pass.clamped', value, 'must be true or false')
            thresholds[key] = value
        else:
            thresholds[key] = _number(f'pass.{key}', value)
            if thresholds[key] < 0.0:
                raise ParameterError(f'pass.{key}', value, 'must be >= 0')
    nodes = _node_campaign(campaign, controller_kind)
    return Config(runs, duration, seed, block, vehicle, controller, sampled, kind,
                  sample_time or h, efficiency, fault_time, band, transient, thresholds,
                  document, controller_kind, target, output, vehicle.motors, estimator,
                  **nodes)


# The campaign keys of a campaign through ROS 2 controller nodes (docs/campaigns.md).
NODE_CAMPAIGN_KEYS = ('fleet', 'lockstep_timeout', 'startup_timeout')
# Fast DDS takes about 120 participants per domain and host: a node per process.
MAX_COMMAND_FLEET = 100


def _node_campaign(campaign, kind):
    """Return the Config fields of the node keys; refuse one given without a node."""
    if kind not in controllers.NODE_KINDS:
        for key in NODE_CAMPAIGN_KEYS:
            if key in campaign:
                raise ParameterError(f'campaign.{key}', campaign[key],
                                     'is only for a campaign through ROS 2 controller nodes '
                                     '(controller.kind node or node_class)')
        return {}
    fleet = _integer('campaign.fleet', campaign.get('fleet', 8), 1)
    if kind == 'node' and fleet > MAX_COMMAND_FLEET:
        raise ParameterError('campaign.fleet', fleet,
                             f'must be at most {MAX_COMMAND_FLEET} with a node command (one '
                             'DDS participant per vehicle; Fast DDS takes about 120 per '
                             'domain and host): use the class form for more')
    out = {'fleet': fleet}
    for key, default in (('lockstep_timeout', 10.0), ('startup_timeout', 60.0)):
        value = _number(f'campaign.{key}', campaign.get(key, default))
        if not 0.0 < value < math.inf:
            raise ParameterError(f'campaign.{key}', value, 'must be finite and > 0 '
                                 '(wall-clock s)')
        out[key] = float(value)
    return out


def load(path, controller=None, node=None, node_class=None):
    """
    Read and validate a campaign YAML file; ParameterError or OSError on failure.

    controller: ``KIND:TARGET`` (``study campaign --controller``), which replaces the
    file's ``controller.kind`` and ``controller.target``.
    """
    import yaml
    with open(path) as f:
        try:
            document = yaml.safe_load(f)
        except yaml.YAMLError as error:
            raise ParameterError('campaign file', str(path),
                                 f'is not valid YAML: {str(error).splitlines()[0]}') from None
    document = document if document is not None else {}
    if controller is not None:
        document = controllers.with_option(document, controller)
    for kind, target in (('node', node), ('node_class', node_class)):
        if target is not None:
            document = controllers.with_node(document, kind, target)
    return parse(document)
