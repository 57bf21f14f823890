"""
A campaign with the rotors (``vehicle.actuation: motors``): its preset, sampled rotors and faults.

The configuration's part (:func:`parse`, for :mod:`.config`): ``vehicle.preset`` names a
vehicle of ``config/vehicles/`` (or a path to one), whose attitude_sim section gives the
vehicle (the rotors, the step size, the rate clamp, the nominal inertia's principal
moments) and whose attitude_controller section gives the controller (``output: motors``,
hover_thrust, the allocation's mixer, the feed-forward inertia, the gains and limits);
any key the configuration gives itself wins. The ``rotors`` section samples the
plant's rotors, the ``faults`` section the fault schedule of each run
(:class:`~..sim.profiles.FaultSchedule`): a motor's efficiency on a sampled motor at a
sampled time, gyro axes stuck from a sampled time, and an imu dropout of a sampled
length at a sampled time.

The kernel's part (:func:`rotors_of`, :func:`faults_of`): each run's
:class:`~..control.rotor_loop.Rotors`, the mixer rows made by
:func:`..sim.mixer.rotor_model` itself on the block's arrays (so each run's rows are the
bits of its Simulator's), and its :class:`~..control.rotor_loop.SensorFaults`: the sample
at which each fault starts as the offline loop applies the schedule. The replay's part
(:func:`sim_changes`, :func:`schedule`): the run's vehicle and fault schedule for
:func:`..control.closed_loop.run_closed_loop`.
"""

import os
import pathlib

import numpy as np

from .draws import _described
from ..sim import mixer, profiles
from ..sim.params import ParameterError

__all__ = ['FAULT_KEYS', 'ROTOR_KEYS', 'SENSOR_FAULT_KEYS', 'faults_of', 'hover_speeds', 'parse',
           'preset_path', 'rotors_of', 'schedule', 'sensor_faults', 'sim_changes', 'STUCK_BITS']

# The rotors section's keys -> the attitude_sim parameter each samples.
ROTOR_KEYS = {
    'thrust_coefficient': 'thrust_coefficient', 'drag_coefficient': 'drag_coefficient',
    'arm_length': 'rotor_arm_length', 'time_constant_up': 'rotor_time_constant_up',
    'time_constant_down': 'rotor_time_constant_down', 'inertia': 'rotor_inertia',
    'min_speed': 'rotor_min_speed', 'max_speed': 'rotor_max_speed'}
# The faults section's keys with the rotors, and their defaults (no fault).
FAULT_KEYS = {'motor_efficiency': 1.0, 'motor': 1.0, 'time': 0.0, 'gyro_stuck_axes': '',
              'gyro_stuck_time': 0.0, 'imu_dropout': 0.0, 'imu_dropout_time': 0.0}
# The sensor faults, which fly with the ideal plant too.
SENSOR_FAULT_KEYS = ('gyro_stuck_axes', 'gyro_stuck_time', 'imu_dropout', 'imu_dropout_time')
# The stuck axes as a number (the column faults.gyro_stuck_axes): x 1, y 2, z 4.
STUCK_BITS = {'x': 1, 'y': 2, 'z': 4}
# The vehicle keys a preset gives (attitude_sim's section); the others are the node's.
_PRESET_VEHICLE = ('step_size', 'max_angular_velocity', 'actuation', 'rotor_geometry',
                   'rotor_arm_length', 'rotor_arm_angles', 'rotor_arm_lengths', 'rotor_spins',
                   'thrust_coefficient', 'drag_coefficient', 'rotor_min_speed',
                   'rotor_max_speed', 'rotor_time_constant_up', 'rotor_time_constant_down',
                   'rotor_inertia')
_VEHICLES = pathlib.Path(__file__).resolve().parents[2] / 'config' / 'vehicles'


def preset_path(name):
    """Return the file of a preset: a name of config/vehicles/ or a path; None if not found."""
    if name.endswith(('.yaml', '.yml')) or os.sep in name:
        return name if os.path.isfile(name) else None
    folders = [_VEHICLES]
    try:
        from ament_index_python.packages import get_package_share_directory
        folders.insert(0, pathlib.Path(get_package_share_directory('quad_attitude_sim'))
                       / 'config' / 'vehicles')
    except (ImportError, LookupError, OSError, ValueError):
        pass
    for folder in folders:
        path = folder / f'{name}.yaml'
        if path.is_file():
            return str(path)
    return None


def _presets():
    return sorted(p.stem for p in _VEHICLES.glob('*.yaml'))


def read_preset(name):
    """Return (attitude_sim section, attitude_controller section) of a preset, or refuse it."""
    import yaml
    from ..sim.params import node_section
    path = preset_path(name) if isinstance(name, str) and name else None
    if path is None:
        raise ParameterError('vehicle.preset', name, f'is not a preset: one of '
                             f'{", ".join(_presets())} (config/vehicles/), or a file')
    with open(path, encoding='utf-8') as stream:
        document = yaml.safe_load(stream)
    sim = node_section(document, 'attitude_sim') or {}
    controller = node_section(document, 'attitude_controller') or {}
    return sim, controller


def parse(fixed, controller_fixed):
    """
    Return (vehicle values, controller values, nominal inertia or None) of the vehicle.

    fixed: the configuration's vehicle section (its ``actuation`` and ``preset`` too);
    controller_fixed: its controller section's attitude_controller keys. Without a
    preset the values are the configuration's own.
    """
    name = fixed.get('preset')
    vehicle = {k: v for k, v in fixed.items() if k != 'preset'}
    controller = dict(controller_fixed)
    nominal = None
    if name is not None:
        sim, control = read_preset(name)
        vehicle = {**{k: v for k, v in sim.items() if k in _PRESET_VEHICLE}, **vehicle}
        controller = {**{k: v for k, v in control.items() if k != 'frame_id'}, **controller}
        nominal = sim.get('inertia')
    if vehicle.get('actuation', 'torque') == 'motors':
        controller.setdefault('output', 'motors')
    return vehicle, controller, nominal


def check_controller(config_vehicle, controller, kind):
    """Refuse a controller that cannot fly the rotors (or a rotor one without them)."""
    if config_vehicle.motors:
        if kind == 'compiled':
            raise ParameterError('controller.kind', kind,
                                 'cannot fly vehicle.actuation motors yet: a compiled law '
                                 'writes a torque u (3,), and the campaign kernel has no '
                                 'allocation pass for a law; use kind python (update returns '
                                 'rotor speeds (N, 4) rad/s) or the reference cascade')
        if kind == 'policy':
            raise ParameterError('controller.kind', kind,
                                 "cannot fly vehicle.actuation motors: the env task's action "
                                 'is a torque (3 values in [-1, 1]), not 4 rotor speeds; use '
                                 'kind python or the reference cascade')
        if controller.output != 'motors':
            raise ParameterError('controller.output', controller.output,
                                 "must be 'motors' with vehicle.actuation motors: the "
                                 'controller commands the 4 rotor speeds (the cascade '
                                 'allocates its torque to them)')
    elif controller.output == 'motors':
        raise ParameterError('controller.output', controller.output,
                             "needs vehicle.actuation 'motors' (and a preset or the rotors' "
                             'keys)')


def rotors(section, vehicle, h, distribution, check_support, sampled):
    """Add the rotors section's sampled values to sampled; refuse one the plant refuses."""
    if section is None:
        section = {}
    if not isinstance(section, dict):
        raise ParameterError('rotors', section, 'must be a mapping with keys '
                             f'{", ".join(ROTOR_KEYS)}')
    for key in section:
        if key not in ROTOR_KEYS:
            raise ParameterError(f'rotors.{key}', section[key],
                                 f'unknown key; known: {", ".join(ROTOR_KEYS)}')
    if vehicle.rotor_geometry == 'general' and 'arm_length' in section:
        raise ParameterError('rotors.arm_length', section['arm_length'],
                             "is not used by the 'general' geometry (its rotor_arm_lengths "
                             'are fixed by the preset)')
    dists = {}
    for key, name in ROTOR_KEYS.items():
        dist = distribution(f'rotors.{key}', section.get(key, getattr(vehicle, name)))
        for lo, hi in dist.support():
            for value in (lo, hi):
                try:
                    vehicle.with_changes(**{name: value})
                except ParameterError as error:
                    raise ParameterError(f'rotors.{key}', _described(dist),
                                         f'can draw {value!r}, which attitude_sim refuses: '
                                         f'{error.rule}') from None
        dists[key] = dist
    low, high = dists['min_speed'], dists['max_speed']
    if not low.high < high.low:
        raise ParameterError('rotors.min_speed', _described(low),
                             f'can draw a speed range that is empty: min_speed up to '
                             f'{low.high!r} against max_speed from {high.low!r} rad/s')
    for key, dist in dists.items():
        sampled[f'rotors.{key}'] = dist


def _stuck(key, value, distribution):
    """Return the Distribution of stuck axes: a string, or {choice: [strings]}, as bits."""
    def bits(v):
        if not isinstance(v, str) or set(v) - set('xyz') or len(set(v)) != len(v):
            raise ParameterError(key, value, "must be distinct letters of 'xyz' (e.g. 'y'), '' "
                                 "for none, or {choice: ['x', 'yz', ...]}")
        return float(sum(STUCK_BITS[a] for a in v))
    if isinstance(value, dict):
        if set(value) != {'choice'} or not isinstance(value['choice'], list) or \
                not value['choice']:
            raise ParameterError(key, value, 'must be a string of axes or {choice: [strings]}')
        return distribution(key, {'choice': [bits(v) for v in value['choice']]})
    return distribution(key, bits(value))


def faults(section, vehicle, h, distribution, check_support, sampled):
    """
    Add the faults section's sampled values to sampled.

    vehicle: the campaign's SimParams (its actuation, its command_timeout). Returns True
    when the section is the rotors' one (every key sampled); without the rotors the
    sensor faults (:data:`SENSOR_FAULT_KEYS`) are sampled when the section gives one of
    them, motor_efficiency 1.0 and time are left to the caller's rules, and a motor is
    refused.
    """
    motors = vehicle.motors
    section = section or {}
    if not isinstance(section, dict):
        raise ParameterError('faults', section, f'must be a mapping with keys '
                             f'{", ".join(FAULT_KEYS)}')
    for key in section:
        if key not in FAULT_KEYS:
            raise ParameterError(f'faults.{key}', section[key],
                                 f'unknown key; known: {", ".join(FAULT_KEYS)}')
    keys = FAULT_KEYS
    if not motors:
        for key in section:
            if key not in ('motor_efficiency', 'time') + SENSOR_FAULT_KEYS:
                raise ParameterError(f'faults.{key}', section[key],
                                     "is a fault of the rotors' campaign kernel: needs "
                                     'vehicle.actuation motors')
        if not any(key in section for key in SENSOR_FAULT_KEYS):
            return False
        keys = {key: FAULT_KEYS[key] for key in SENSOR_FAULT_KEYS}
    timeout = vehicle.command_timeout
    for key, default in keys.items():
        name = f'faults.{key}'
        value = section.get(key, default)
        if key == 'gyro_stuck_axes':
            sampled[name] = _stuck(name, value, distribution)
            continue
        dist = distribution(name, value)
        if key == 'motor_efficiency':
            check_support(name, dist, '[0, 1] (1 healthy, 0 a lost motor)',
                          lambda v: 0.0 <= v <= 1.0)
        elif key == 'motor':
            if dist.kind not in ('fixed', 'choice') or dist.zero or \
                    any(v not in (1.0, 2.0, 3.0, 4.0) for v in dist.values):
                raise ParameterError(name, _described(dist),
                                     'must be a rotor number 1 to 4, or {choice: [...]} of them')
        elif key == 'imu_dropout' and timeout > 0.0:
            # attitude_sim's held command expires after command_timeout, which a dropout
            # that long would show (the kernel holds the command through a dropout).
            check_support(name, dist, f'[0, {timeout!r}) s of simulated time: below '
                          'vehicle.command_timeout', lambda v: 0.0 <= v < timeout)
        else:
            unit = 's of simulated time' if key == 'imu_dropout' else 's'
            check_support(name, dist, f'[0, inf) {unit}', lambda v: v >= 0.0)
        sampled[name] = dist
    return motors


def sensor_faults(config):
    """Return True when config's runs have sensor faults (the rotors', or their own)."""
    return config.motors or 'faults.imu_dropout' in config.sampled


def hover_speeds(controller):
    """Return the controller's allocation of zero torque at hover_thrust: 4 speeds, rad/s."""
    from ..control.allocation import Allocator
    return Allocator.of(controller).allocate((0.0, 0.0, 0.0), controller.hover_thrust).speeds


def _first_sample(times, step_ns, steps):
    """Return the first sample k (0..steps-1) with k step_ns / 1e9 >= times, else NEVER."""
    from ..control.rotor_loop import NEVER
    times = np.asarray(times, dtype=float)
    k = np.maximum(np.ceil(times * 1e9 / step_ns), 0.0).astype(np.int64)
    for _ in range(3):
        k = np.where((k > 0) & ((k - 1) * step_ns / 1e9 >= times), k - 1, k)
        k = np.where(k * step_ns / 1e9 < times, k + 1, k)
    return np.where(k < steps, k, NEVER)


def _geometry(vehicle, arm):
    return mixer.geometry(vehicle.rotor_geometry, arm, vehicle.rotor_arm_angles,
                          vehicle.rotor_arm_lengths, vehicle.rotor_spins)


def _model_rows(model, n):
    """Return (mixer (12, n), thrust (4, n), gyroscopic (4, n)) of a RotorModel of arrays."""
    def rows(values):
        return np.ascontiguousarray(np.array(np.broadcast_arrays(
            *[np.asarray(v, dtype=float) for v in values], np.zeros(n))[:-1]))
    return rows(sum(model.mixer, ())), rows(model.thrust), rows(model.gyroscopic)


def rotors_of(config, cols, rows, steps):
    """Return the :class:`~..control.rotor_loop.Rotors` of the runs at positions rows."""
    from ..control import rotor_loop
    from ..control.allocation import Allocator
    from ..sim import batch as plant_batch
    n = len(rows)
    v, c = config.vehicle, config.controller

    def take(name):
        return np.ascontiguousarray(cols[name][rows])

    kf, km = take('rotors.thrust_coefficient'), take('rotors.drag_coefficient')
    inertia = take('rotors.inertia')
    geometry = _geometry(v, take('rotors.arm_length'))
    healthy = mixer.rotor_model(geometry, kf, km, inertia)
    motor, efficiency = take('faults.motor'), take('faults.motor_efficiency')
    faulted = mixer.rotor_model(geometry, kf, km, inertia, tuple(
        np.where(motor == j + 1.0, efficiency, 1.0) for j in range(mixer.ROTORS)))
    mixer_rows, thrust_rows, gyroscopic = _model_rows(healthy, n)
    faulted_mixer, faulted_thrust, _ = _model_rows(faulted, n)
    step_ns = v.step_ns
    hover = np.array(hover_speeds(c))
    allocator = Allocator.of(c)
    plant = plant_batch.Rotors(
        speeds=np.ascontiguousarray(np.broadcast_to(hover[:, None], (4, n))),
        up=take('rotors.time_constant_up'), down=take('rotors.time_constant_down'),
        low=take('rotors.min_speed'), high=take('rotors.max_speed'), mixer=mixer_rows,
        gyroscopic=gyroscopic, thrust_row=thrust_rows, thrust=np.zeros(n),
        redo=np.zeros(n, dtype=np.bool_))
    return rotor_loop.Rotors(
        plant=plant, command=np.zeros((4, n)), faulted_mixer=faulted_mixer,
        faulted_thrust=faulted_thrust,
        motor_step=_first_sample(take('faults.time'), step_ns, steps),
        allocation=rotor_loop.allocation_row(allocator, c.hover_thrust))


def faults_of(config, cols, rows, steps):
    """
    Return the :class:`~..control.rotor_loop.SensorFaults` of the runs at positions rows.

    The sample at which each run's stuck axes stick, and its dropout's samples and end
    (ns), as the offline loop applies the fault schedule (:func:`schedule`).
    """
    from ..control import rotor_loop
    n = len(rows)
    step_ns = config.vehicle.step_ns

    def take(name):
        return np.ascontiguousarray(cols[name][rows])

    stuck_bits = take('faults.gyro_stuck_axes').astype(np.int64)
    stuck_axes = np.array([(stuck_bits & b) != 0 for b in (1, 2, 4)])
    stuck_step = np.where(stuck_bits != 0, _first_sample(take('faults.gyro_stuck_time'),
                                                         step_ns, steps), rotor_loop.NEVER)
    length, start = take('faults.imu_dropout'), take('faults.imu_dropout_time')
    first = _first_sample(start, step_ns, steps)
    end = _first_sample(start + length, step_ns, steps + 1)
    # The schedule gives the dropout on [start, start + length) only: a window with no
    # sample in it never starts one.
    first = np.where((length > 0.0) & (first < end), first, rotor_loop.NEVER)
    until = np.where(first != rotor_loop.NEVER,
                     first * step_ns + np.rint(length * 1e9).astype(np.int64), rotor_loop.NEVER)
    return rotor_loop.SensorFaults(
        stuck_axes=np.ascontiguousarray(stuck_axes), stuck_step=stuck_step,
        stuck=np.zeros((3, n)), drop_first=first, drop_end=end, drop_until=until,
        dropped=np.zeros(n, dtype=np.bool_), last_update=np.full(n, -1, dtype=np.int64))


def sim_changes(config, row):
    """Return the attitude_sim values of a run's rotors (a row), for its Simulator."""
    changes = {name: float(row[f'rotors.{key}']) for key, name in ROTOR_KEYS.items()}
    if config.vehicle.rotor_geometry == 'general':
        del changes['rotor_arm_length']
    changes['initial_rotor_speeds'] = list(hover_speeds(config.controller))
    return changes


def schedule(config, row):
    """Return the run's :class:`~..sim.profiles.FaultSchedule` (a row): the rotors' or sensors'."""
    events = {}
    if config.motors:
        events['motor_efficiency'] = {'times': [float(row['faults.time'])],
                                      'motors': [int(row['faults.motor'])],
                                      'values': [float(row['faults.motor_efficiency'])]}
    bits = int(row['faults.gyro_stuck_axes'])
    if bits:
        events['gyro_stuck_axes'] = {
            'times': [float(row['faults.gyro_stuck_time'])],
            'values': [''.join(a for a, b in STUCK_BITS.items() if bits & b)]}
    if float(row['faults.imu_dropout']) > 0.0:
        events['imu_dropout'] = {'times': [float(row['faults.imu_dropout_time'])],
                                 'values': [float(row['faults.imu_dropout'])]}
    return profiles.FaultSchedule.from_dict(events)


def kernel_signatures(config, combinations):
    """
    Return (kernel, arguments) of closed_loop_rows of config's passes, per (tensor, lag).

    The rotors with their sensor faults, or the sensor faults alone, and the estimator
    when config has them.
    """
    from ..control import batch
    return batch.signatures(combinations, estimator=config.estimator is not None,
                            rotors=config.motors, faults=sensor_faults(config))
