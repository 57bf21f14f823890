"""
The attitude_sim node: the rclpy shell around :class:`~.simulator.Simulator`.

Callbacks only check and store inputs; stepping advances the simulator by
whole steps and publishes every topic of a step from that one step result. No
physics is computed here. Outputs are published lazily (only while subscribed,
:class:`~.endpoints.LazyOutputs`); /clock and /diagnostics always.
"""

import math
import sys
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64, Header
from std_srvs.srv import SetBool, Trigger

from . import endpoints, node_main
from .node_main import StartupError
from ..core import params as sim_params
from ..core.simulator import Simulator

NODE_NAME = 'attitude_sim'

# One QoS for every topic, subscriptions and publishers alike.
QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                 depth=10)

# Seconds between repeats of the same rejection warning.
WARN_THROTTLE_S = 1.0
# Wall seconds between status lines and between diagnostics.
STATUS_PERIOD_S = 1.0
DIAGNOSTICS_PERIOD_S = 1.0
# Free run: wall time spent stepping before yielding to the executor, so that
# subscriptions and services are served at least this often.
FREE_RUN_SLICE_NS = 1_000_000
# Paced run: steps a late tick may take to catch up with wall time; beyond that the
# simulation re-anchors and falls behind real time (reported in diagnostics).
MAX_CATCH_UP_STEPS = 16
# Achieved real-time factor below this fraction of the target counts as behind.
BEHIND_FRACTION = 0.9

_STEADY = ClockType.STEADY_TIME
_NS = 1_000_000_000
_REJECTION_KINDS = tuple(f'{topic}.{why}' for topic in ('torque_cmd', 'disturbance')
                         for why in ('non_finite', 'frame_id'))


def _descriptor(spec):
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.bounds is not None:
        low, high = spec.bounds
        if isinstance(spec.default, int):
            descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
        else:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    return descriptor


def _type_name(default):
    if isinstance(default, bool):
        return 'bool (true or false)'
    if isinstance(default, float):
        return 'double (write 1.0, not 1)'
    if isinstance(default, int):
        return 'integer'
    if isinstance(default, list):
        return f'list of {len(default)} doubles (write 1.0, not 1)'
    return 'string'


def _vector(v):
    return (v.x, v.y, v.z)


def _show(value):
    # Array parameters arrive as array('d', ...); print them as YAML would show them.
    return value if isinstance(value, (str, bool, int, float)) else list(value)


def _finite(values):
    return all(math.isfinite(x) for x in values)


class Counters:
    """What the simulator did since start, for diagnostics; plain integers."""

    def __init__(self):
        self.saturated_steps = 0
        self.clamped_steps = 0
        self.timer_overruns = 0
        self.catch_up_limit_hits = 0
        self.diverged_at = None      # (step, simulated s) when the state first went bad
        self.rejected = dict.fromkeys(_REJECTION_KINDS, 0)
        self.accepted = {'torque_cmd': 0, 'disturbance': 0}


class AttitudeSim(Node):
    """Simulate a rigid body's attitude from torque commands over ROS topics."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        try:
            self._params = self._declare_parameters()
        except StartupError:
            self.destroy_node()
            raise
        p = self._params
        self.simulator = Simulator(p)
        self.counters = Counters()
        self.paused = False
        self._last = None
        self._last_stamp_ns = None
        self._force_warned = False
        self._divergence_logged = False
        self._steady = Clock(clock_type=_STEADY)

        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

        self._header = Header(frame_id=p.frame_id)
        # Every entry of _make_outputs' dict is published lazily.
        self._outputs = endpoints.LazyOutputs(self._make_outputs())
        self._clock_pub = endpoints.create_publisher(self, ClockMsg, '/clock', QOS) \
            if p.publish_clock else None
        self._diagnostics_pub = endpoints.create_publisher(
            self, DiagnosticArray, '/diagnostics', QOS)
        inputs = [
            endpoints.create_subscription(
                self, Vector3Stamped, 'torque_cmd', self._on_torque_cmd, QOS),
            endpoints.create_subscription(
                self, WrenchStamped, 'disturbance', self._on_disturbance, QOS)]
        self._qos_peers = endpoints.QosPeers(
            self, [*self._outputs.publishers(), self._diagnostics_pub] +
            ([self._clock_pub] if self._clock_pub else []), inputs)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/pause', self._on_pause)

        self._anchor_time()
        self._step_timer = None
        self._schedule()
        self._mark_diagnostics()
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=self._steady)
        self.create_timer(STATUS_PERIOD_S, self._log_status, clock=self._steady)
        mode = 'lockstep' if p.lockstep else (
            'free run' if p.real_time_factor == 0.0 else f'real-time factor {p.real_time_factor}')
        self.get_logger().info(
            f'RK4 step {p.step_size} s ({mode}); inertia {list(p.inertia)} kg m^2, max_torque '
            f'{list(p.max_torque)} N m, max_angular_velocity {list(p.max_angular_velocity)} rad/s')
        models = p.models()
        if models != sim_params.defaults().models():
            self.get_logger().info(
                'fidelity models: ' + '; '.join(f'{k}: {v}' for k, v in models.items()))

    # Parameters -----------------------------------------------------------

    def _declare_parameters(self):
        values = {}
        for spec in sim_params.PARAMETERS:
            try:
                values[spec.name] = self.declare_parameter(
                    spec.name, spec.default, _descriptor(spec)).value
            except InvalidParameterTypeException as error:
                raise StartupError(
                    f"parameter '{spec.name}' must be a {_type_name(spec.default)}: {error}"
                ) from None
            except (InvalidParameterValueException, ParameterException) as error:
                raise StartupError(
                    f"parameter '{spec.name}' is invalid: {error}. Rule: {spec.description}"
                ) from None
        try:
            return sim_params.validate(values)
        except sim_params.ParameterError as error:
            raise StartupError(str(error)) from None

    def _on_set_parameters(self, parameters):
        # Validate the whole set as it would be after the change; refuse it all or none.
        ours = {p.name: p.value for p in parameters if p.name != 'use_sim_time'}
        try:
            self._pending = self._params.with_changes(**ours)
        except sim_params.ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, parameters):
        # Called only after the whole set was accepted; the next step uses it.
        old, self._params = self._params, self._pending
        self.simulator.params = self._params
        self._header.frame_id = self._params.frame_id
        if self._params.real_time_factor != old.real_time_factor:
            self._schedule()
        self.get_logger().info(
            'parameters changed: ' + ', '.join(f'{p.name}={_show(p.value)}' for p in parameters))

    # Time and scheduling --------------------------------------------------

    def _anchor_time(self):
        """Fix the ROS time of simulated time zero (at start and at every reset)."""
        if self._params.publish_clock:
            # /clock restarts from zero, as Gazebo's reset does; stamps follow it.
            self._anchor_ns = 0
            self._publish_clock(Time())
        else:
            now = self.get_clock().now().nanoseconds
            # Never behind the last stamp, so stamps stay monotonic across a reset.
            self._anchor_ns = now if self._last_stamp_ns is None else max(
                now, self._last_stamp_ns)

    def _schedule(self):
        """Create the step timer for the current mode, rate and pause state."""
        if self._step_timer is not None:
            self.destroy_timer(self._step_timer)
            self._step_timer = None
        p = self._params
        if p.lockstep or self.paused:
            return
        period = 0.0 if p.real_time_factor == 0.0 else p.step_size / p.real_time_factor
        # Pacing counts steps from here: step n is due n periods after this instant.
        self._pace = (time.monotonic_ns(), self.simulator.step_count)
        self._last_tick_ns = None
        # Wall time, never ROS time: with use_sim_time the node must not wait for a
        # /clock that it publishes itself.
        self._step_timer = self.create_timer(period, self._on_step_timer, clock=self._steady)

    def _on_step_timer(self):
        p = self._params
        now = time.monotonic_ns()
        if p.real_time_factor == 0.0:
            deadline = now + FREE_RUN_SLICE_NS
            self._advance()
            while time.monotonic_ns() < deadline:
                self._advance()
            return
        period_ns = p.step_ns / p.real_time_factor
        if self._last_tick_ns is not None and now - self._last_tick_ns > 2 * period_ns:
            self.counters.timer_overruns += 1
        self._last_tick_ns = now
        start_ns, start_step = self._pace
        due = start_step + int((now - start_ns) // period_ns)
        steps = max(1, due - self.simulator.step_count)
        if steps > MAX_CATCH_UP_STEPS:
            self.counters.catch_up_limit_hits += 1
            steps = MAX_CATCH_UP_STEPS
            self._pace = (now, self.simulator.step_count + steps)
        for _ in range(steps):
            self._advance()

    def _advance(self):
        """Take one step, count what it did, and publish it (every publish_decimation)."""
        result = self.simulator.step()
        c = self.counters
        c.saturated_steps += result.saturated
        c.clamped_steps += result.clamped
        if result.command_expired:
            self.get_logger().warning(
                f'torque_cmd expired: none for {self._params.command_timeout} s of simulated '
                'time; torque back to zero')
        if result.diverged and not self._divergence_logged:
            self._divergence_logged = True
            if c.diverged_at is None:
                c.diverged_at = (result.step, result.time_ns / _NS)
            self.get_logger().error(
                f'state went non-finite at step {result.step} (t = {result.time_ns / _NS} s); '
                'holding the last finite state until ~/reset')
        if result.step % self._params.publish_decimation == 0:
            self._publish(result)
        self._last = result

    # Inputs ---------------------------------------------------------------

    def _frame_ok(self, frame_id):
        return frame_id == '' or frame_id == self._params.frame_id

    def _check(self, topic, msg, values):
        """Return True when msg may be used; otherwise count and warn (throttled)."""
        if not _finite(values):
            kind, why = 'non_finite', f'non-finite value in {values}'
        elif not self._frame_ok(msg.header.frame_id):
            kind, why = 'frame_id', (f"frame_id '{msg.header.frame_id[:64]}' is neither "
                                     f"'{self._params.frame_id}' nor empty")
        else:
            return True
        rejected = self.counters.rejected
        rejected[f'{topic}.{kind}'] += 1
        self.get_logger().warning(
            f'rejected {topic} message: {why}; state and held input unchanged '
            f'({sum(rejected.values())} rejected so far)',
            throttle_duration_sec=WARN_THROTTLE_S)
        return False

    @property
    def rejected(self):
        """Return rejected message counts by kind ('<topic>.non_finite', '<topic>.frame_id')."""
        return dict(self.counters.rejected)

    def _on_torque_cmd(self, msg):
        torque = _vector(msg.vector)
        if not self._check('torque_cmd', msg, torque):
            return
        self.counters.accepted['torque_cmd'] += 1
        self.simulator.command_torque(torque)
        if self._params.lockstep and not self.paused:
            self._advance()

    def _on_disturbance(self, msg):
        torque = _vector(msg.wrench.torque)
        force = _vector(msg.wrench.force)
        if not self._check('disturbance', msg, force + torque):
            return
        if any(force) and not self._force_warned:
            self._force_warned = True
            self.get_logger().warning(
                'disturbance force ignored: attitude only, the torque is applied')
        self.counters.accepted['disturbance'] += 1
        self.simulator.apply_disturbance(torque)

    # Services -------------------------------------------------------------

    def _on_reset(self, request, response):
        self.simulator.reset()
        self._divergence_logged = False
        self._anchor_time()
        self._mark_diagnostics()
        if self._step_timer is not None:
            self._schedule()
        response.success = True
        response.message = (
            f'reset to omega {list(self._params.initial_angular_velocity)} rad/s, orientation '
            f'{list(self.simulator.orientation)}, t = 0')
        return response

    def _on_pause(self, request, response):
        if request.data != self.paused:
            self.paused = request.data
            self._schedule()
        response.success = True
        response.message = f'{"paused" if self.paused else "running"} at t = ' \
            f'{self.simulator.time_ns / _NS} s'
        return response

    # Output ---------------------------------------------------------------

    def _make_outputs(self):
        """Create the publishers and their reusable messages, all sharing one header."""
        def stamped(msg_type, topic):
            msg = msg_type()
            msg.header = self._header
            return endpoints.create_publisher(self, msg_type, topic, QOS), msg

        outputs = {
            'angular_velocity': stamped(Vector3Stamped, 'angular_velocity'),
            'angular_acceleration': stamped(Vector3Stamped, 'angular_acceleration'),
            'applied_torque': stamped(Vector3Stamped, 'applied_torque'),
            'imu': stamped(Imu, 'imu'),
            'kinetic_energy': (endpoints.create_publisher(self, Float64, 'kinetic_energy', QOS),
                               Float64()),
        }
        imu = outputs['imu'][1]
        # REP 145: element 0 = -1 marks a quantity with no estimate; the ground-truth
        # orientation carries zero covariance, the rate its gyro's white-noise variance
        # (zero while the gyro model is off).
        imu.linear_acceleration_covariance[0] = -1.0
        self._gyro_variance = 0.0
        return outputs

    def _publish_clock(self, stamp):
        if self._clock_pub is not None:
            self._clock_pub.publish(ClockMsg(clock=stamp))

    def _publish(self, result):
        stamp_ns = self._anchor_ns + result.time_ns
        stamp = self._header.stamp
        stamp.sec, stamp.nanosec = divmod(stamp_ns, _NS)
        self._last_stamp_ns = stamp_ns
        self._publish_clock(stamp)
        out = self._outputs
        # A subscription matched by now gets this step; the unsubscribed are not even filled.
        out.refresh()
        for topic, vector in (('angular_velocity', result.angular_velocity),
                              ('angular_acceleration', result.angular_acceleration),
                              ('applied_torque', result.applied_torque)):
            pub, msg = out[topic]
            if pub.active:
                v = msg.vector
                v.x, v.y, v.z = vector
                pub.publish(msg)
        pub, imu = out['imu']
        if pub.active:
            o = imu.orientation
            o.x, o.y, o.z, o.w = result.orientation
            w = imu.angular_velocity
            # The gyro's reading (the truth while its model is off); angular_velocity is truth.
            w.x, w.y, w.z = result.measured_angular_velocity
            if result.gyro_variance != self._gyro_variance:
                self._gyro_variance = variance = result.gyro_variance
                covariance = imu.angular_velocity_covariance
                covariance[0] = covariance[4] = covariance[8] = variance
            pub.publish(imu)
        pub, energy = out['kinetic_energy']
        if pub.active:
            energy.data = result.kinetic_energy
            pub.publish(energy)

    def _mark_diagnostics(self):
        # What the next diagnostics period is measured from.
        c = self.counters
        self._diagnostics_mark = (time.monotonic_ns(), self.simulator.time_ns,
                                  c.saturated_steps, c.clamped_steps)

    def _publish_diagnostics(self):
        now = time.monotonic_ns()
        mark_ns, mark_sim_ns, mark_saturated, mark_clamped = self._diagnostics_mark
        sim_ns = self.simulator.time_ns
        p, c = self._params, self.counters
        self._mark_diagnostics()
        achieved = (sim_ns - mark_sim_ns) / _NS / max((now - mark_ns) / _NS, 1e-9)
        paced = not (p.lockstep or self.paused or p.real_time_factor == 0.0)
        behind = paced and achieved < BEHIND_FRACTION * p.real_time_factor
        saturating = c.saturated_steps > mark_saturated
        clamping = c.clamped_steps > mark_clamped
        incompatible = self._qos_peers.check()

        if c.diverged_at is not None:
            level = DiagnosticStatus.ERROR
            step, t = c.diverged_at
            message = (f'state went non-finite at step {step} (t = {t} s)' +
                       ('; holding the last finite state' if self.simulator.diverged
                        else '; reset since'))
        elif saturating or clamping or behind or incompatible:
            level = DiagnosticStatus.WARN
            message = ', '.join(m for m, on in (('saturating torque', saturating),
                                                ('clamping rates', clamping),
                                                ('behind real time', behind),
                                                ('incompatible QoS peer', incompatible)) if on)
        else:
            level = DiagnosticStatus.OK
            message = 'paused' if self.paused else 'running'
        drift = self.simulator.last_drift
        age = self.simulator.command_age_ns()
        values = {
            'steps': self.simulator.step_count,
            'simulated time (s)': sim_ns / _NS,
            'real-time factor (achieved)': f'{achieved:.4g}',
            'real-time factor (target)': ('lockstep' if p.lockstep else
                                          'free run' if p.real_time_factor == 0.0 else
                                          p.real_time_factor),
            'paused': self.paused,
            'timer overruns': c.timer_overruns,
            'catch-up limit hits': c.catch_up_limit_hits,
            'saturated steps': c.saturated_steps,
            'clamped steps': c.clamped_steps,
            **{f'accepted {topic}': n for topic, n in c.accepted.items()},
            **{f'rejected {kind}': n for kind, n in c.rejected.items()},
            'command age (s)': 'none held' if age is None else age / _NS,
            'kinetic energy drift (relative)': 'n/a' if drift is None else f'{drift[0]:.3e}',
            'momentum drift (relative)': 'n/a' if drift is None else f'{drift[1]:.3e}',
            **{f'model: {name}': text for name, text in p.models().items()},
            # As of the last published step; /clock and /diagnostics always go out.
            'published outputs': ', '.join(self._outputs.published()) or 'none',
            'incompatible QoS peers': '; '.join(incompatible) or 'none',
        }
        if p.actuator_time_constant > 0.0:
            values['actuator torque (N m)'] = list(self.simulator.actuator_torque)
        if p.gyro_active:
            values['gyro bias (rad/s)'] = list(self.simulator.gyro_bias)
        status = DiagnosticStatus(
            level=level, name=f'{self.get_fully_qualified_name()}: simulation',
            message=message, hardware_id=p.frame_id,
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(array)

    def _log_status(self):
        r = self._last
        if r is None:
            return
        wx, wy, wz = r.angular_velocity
        self.get_logger().info(
            f't = {r.time_ns / _NS:.3f} s  omega = [{wx:+.4f}, {wy:+.4f}, {wz:+.4f}] rad/s  '
            f'KE = {r.kinetic_energy:.6g} J' + ('  (paused)' if self.paused else ''))


def main(args=None):
    """Run attitude_sim until Ctrl-C or SIGTERM; return the process exit status."""
    return node_main.run(NODE_NAME, AttitudeSim, args=args)


if __name__ == '__main__':
    sys.exit(main())
