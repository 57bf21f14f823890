"""
The attitude_sim node: the rclpy shell around :class:`~.simulator.Simulator`.

Callbacks only check and store inputs; stepping advances the simulator by
whole steps and publishes every topic of a step from that one step result. No
physics is computed here. Outputs are published lazily (only while subscribed,
:class:`~.endpoints.LazyOutputs`); /clock and /diagnostics always. The IMU's raw
topics (REP 145) are ``imu/data_raw`` (sensor_msgs/Imu: the gyro and the
accelerometer, no orientation) and ``imu/mag`` (sensor_msgs/MagneticField, T), in
the frame ``imu_frame_id``; ``imu`` keeps the true attitude with the gyro's rates.

With ``actuation: motors`` the input is ``motor_cmd`` (sensor_msgs/JointState: 4 rotor
speeds in ``velocity``, rad/s, rotors 1 to 4 or named rotor_1 ... rotor_4) in place of
torque_cmd, and ``rotor_speeds`` (JointState) is an output. Faults are parameters
(motor_efficiency, gyro_stuck_axes, imu_dropout): on diagnostics while active, back to
healthy on ``~/reset``.
"""

import sys

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TransformStamped, Vector3Stamped, WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import SetBool, Trigger

from . import endpoints, node_main, pacing, parameters
from .faults import active_faults, clear_faults, fault_values
from .inputs import declare_inputs, InputChannels
from .node_main import StartupError  # noqa: F401 part of this module's interface
from .outputs import (make_outputs, publish_raw, publish_rotors, publish_sensors, publish_state,
                      raw_active, sensor_outputs)
from .qos import QOS
from ..sim import params as sim_params
from ..sim.simulator import Simulator

try:
    from tf2_msgs.msg import TFMessage
    TF_UNAVAILABLE = None
except ImportError as error:
    # The wheels-only set-up has no tf2_msgs; pose carries the same attitude.
    TFMessage, TF_UNAVAILABLE = None, str(error)

NODE_NAME = 'attitude_sim'

# Seconds between repeats of the same rejection warning.
WARN_THROTTLE_S = 1.0
# Wall seconds between status lines and between diagnostics.
STATUS_PERIOD_S = 1.0
DIAGNOSTICS_PERIOD_S = 1.0
# How steps are timed (shared with fleet_sim): see pacing.
FREE_RUN_SLICE_NS = pacing.FREE_RUN_SLICE_NS

_STEADY = ClockType.STEADY_TIME
_NS = 1_000_000_000
_REJECTION_KINDS = tuple(f'{topic}.{why}' for topic in ('torque_cmd', 'disturbance')
                         for why in ('non_finite', 'frame_id'))
# With actuation motors: motor_cmd's in place of torque_cmd's.
MOTOR_REJECTION_KINDS = tuple(f'motor_cmd.{why}' for why in (
    'length', 'non_finite', 'negative', 'names', 'frame_id'))
_MOTOR_KINDS = MOTOR_REJECTION_KINDS + tuple(k for k in _REJECTION_KINDS
                                             if k.startswith('disturbance.'))


def _vector(v):
    return (v.x, v.y, v.z)


class Counters:
    """What the simulator did since start, for diagnostics; plain integers."""

    def __init__(self, motors=False):
        self.saturated_steps = 0
        self.clamped_steps = 0
        self.diverged_at = None      # (step, simulated s) when the state first went bad
        self.rejected = dict.fromkeys(_MOTOR_KINDS if motors else _REJECTION_KINDS, 0)
        self.accepted = {'motor_cmd' if motors else 'torque_cmd': 0, 'disturbance': 0}
        self.stale_commands = 0      # lockstep handshake: torque_cmd answering no offered state


class AttitudeSim(Node):
    """Simulate a rigid body's attitude from torque commands over ROS topics."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        try:
            self._params = parameters.declare(self, sim_params.PARAMETERS, sim_params.validate)
            sim_side = declare_inputs(self)
            parameters.check_overrides(self)
        except StartupError:
            self.destroy_node()
            raise
        p = self._params
        self.simulator = Simulator(p)
        self.counters = Counters(p.motors)
        self.paused = False
        self._last = None
        self._last_stamp_ns = None
        self._force_warned = False
        self._divergence_logged = False
        self._steady = Clock(clock_type=_STEADY)
        self._rate = pacing.RateMeter(0)

        self._parameter_sets = parameters.RuntimeSets(self, lambda: self._params,
                                                      self._apply_parameters)
        # Lockstep handshake: the state awaiting a command, the stamp it was published
        # with (None until it was), and whether its answer came in while paused.
        self._handshake = p.lockstep and p.lockstep_handshake
        self._offered = self.simulator.current_result()
        self._awaited_ns = None
        self._answered_while_paused = False

        self._header = Header(frame_id=p.frame_id)
        # Messages in the fixed frame share the body messages' stamp object: one write a step.
        self._world_header = Header(frame_id=p.world_frame_id)
        self._world_header.stamp = self._header.stamp
        self._imu_header = Header(frame_id=p.imu_frame)
        self._imu_header.stamp = self._header.stamp
        self._last_tf_ns = None
        # Every entry of _make_outputs' dict is published lazily.
        self._outputs = endpoints.LazyOutputs(self._make_outputs())
        # The setpoint and disturbance profiles the simulator's side evaluates itself.
        self._inputs = InputChannels(
            self, sim_side, '', p.world_frame_id, events=PublisherEventCallbacks(
                matched=self._on_imu_matched) if self._handshake else None)
        self._clock_pub = endpoints.create_publisher(self, ClockMsg, '/clock', QOS) \
            if p.publish_clock else None
        self._diagnostics_pub = endpoints.create_publisher(
            self, DiagnosticArray, '/diagnostics', QOS)
        command = (endpoints.create_subscription(
            self, JointState, 'motor_cmd', self._on_motor_cmd, QOS) if p.motors
            else endpoints.create_subscription(
                self, Vector3Stamped, 'torque_cmd', self._on_torque_cmd, QOS))
        inputs = [
            command,
            endpoints.create_subscription(
                self, WrenchStamped, 'disturbance', self._on_disturbance, QOS)]
        self._qos_peers = endpoints.QosPeers(
            self, [*self._outputs.publishers(), self._diagnostics_pub] +
            ([self._clock_pub] if self._clock_pub else []), inputs)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/pause', self._on_pause)

        self._anchor_time()
        self._pacer = pacing.Pacer(self, self._advance, lambda: self.simulator.step_count)
        self._schedule()
        self._mark_diagnostics()
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=self._steady)
        self.create_timer(STATUS_PERIOD_S, self._log_status, clock=self._steady)
        mode = 'lockstep with handshake' if self._handshake else 'lockstep' if p.lockstep else (
            'free run' if p.real_time_factor == 0.0 else f'real-time factor {p.real_time_factor}')
        self.get_logger().info(
            f'RK4 step {p.step_size} s ({mode}); inertia {list(p.inertia)} kg m^2, max_torque '
            f'{list(p.max_torque)} N m, max_angular_velocity {list(p.max_angular_velocity)} rad/s')
        models = p.models()
        if models != sim_params.defaults().models():
            self.get_logger().info(
                'fidelity models: ' + '; '.join(f'{k}: {v}' for k, v in models.items()))
        sensing = p.sensing()
        if sensing != sim_params.defaults().sensing():
            self.get_logger().info(
                'IMU models: ' + '; '.join(f'{k}: {v}' for k, v in sensing.items()))
        self.simulator.sample_imu = self._handshake
        if p.motors:
            self.get_logger().info(f'actuation: {p.actuation_models()["actuation"]}; '
                                   'input motor_cmd (sensor_msgs/JointState, rad/s)')
        if sim_side.on:
            self.get_logger().info('profiles at every step: ' + sim_side.describe())
        if TFMessage is None:
            self.get_logger().info(
                f'/tf off: tf2_msgs cannot be imported ({TF_UNAVAILABLE}); the attitude is on '
                f'pose ({p.world_frame_id} -> {p.frame_id}); a ROS 2 install with tf2_msgs '
                'turns /tf on')

    # Parameters -----------------------------------------------------------

    def _apply_parameters(self, old, new):
        # A whole validated set, accepted; the next step uses it.
        self._params = new
        self.simulator.params = new
        self._header.frame_id = new.frame_id
        self._world_header.frame_id = new.world_frame_id
        self._imu_header.frame_id = new.imu_frame
        if 'tf' in self._outputs:
            self._outputs['tf'][1].transforms[0].child_frame_id = new.frame_id
        if new.real_time_factor != old.real_time_factor:
            self._schedule()

    # Time and scheduling --------------------------------------------------

    def _anchor_time(self):
        """Fix the ROS time of simulated time zero (at start and at every reset)."""
        if self._params.publish_clock:
            # /clock restarts from zero, as Gazebo's reset does; stamps follow it.
            self._anchor_ns = 0
            self._publish_clock(Time())
        else:
            now = self.get_clock().now().nanoseconds
            # Never behind the last stamp, so stamps stay monotonic across a reset. The
            # handshake publishes the state at time zero too: a step later, so that its
            # stamp is new and an answer to a state from before the reset is stale.
            last = self._last_stamp_ns
            if last is not None and self._handshake:
                last += self._params.step_ns
            self._anchor_ns = now if last is None else max(now, last)

    def _schedule(self):
        """Create the step timer for the current mode, rate and pause state."""
        p = self._params
        self._pacer.schedule(p.step_ns, p.real_time_factor,
                             running=not (p.lockstep or self.paused))

    def _advance(self):
        """Take one step, count what it did, and publish it (every publish_decimation)."""
        result = self._step()
        # An imu dropout in the handshake: no state is offered, so no answer will come; the
        # plant steps on with the held command until the imu is back.
        while self._handshake and result.imu_dropped and not self.paused:
            self._publish(result)
            self._last = result
            result = self._step()
        if self._handshake:
            self._offer(result)
        elif result.step % self._params.publish_decimation == 0:
            self._publish(result)
        self._last = result

    def _step(self):
        """Take one step and count and report what it did; return its result."""
        disturbance = self._inputs.disturbance(self.simulator.time_ns)
        if disturbance is not None:
            self.simulator.apply_disturbance(disturbance)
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
        return result

    # Lockstep handshake ---------------------------------------------------

    def _offer(self, result=None):
        """Publish the state that awaits a command (result, or the one offered before)."""
        if result is not None:
            self._offered = result
        self._awaited_ns = self._publish(self._offered)

    def _on_imu_matched(self, info):
        # A new reader of imu may be the controller: offer it the awaited state (again;
        # a controller answers a repeated stamp with the same command, and the sim takes
        # only the first answer to a stamp).
        if info.current_count_change > 0 and not self.paused:
            self._offer()

    def _answers_offer(self, msg):
        """Return True when a torque_cmd carries the stamp of the state awaiting it."""
        stamp = msg.header.stamp
        if stamp.sec * _NS + stamp.nanosec == self._awaited_ns:
            return True
        self.counters.stale_commands += 1
        self.get_logger().warning(
            'ignored a torque_cmd that answers no state awaiting a command (stamp '
            f'{stamp.sec}.{stamp.nanosec:09d}); {self.counters.stale_commands} so far',
            throttle_duration_sec=WARN_THROTTLE_S)
        return False

    # Inputs ---------------------------------------------------------------

    def _check(self, topic, msg, values):
        """Return True when msg may be used; otherwise count and warn (throttled)."""
        problem = endpoints.input_problem(msg, values, self._params.frame_id)
        if problem is None:
            return True
        kind, why = problem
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
        if self._handshake and not self._answers_offer(msg):
            return
        self.counters.accepted['torque_cmd'] += 1
        self.simulator.command_torque(torque)
        if self._params.lockstep and not self.paused:
            self._advance()
        elif self._handshake:
            self._answered_while_paused = True

    def _on_motor_cmd(self, msg):
        speeds, problem = endpoints.motor_speeds(msg)
        if problem is not None:
            self._reject_motor_cmd(*problem)
            return
        if not self._check('motor_cmd', msg, speeds):
            return
        if self._handshake and not self._answers_offer(msg):
            return
        self.counters.accepted['motor_cmd'] += 1
        self.simulator.command_motors(speeds)
        if self._params.lockstep and not self.paused:
            self._advance()
        elif self._handshake:
            self._answered_while_paused = True

    def _reject_motor_cmd(self, kind, why):
        rejected = self.counters.rejected
        rejected[f'motor_cmd.{kind}'] += 1
        self.get_logger().warning(
            f'rejected motor_cmd message: {why}; state and held input unchanged '
            f'({sum(rejected.values())} rejected so far)',
            throttle_duration_sec=WARN_THROTTLE_S)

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
        cleared = clear_faults(self, self._params)
        self.simulator.reset()
        self._sensor_sent.clear()
        self._divergence_logged = False
        self._anchor_time()
        self._mark_diagnostics()
        if self._pacer.scheduled:
            self._schedule()
        if self._handshake:
            self._answered_while_paused = False
            self._offered = self.simulator.current_result()
            self._awaited_ns = None
            if not self.paused:
                self._offer()
        response.success = True
        response.message = (
            f'reset to omega {list(self._params.initial_angular_velocity)} rad/s, orientation '
            f'{list(self.simulator.orientation)}, t = 0' +
            (f'; faults cleared: {", ".join(cleared)}' if cleared else ''))
        return response

    def _on_pause(self, request, response):
        if request.data != self.paused:
            self.paused = request.data
            self._schedule()
            if self._handshake and not self.paused:
                # The loop goes on: with the answer that came in while paused, or by
                # offering the awaited state again.
                if self._answered_while_paused:
                    self._answered_while_paused = False
                    self._advance()
                else:
                    self._offer()
        response.success = True
        response.message = f'{"paused" if self.paused else "running"} at t = ' \
            f'{self.simulator.time_ns / _NS} s'
        return response

    # Output ---------------------------------------------------------------

    def _make_outputs(self):
        """Create the publishers and reusable messages: one body header, one fixed-frame."""
        # The handshake's one QoS event handler, on imu and the raw IMU topics: a new
        # reader of any is offered the awaited state (the publisher's matched count, which
        # refresh() reads, counts it by the time the event is handled).
        events = (PublisherEventCallbacks(matched=self._on_imu_matched) if self._handshake
                  else None)
        outputs = make_outputs(self, '', self._header, self._world_header, self._imu_header,
                               imu_events=events, motors=self._params.motors)
        # The sensors of their own that are on at start (their switch is read-only).
        sensors = sensor_outputs(self, '', self._params)
        self._sensor_names, self._sensor_sent = tuple(sensors), {}
        outputs.update(sensors)
        if TFMessage is not None:
            # /tf is global, as TF listeners expect; one transform world -> body, no offset.
            transform = TransformStamped(child_frame_id=self._params.frame_id)
            transform.header = self._world_header
            outputs['tf'] = (endpoints.create_publisher(self, TFMessage, '/tf', QOS),
                             TFMessage(transforms=[transform]))
        return outputs

    def _publish_clock(self, stamp):
        if self._clock_pub is not None:
            self._clock_pub.publish(ClockMsg(clock=stamp))

    def _publish(self, result):
        """Publish every output topic of one step result; return its stamp in ns."""
        stamp_ns = self._anchor_ns + result.time_ns
        stamp = self._header.stamp
        stamp.sec, stamp.nanosec = divmod(stamp_ns, _NS)
        self._last_stamp_ns = stamp_ns
        self._publish_clock(stamp)
        # Before the state: a controller answers the state only once it holds this.
        self._inputs.publish_setpoint(stamp, result.time_ns)
        out = self._outputs
        # A subscription matched by now gets this step; the unsubscribed are not even filled.
        out.refresh()
        publish_state(out, result.angular_velocity, result.angular_acceleration,
                      result.applied_torque, result.orientation,
                      (result.measured_angular_velocity, result.gyro_variance),
                      result.kinetic_energy, imu=not result.imu_dropped)
        if not result.imu_dropped:
            # A dropout silences the IMU: its raw topics too.
            publish_raw(out, result.measured_angular_velocity, result.gyro_variance,
                        result.measured_specific_force, result.accelerometer_variance,
                        result.measured_magnetic_field, result.magnetometer_variance)
        # The accelerometer and magnetometer are sampled for the next step only while
        # someone reads them (always in the handshake, whose offers must carry them).
        self.simulator.sample_imu = self._handshake or raw_active(out)
        if result.rotor_speeds:
            publish_rotors(out, result.rotor_speeds)
        if self._sensor_names:
            publish_sensors(out, self._sensor_names, result.readings, self._anchor_ns,
                            self._sensor_sent)
        tf_output = out.outputs.get('tf')
        if tf_output is not None:
            pub, tf = tf_output
            # Only transforms sent count against tf_rate: after a spell without listeners,
            # the first new one gets a transform at once.
            if pub.active and self._tf_due(stamp_ns):
                r = tf.transforms[0].transform.rotation
                r.x, r.y, r.z, r.w = result.orientation
                pub.send(tf)
        return stamp_ns

    def _tf_due(self, stamp_ns):
        """Return True when /tf may go out at stamp_ns: 1/tf_rate s of simulated time passed."""
        rate = self._params.tf_rate
        last = self._last_tf_ns
        # A stamp before the last one is a reset with publish_clock: start afresh.
        if rate == 0.0 or (last is not None and 0 <= stamp_ns - last < _NS / rate):
            return False
        self._last_tf_ns = stamp_ns
        return True

    def _mark_diagnostics(self):
        # What the next diagnostics period is measured from.
        c = self.counters
        self._rate.mark(self.simulator.time_ns)
        self._diagnostics_mark = (c.saturated_steps, c.clamped_steps)

    def _publish_diagnostics(self):
        mark_saturated, mark_clamped = self._diagnostics_mark
        p, c = self._params, self.counters
        achieved = self._rate.achieved(self.simulator.time_ns)
        self._mark_diagnostics()
        behind = self._pacer.behind(achieved)
        saturating = c.saturated_steps > mark_saturated
        clamping = c.clamped_steps > mark_clamped
        incompatible = self._qos_peers.check()
        faults = active_faults(p, self.simulator)

        if c.diverged_at is not None:
            level = DiagnosticStatus.ERROR
            step, t = c.diverged_at
            message = (f'state went non-finite at step {step} (t = {t} s)' +
                       ('; holding the last finite state' if self.simulator.diverged
                        else '; reset since'))
        elif saturating or clamping or behind or incompatible or faults:
            level = DiagnosticStatus.WARN
            message = ', '.join(m for m, on in (
                ('saturating motors' if p.motors else 'saturating torque', saturating),
                ('clamping rates', clamping), ('behind real time', behind),
                ('incompatible QoS peer', incompatible),
                ('fault: ' + ', '.join(faults), faults)) if on)
        else:
            level = DiagnosticStatus.OK
            message = 'paused' if self.paused else 'running'
        drift = self.simulator.last_drift
        age = self.simulator.command_age_ns()
        values = {
            'steps': self.simulator.step_count,
            'simulated time (s)': self.simulator.time_ns / _NS,
            'real-time factor (achieved)': f'{achieved:.4g}',
            'real-time factor (target)': ('lockstep' if p.lockstep else
                                          'free run' if p.real_time_factor == 0.0 else
                                          p.real_time_factor),
            'paused': self.paused,
            **self._pacer.status(),
            'saturated steps': c.saturated_steps,
            'clamped steps': c.clamped_steps,
            **{f'accepted {topic}': n for topic, n in c.accepted.items()},
            **({'stale torque_cmd (handshake)': c.stale_commands} if self._handshake else {}),
            **{f'rejected {kind}': n for kind, n in c.rejected.items()},
            'command age (s)': 'none held' if age is None else age / _NS,
            'kinetic energy drift (relative)': 'n/a' if drift is None else f'{drift[0]:.3e}',
            'momentum drift (relative)': 'n/a' if drift is None else f'{drift[1]:.3e}',
            **{f'model: {name}': text for name, text in p.models().items()},
            **{f'model: {name}': text for name, text in p.sensing().items()},
            # As of the last published step; /clock and /diagnostics always go out.
            'published outputs': ', '.join(self._outputs.published()) or 'none',
            'incompatible QoS peers': '; '.join(incompatible) or 'none',
        }
        if p.actuator_time_constant > 0.0:
            values['actuator torque (N m)'] = list(self.simulator.actuator_torque)
        values.update(fault_values(p, self.simulator))
        if p.gyro_active:
            values['gyro bias (rad/s)'] = list(self.simulator.gyro_bias)
        if p.accelerometer_active:
            values['accelerometer bias (m/s^2)'] = list(self.simulator.accelerometer_bias)
        endpoints.publish_status(self, self._diagnostics_pub, 'simulation', level, message,
                                 p.frame_id, values)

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
