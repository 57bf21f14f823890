"""
The fleet_sim node: N vehicles in one process, each with attitude_sim's topics.

The rclpy shell around :class:`~..sim.fleet.Fleet`, which steps every vehicle
as one batch through the compiled kernel. Vehicle ``<name>`` has attitude_sim's
inputs and outputs under ``<name>/`` (relative to the node's namespace, so
``/uav1/torque_cmd`` at the root), with the same types, QoS and checks, and a
``<name>/reset`` and ``<name>/pause`` service (the vehicle held at its state while fleet
time goes on); ``~/reset`` and ``~/pause`` act on the whole fleet.
Outputs are published lazily, per vehicle and topic; /clock (with
publish_clock) and /diagnostics always. Timing is attitude_sim's
(:mod:`.pacing`): real time with real_time_factor, or free run; or ``lockstep``,
attitude_sim's handshake once per vehicle with one step for all and
``lockstep_timeout`` (:mod:`.fleet_lockstep`). Each vehicle may run setpoint and
disturbance profiles of its own (:mod:`.inputs`). There is no /tf (pose carries each
vehicle's attitude). At start the batch's step kernel is loaded from the cache, or
compiled once for the models in use (a line on stderr says so first).

With ``actuation: motors`` a vehicle's input is ``<name>/motor_cmd``
(sensor_msgs/JointState, 4 rotor speeds in rad/s, as attitude_sim's) in place of
torque_cmd, and ``<name>/rotor_speeds`` is an output. The faults (motor_efficiency,
gyro_stuck_axes, imu_dropout), shared or a vehicle's own (``<name>.imu_dropout``, set at
runtime as the scenario node sets attitude_sim's), are on diagnostics while active and
back to healthy on ``~/reset`` (a vehicle's own on its ``<name>/reset`` too); a vehicle
in an imu dropout publishes no imu, imu/data_raw or imu/mag.

With Fast DDS (the default RMW) and no profile file of the user's, the process
loads ``config/fleet_sim.fastdds.xml`` (:func:`choose_dds_profile`): endpoints
start with one sample of history instead of 100, which is most of a vehicle's
memory.
"""

import os
import sys

from ament_index_python.packages import get_package_share_directory
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import SetBool, Trigger

from . import endpoints, fleet_lockstep, node_main, pacing, parameters
from .attitude_sim import (DIAGNOSTICS_PERIOD_S, MOTOR_REJECTION_KINDS, STATUS_PERIOD_S,
                           WARN_THROTTLE_S)
from .faults import active_faults, clear_faults
from .inputs import declare_inputs, InputChannels
from .node_main import StartupError
from .outputs import make_outputs, publish_raw, publish_rotors, publish_state, raw_active
from .qos import QOS
from ..sim import fleet as core_fleet
from ..sim.params import ParameterError
from ..sim.profiles import FAULTS

NODE_NAME = 'fleet_sim'
# The Fast DDS profile of the fleet, in the package's config directory.
DDS_PROFILE = 'fleet_sim.fastdds.xml'
# What Fast DDS 2.x (Jazzy) reads a default profile file from: the variable, or this
# file in the working directory.
FASTDDS_PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
FASTDDS_WORKING_DIRECTORY_FILE = 'DEFAULT_FASTRTPS_PROFILES.xml'

_NS = 1_000_000_000
_KINDS = ('non_finite', 'frame_id')


def _vector(v):
    return (v.x, v.y, v.z)


class Vehicle:
    """One vehicle's ROS side: its outputs, headers and counters."""

    def __init__(self, index, name, motors=False):
        self.index = index
        self.name = name
        self.rejected = {f'{topic}.{kind}': 0 for topic in (
            ('disturbance',) if motors else ('torque_cmd', 'disturbance')) for kind in _KINDS}
        if motors:
            self.rejected.update(dict.fromkeys(MOTOR_REJECTION_KINDS, 0))
        self.accepted = {'motor_cmd' if motors else 'torque_cmd': 0, 'disturbance': 0}
        self.outputs = None
        self.inputs = None           # its InputChannels: the profiles it runs
        self.start_ns = 0            # fleet time of its run's t = 0 (start, its reset)
        self.paused = False          # held by <name>/pause: not stepped, not published
        self.header = Header()
        self.world_header = Header()
        self.imu_header = Header()


# What fleet_sim takes, in words (its declared names include every vehicle's overrides).
KNOWN_TEXT = (', '.join(spec.name for spec in core_fleet.FLEET_PARAMETERS + core_fleet.SHARED)
              + ', lockstep, lockstep_timeout, attitude_setpoint.<value>, disturbance.<value>'
              + f' and <vehicle>.{{{", ".join(core_fleet.OVERRIDES)}}}'
              + ', <vehicle>.attitude_setpoint.<value>, <vehicle>.disturbance.<value>')
# The node's own rule for a name the core fleet refuses.
_NODE_RULES = {'lockstep_handshake': "fleet_sim's lockstep always has the handshake, one per "
                                     'vehicle: give lockstep alone'}


def _fleet_rule(name, value):
    """Return the fleet's own rule for an undeclared name (e.g. tf_rate), or None."""
    if name in _NODE_RULES:
        return _NODE_RULES[name]
    try:
        core_fleet.validate_fleet({name: value})
    except ParameterError as error:
        if not error.rule.startswith('unknown parameter'):
            return error.rule
    return None


def declare_fleet(node):
    """
    Declare the fleet's parameters on node; return its FleetParams and lockstep set.

    The lockstep set is (lockstep, lockstep_timeout, {vehicle name: SimInputs}), as
    :func:`declare_lockstep_and_inputs` returns it.
    """
    def values_only(values):
        return values

    given = parameters.declare(node, core_fleet.FLEET_PARAMETERS + core_fleet.SHARED,
                               values_only)
    try:
        names = core_fleet.vehicle_names(given)
        for name in names:
            given.update(parameters.declare(node, core_fleet.override_specs(name), values_only))
        lockstep = declare_lockstep_and_inputs(node, names)
        # A value given for a name the fleet does not declare (a misspelling, a vehicle
        # that is not in the fleet, lockstep) would be ignored silently: refused, with the
        # fleet's own rule where it has one.
        parameters.check_overrides(node, known_text=KNOWN_TEXT, explain=_fleet_rule)
        return core_fleet.validate_fleet(given), lockstep
    except ParameterError as error:
        raise StartupError(str(error)) from None


def declare_lockstep_and_inputs(node, names):
    """
    Declare lockstep, lockstep_timeout and the profiles; return them.

    Returns (lockstep, lockstep_timeout, {vehicle name: SimInputs}): a vehicle's
    channel is its own (``<name>.attitude_setpoint.profile``, ...) where it gives one,
    else the fleet's (``attitude_setpoint.profile``, ...).
    """
    lockstep = parameters.declare(node, fleet_lockstep.PARAMETERS,
                                  fleet_lockstep.validate_lockstep)
    shared = declare_inputs(node)
    given = node._parameter_overrides
    made = {}
    for name in names:
        own = declare_inputs(node, f'{name}.')
        made[name] = type(own)(**{
            channel: getattr(own if f'{name}.{channel}.profile' in given else shared, channel)
            for channel in ('attitude_setpoint', 'disturbance')})
    return (*lockstep, made)


class FleetSim(Node):
    """Simulate N rigid bodies' attitudes from per-vehicle torque commands over ROS topics."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        try:
            p, (lockstep, timeout, profiles) = declare_fleet(self)
            self._params = p
            if lockstep and p.shared.publish_decimation != 1:
                raise StartupError(str(ParameterError(
                    'publish_decimation', p.shared.publish_decimation,
                    'must be 1 with lockstep (every step is offered)')))
        except StartupError:
            self.destroy_node()
            raise
        shared = p.shared
        self.fleet = core_fleet.Fleet(p)
        # Its step's kernel, compiled (announced on stderr) or loaded before the first step.
        self.fleet.plant.prepare()
        self.paused = False
        self._last = None
        self._force_warned = False
        self._diverged_logged = set()
        # Steps each vehicle saturated its command or clamped its rates.
        self.saturated_steps = np.zeros(self.fleet.n, dtype=np.int64)
        self.clamped_steps = np.zeros(self.fleet.n, dtype=np.int64)
        self._stamp = Time()
        self._last_stamp_ns = None
        self.vehicles = []
        self._lockstep = fleet_lockstep.FleetLockstep(self, timeout) if lockstep else None
        inputs = []
        motors = shared.motors
        for i, name in enumerate(p.names):
            v = Vehicle(i, name, motors)
            # Every vehicle's headers share one stamp object: one write a step.
            v.header.stamp = v.world_header.stamp = v.imu_header.stamp = self._stamp
            v.header.frame_id, v.world_header.frame_id = shared.frame_id, shared.world_frame_id
            v.imu_header.frame_id = shared.imu_frame
            v.outputs = endpoints.LazyOutputs(make_outputs(
                self, f'{name}/', v.header, v.world_header, v.imu_header, motors=motors,
                imu_events=self._lockstep.imu_events(i) if self._lockstep else None))
            v.inputs = InputChannels(
                self, profiles[name], f'{name}/', shared.world_frame_id,
                events=self._lockstep.imu_events(i) if self._lockstep else None)
            inputs += [
                endpoints.create_subscription(
                    self, JointState, f'{name}/motor_cmd',
                    lambda msg, v=v: self._on_motor_cmd(v, msg), QOS) if motors else
                endpoints.create_subscription(
                    self, Vector3Stamped, f'{name}/torque_cmd',
                    lambda msg, v=v: self._on_torque_cmd(v, msg), QOS),
                endpoints.create_subscription(
                    self, WrenchStamped, f'{name}/disturbance',
                    lambda msg, v=v: self._on_disturbance(v, msg), QOS)]
            self.create_service(Trigger, f'{name}/reset',
                                lambda request, response, v=v: self._on_reset(
                                    request, response, v))
            self.create_service(SetBool, f'{name}/pause',
                                lambda request, response, v=v: self._on_pause(
                                    request, response, v))
            self.vehicles.append(v)
        # Per step only the vehicles this concerns are visited: a big fleet has few.
        self._disturbed = [v for v in self.vehicles if v.inputs.inputs.disturbance is not None]
        self._held = []
        self._clock_pub = endpoints.create_publisher(self, ClockMsg, '/clock', QOS) \
            if shared.publish_clock else None
        self._diagnostics_pub = endpoints.create_publisher(
            self, DiagnosticArray, '/diagnostics', QOS)
        self._qos_peers = endpoints.QosPeers(
            self, [pub for v in self.vehicles for pub in v.outputs.publishers()]
            + [self._diagnostics_pub], inputs)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/pause', self._on_pause)
        self._parameter_sets = parameters.RuntimeSets(self, lambda: self._params,
                                                      self._apply_parameters)
        self._anchor_time()
        self._pacer = pacing.Pacer(self, self._advance, lambda: self.fleet.step_count)
        self._schedule()
        self._rate = pacing.RateMeter(0)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=steady)
        self.create_timer(STATUS_PERIOD_S, self._log_status, clock=steady)
        mode = (f'lockstep, timeout {timeout:g} s' if lockstep else
                'free run' if shared.real_time_factor == 0.0
                else f'real-time factor {shared.real_time_factor}')
        shown = ', '.join(p.names[:4]) + (f', ... {p.names[-1]}' if len(p.names) > 4 else '')
        self.get_logger().info(
            f'{len(p.names)} vehicles ({shown}); RK4 step {shared.step_size} s ({mode}); '
            f'inertia {list(shared.inertia)} kg m^2 unless a vehicle overrides it')
        models = shared.models()
        if models != core_fleet.defaults().shared.models():
            self.get_logger().info(
                'fidelity models: ' + '; '.join(f'{k}: {v}' for k, v in models.items()))
        on = [f'{name}: {made.describe()}' for name, made in profiles.items() if made.on]
        if on:
            self.get_logger().info('profiles at every step: ' + '; '.join(on[:4]) + (
                f'; and {len(on) - 4} more vehicles' if len(on) > 4 else ''))
        if os.environ.get(FASTDDS_PROFILE_VARIABLE, '').endswith(DDS_PROFILE):
            self.get_logger().info(
                f'Fast DDS profile: {os.environ[FASTDDS_PROFILE_VARIABLE]}')

    # Parameters -----------------------------------------------------------

    def _apply_parameters(self, old, new):
        # A whole validated set (every vehicle's), accepted; the next step uses it.
        self._params = new
        self.fleet.params = new
        for v in self.vehicles:
            v.header.frame_id = new.shared.frame_id
            v.world_header.frame_id = new.shared.world_frame_id
            v.imu_header.frame_id = new.shared.imu_frame
        if new.shared.real_time_factor != old.shared.real_time_factor:
            self._schedule()

    # Time -----------------------------------------------------------------

    def _anchor_time(self):
        """Fix the ROS time of simulated time zero (at start and at a fleet reset)."""
        if self._params.shared.publish_clock:
            self._anchor_ns = 0
            self._clock_pub.publish(ClockMsg(clock=Time()))
        else:
            now = self.get_clock().now().nanoseconds
            last = self._last_stamp_ns
            # Never behind the last stamp, so stamps stay monotonic across a reset; in
            # lockstep a step after it, so that an answer from before the reset is stale.
            if last is not None and self._lockstep is not None:
                last += self._params.shared.step_ns
            self._anchor_ns = now if last is None else max(now, last)

    def _schedule(self):
        shared = self._params.shared
        self._pacer.schedule(shared.step_ns, shared.real_time_factor,
                             running=not (self.paused or self._lockstep))

    def _advance(self):
        """Take one fleet step, count what it did, and publish it (every publish_decimation)."""
        fleet = self.fleet
        for v in self._disturbed:
            # The profile's disturbance at the vehicle's t_k, held over the step from t_k.
            fleet.apply_disturbance(v.index, v.inputs.disturbance(fleet.time_ns - v.start_ns))
        held = self._held
        saved = fleet.snapshot(held) if held else None
        result = fleet.step()
        if held:
            fleet.restore(held, saved)
        plant = result.plant
        self.saturated_steps += plant.saturated
        self.clamped_steps += plant.clamped
        if result.command_expired.any():
            self._report_expiry(result)
        if plant.diverged.any():
            self._report_divergence(result)
        self._last = result
        if self._lockstep is not None:
            self._lockstep.stepped()
        if result.step % self._params.shared.publish_decimation == 0:
            self._publish(result)

    def _report_expiry(self, result):
        # One line for every vehicle whose command expired at this step.
        self.get_logger().warning(
            f'{self._names(result.command_expired.nonzero()[0].tolist())}: torque_cmd '
            f'expired: none for {self._params.shared.command_timeout} s of simulated time; '
            'torque back to zero')

    def _names(self, indices, most=8):
        """Return the names of vehicles indices, the first `most` of them and a count."""
        names = ', '.join(self.vehicles[i].name for i in indices[:most])
        return names + (f' and {len(indices) - most} more' if len(indices) > most else '')

    def _report_divergence(self, result):
        for i in result.plant.diverged.nonzero()[0].tolist():
            if i not in self._diverged_logged:
                self._diverged_logged.add(i)
                self.get_logger().error(
                    f'{self.vehicles[i].name}: state went non-finite at step {result.step} '
                    f'(t = {result.time_ns / _NS} s); holding its last finite state until '
                    f'{self.vehicles[i].name}/reset')

    # Inputs ---------------------------------------------------------------

    def _check(self, v, topic, msg, values):
        problem = endpoints.input_problem(msg, values, self._params.shared.frame_id)
        if problem is None:
            return True
        kind, why = problem
        v.rejected[f'{topic}.{kind}'] += 1
        self.get_logger().warning(
            f'{v.name}: rejected {topic} message: {why}; state and held input unchanged '
            f'({sum(v.rejected.values())} rejected for {v.name} so far)',
            throttle_duration_sec=WARN_THROTTLE_S)
        return False

    def _on_torque_cmd(self, v, msg):
        torque = _vector(msg.vector)
        if self._check(v, 'torque_cmd', msg, torque):
            if self._lockstep is not None and not self._lockstep.takes(v, msg):
                return
            v.accepted['torque_cmd'] += 1
            self.fleet.command_torque(v.index, torque)
            if self._lockstep is not None:
                self._lockstep.answered_by(v)

    def _on_motor_cmd(self, v, msg):
        speeds, problem = endpoints.motor_speeds(msg)
        if problem is not None:
            kind, why = problem
            v.rejected[f'motor_cmd.{kind}'] += 1
            self.get_logger().warning(
                f'{v.name}: rejected motor_cmd message: {why}; state and held input unchanged '
                f'({sum(v.rejected.values())} rejected for {v.name} so far)',
                throttle_duration_sec=WARN_THROTTLE_S)
            return
        if self._check(v, 'motor_cmd', msg, speeds):
            if self._lockstep is not None and not self._lockstep.takes(v, msg):
                return
            v.accepted['motor_cmd'] += 1
            self.fleet.command_motors(v.index, speeds)
            if self._lockstep is not None:
                self._lockstep.answered_by(v)

    def _on_disturbance(self, v, msg):
        torque, force = _vector(msg.wrench.torque), _vector(msg.wrench.force)
        if not self._check(v, 'disturbance', msg, force + torque):
            return
        if any(force) and not self._force_warned:
            self._force_warned = True
            self.get_logger().warning(
                'disturbance force ignored: attitude only, the torque is applied')
        v.accepted['disturbance'] += 1
        self.fleet.apply_disturbance(v.index, torque)

    def rejected(self):
        """Return each vehicle's rejected message counts by kind, by vehicle name."""
        return {v.name: dict(v.rejected) for v in self.vehicles}

    # Services -------------------------------------------------------------

    def _on_reset(self, request, response, vehicle=None):
        if vehicle is None:
            cleared = clear_faults(self, self._params.shared) + self._clear_vehicle_faults(
                self.vehicles)
            self.fleet.reset()
            self._diverged_logged.clear()
            for v in self.vehicles:
                v.start_ns = 0
            self._anchor_time()
            self._rate.mark(0)
            if self._pacer.scheduled:
                self._schedule()
            if self._lockstep is not None:
                self._last = None
                self._lockstep.reset_all()
            response.message = f'{self.fleet.n} vehicles reset, t = 0' + (
                f'; faults cleared: {", ".join(cleared)}' if cleared else '')
        else:
            cleared = self._clear_vehicle_faults([vehicle])
            self.fleet.reset(vehicle.index)
            self._diverged_logged.discard(vehicle.index)
            vehicle.start_ns = self.fleet.time_ns
            if self._lockstep is not None:
                self._lockstep.reset_vehicle(vehicle.index)
            p = self._params.vehicles[vehicle.index]
            response.message = (
                f'{vehicle.name} reset to omega {list(p.initial_angular_velocity)} rad/s, '
                f'orientation {list(p.initial_orientation)} (normalised); fleet time goes on '
                f'(t = {self.fleet.time_ns / _NS} s)') + (
                f'; faults cleared: {", ".join(cleared)}' if cleared else '')
        response.success = True
        return response

    def _clear_vehicle_faults(self, vehicles):
        """Set the faults vehicles set for themselves back to healthy; return the names."""
        from rclpy.parameter import Parameter
        p = self._params
        changes = [Parameter(f'{v.name}.{key}', value=list(healthy) if isinstance(
                       healthy, tuple) else healthy)
                   for v in vehicles for key, healthy in FAULTS.items()
                   if key in p.overrides[v.index] and p.overrides[v.index][key] != healthy]
        if changes:
            self.set_parameters(changes)
        return [c.name for c in changes]

    def _faults(self):
        """Return the active faults, the fleet's and each vehicle's own, as texts."""
        fleet, p = self.fleet, self._params
        found = active_faults(p.shared, None)
        dropped = ((fleet.dropout_until_ns >= 0)
                   & (fleet.time_ns < fleet.dropout_until_ns)).nonzero()[0].tolist()
        own = {i for i, given in enumerate(p.overrides) if any(key in given for key in FAULTS)}
        for i in sorted(own | set(dropped)):
            shown = active_faults(p.vehicles[i], None) + (['imu dropout'] if i in dropped
                                                          else [])
            shown = [text for text in shown if text not in found]
            if shown:
                found.append(f'{p.names[i]}: ' + ', '.join(shown))
        return found

    def _on_pause(self, request, response, vehicle=None):
        if vehicle is not None:
            if request.data != vehicle.paused:
                vehicle.paused = request.data
                self._held = [v.index for v in self.vehicles if v.paused]
                if self._lockstep is not None:
                    self._lockstep.vehicle_paused(vehicle.index, vehicle.paused)
            response.success = True
            response.message = (f'{vehicle.name} {"paused" if vehicle.paused else "running"} '
                                f'(held at its state while paused); fleet time goes on '
                                f'(t = {self.fleet.time_ns / _NS} s)')
            return response
        if request.data != self.paused:
            self.paused = request.data
            self._schedule()
            if self._lockstep is not None and not self.paused:
                self._lockstep.resumed()
        response.success = True
        response.message = (f'{"paused" if self.paused else "running"} at t = '
                            f'{self.fleet.time_ns / _NS} s')
        return response

    # Output ---------------------------------------------------------------

    def _publish(self, result):
        stamp_ns = self._anchor_ns + result.time_ns
        stamp = self._stamp
        stamp.sec, stamp.nanosec = divmod(stamp_ns, _NS)
        self._last_stamp_ns = stamp_ns
        if self._clock_pub is not None:
            self._clock_pub.publish(ClockMsg(clock=stamp))
        plant = result.plant
        rows = sensed = None
        sampling = False
        lockstep = self._lockstep
        for v in self.vehicles:
            if v.paused or (lockstep is not None and lockstep.timed_out[v.index]):
                continue     # held, or its run failed: not published
            if v.inputs.setpoint_on:
                v.inputs.publish_setpoint(stamp, result.time_ns - v.start_ns)
            out = v.outputs
            if not out.refresh():
                continue
            if rows is None:
                # Python floats for the message setters, made once for all vehicles.
                rows = (plant.angular_velocity.T.tolist(), plant.angular_acceleration.T.tolist(),
                        plant.applied_torque.T.tolist(), plant.orientation.T.tolist(),
                        result.measured_angular_velocity.T.tolist(),
                        plant.kinetic_energy.tolist(),
                        None if plant.rotor_speeds is None else plant.rotor_speeds.T.tolist())
            i = v.index
            gyro, accelerometer, magnetometer = result.variances(i)
            dropped = bool(result.imu_dropped[i])
            publish_state(out, rows[0][i], rows[1][i], rows[2][i], rows[3][i],
                          (rows[4][i], gyro), rows[5][i], imu=not dropped)
            if rows[6] is not None:
                publish_rotors(out, rows[6][i])
            if raw_active(out):
                sampling = True
                # A dropout silences the IMU: its raw topics too.
                if result.measured_specific_force is None or dropped:
                    continue
                if sensed is None:
                    sensed = (result.measured_specific_force.T.tolist(),
                              result.measured_magnetic_field.T.tolist())
                publish_raw(out, rows[4][i], gyro, sensed[0][i], accelerometer, sensed[1][i],
                            magnetometer)
        # The accelerometers and magnetometers are sampled only while someone reads them
        # (always in lockstep, whose offers carry them).
        self.fleet.sample_imu = sampling or lockstep is not None

    def _publish_diagnostics(self):
        fleet, p = self.fleet, self._params.shared
        achieved = self._rate.achieved(fleet.time_ns)
        self._rate.mark(fleet.time_ns)
        behind = self._pacer.behind(achieved)
        rejected = [sum(v.rejected.values()) for v in self.vehicles]
        worst = max(range(fleet.n), key=rejected.__getitem__)
        diverged = fleet.plant.diverged.nonzero()[0].tolist()
        incompatible = self._qos_peers.check()
        faults = self._faults()
        if diverged:
            level = DiagnosticStatus.ERROR
            message = (f'{len(diverged)} vehicle(s) diverged, held at their last finite state: '
                       + self._names(diverged))
        elif behind or incompatible or faults:
            level = DiagnosticStatus.WARN
            message = ', '.join(m for m, on in (('behind real time', behind),
                                                ('incompatible QoS peer', incompatible),
                                                ('fault: ' + ', '.join(faults), faults)) if on)
        else:
            level = DiagnosticStatus.OK
            message = 'paused' if self.paused else 'running'
        published = [v.index for v in self.vehicles if v.outputs.published()]
        values = {
            'vehicles': fleet.n,
            'steps': fleet.step_count,
            'simulated time (s)': fleet.time_ns / _NS,
            'real-time factor (achieved)': f'{achieved:.4g}',
            'real-time factor (target)': ('free run' if p.real_time_factor == 0.0
                                          else p.real_time_factor),
            'paused': self.paused,
            **self._pacer.status(),
            'rejected messages': sum(rejected),
            'most rejected': (f'{self.vehicles[worst].name} ({rejected[worst]})'
                              if rejected[worst] else 'none'),
            **{f'accepted {topic}': sum(v.accepted[topic] for v in self.vehicles)
               for topic in self.vehicles[0].accepted if topic != 'disturbance'},
            'accepted disturbance': sum(v.accepted['disturbance'] for v in self.vehicles),
            'saturated steps (all vehicles)': int(self.saturated_steps.sum()),
            'clamped steps (all vehicles)': int(self.clamped_steps.sum()),
            'diverged vehicles': len(diverged),
            **{f'model: {name}': text for name, text in p.models().items()},
            **{f'model: {name}': text for name, text in p.actuation_models().items()
               if not name.startswith('fault')},
            'faults': '; '.join(faults) or 'none',
            'vehicles publishing': (f'{len(published)}: ' + self._names(published)
                                    if published else 'none'),
            'incompatible QoS peers': '; '.join(incompatible) or 'none',
        }
        if self._lockstep is not None:
            failed = [i for i, t in enumerate(self._lockstep.timed_out) if t]
            values[f'runs failed ({fleet_lockstep.CONTROLLER_TIMEOUT})'] = (
                f'{len(failed)}: ' + self._names(failed) if failed else 'none')
            values['stale commands (lockstep)'] = sum(self._lockstep.stale)
        endpoints.publish_status(self, self._diagnostics_pub, 'fleet', level, message,
                                 p.frame_id, values)
        if self._lockstep is not None:
            self._lockstep.publish_statuses()

    def _log_status(self):
        r = self._last
        if r is None:
            return
        speed = (r.plant.angular_velocity ** 2).sum(axis=0) ** 0.5
        fastest = int(speed.argmax())
        self.get_logger().info(
            f't = {r.time_ns / _NS:.3f} s  {self.fleet.n} vehicles, fastest '
            f'{self.vehicles[fastest].name} |omega| = {speed[fastest]:.4f} rad/s'
            + ('  (paused)' if self.paused else ''))


def choose_dds_profile(environ, share_dir=None, cwd='.'):
    """
    Return the Fast DDS profile file fleet_sim should load, or None to leave DDS alone.

    None when the RMW is not Fast DDS, or when the user has a profile of their own (the
    variable is set, or a working-directory default file exists): theirs wins.
    """
    if environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    if FASTDDS_PROFILE_VARIABLE in environ or os.path.exists(
            os.path.join(cwd, FASTDDS_WORKING_DIRECTORY_FILE)):
        return None
    share_dir = share_dir or get_package_share_directory('quad_attitude_sim')
    return os.path.join(share_dir, 'config', DDS_PROFILE)


def main(args=None):
    """Run fleet_sim until Ctrl-C or SIGTERM; return the process exit status."""
    # Before rclpy.init: Fast DDS reads the variable when the first participant is made.
    profile = choose_dds_profile(os.environ)
    if profile is not None:
        os.environ[FASTDDS_PROFILE_VARIABLE] = profile
    return node_main.run(NODE_NAME, FleetSim, args=args)


if __name__ == '__main__':
    sys.exit(main())
