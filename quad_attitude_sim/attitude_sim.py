"""
The attitude_sim node: the rclpy shell around :class:`~.simulator.Simulator`.

Callbacks only check and store inputs; the step timer advances the simulator
by exactly one step and publishes every topic from that one step result. No
physics is computed here.
"""

import math
import sys

from geometry_msgs.msg import Vector3Stamped, WrenchStamped
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from . import params as sim_params
from .simulator import Simulator

NODE_NAME = 'attitude_sim'

# One QoS for every topic, subscriptions and publishers alike.
QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                 depth=10)

# Seconds between repeats of the same rejection warning.
WARN_THROTTLE_S = 1.0
# Wall seconds between status lines.
STATUS_PERIOD_S = 1.0


class StartupError(Exception):
    """A start-up problem the user must fix; printed as one line, not a traceback."""


def _descriptor(spec):
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.range is not None:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=spec.range[0], to_value=spec.range[1], step=0.0)]
    return descriptor


def _vector(v):
    return (v.x, v.y, v.z)


def _show(value):
    # Array parameters arrive as array('d', ...); print them as YAML would show them.
    return value if isinstance(value, (str, bool, int, float)) else list(value)


def _finite(values):
    return all(math.isfinite(x) for x in values)


class AttitudeSim(Node):
    """Simulate a rigid body's attitude rates from torque commands over ROS topics."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        try:
            self._params = self._declare_parameters()
        except StartupError:
            self.destroy_node()
            raise
        self.simulator = Simulator(self._params)
        # Rejected messages by kind: '<topic>.non_finite' and '<topic>.frame_id'.
        self.rejected = {f'{topic}.{why}': 0 for topic in ('torque_cmd', 'disturbance')
                         for why in ('non_finite', 'frame_id')}
        self._force_warned = False
        self._anchor_ns = self.get_clock().now().nanoseconds

        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

        self._omega_pub = self.create_publisher(Vector3Stamped, 'angular_velocity', QOS)
        self._energy_pub = self.create_publisher(Float64, 'kinetic_energy', QOS)
        self.create_subscription(Vector3Stamped, 'torque_cmd', self._on_torque_cmd, QOS)
        self.create_subscription(WrenchStamped, 'disturbance', self._on_disturbance, QOS)
        self._omega_msg = Vector3Stamped()
        self._energy_msg = Float64()
        self._last = None
        self._step_timer = self.create_timer(self._params.step_size, self._on_step_timer)
        self.create_timer(STATUS_PERIOD_S, self._log_status,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'stepping RK4 every {self._params.step_size} s; inertia {list(self._params.inertia)} '
            f'kg m^2, max_torque {list(self._params.max_torque)} N m, max_angular_velocity '
            f'{list(self._params.max_angular_velocity)} rad/s')

    # Parameters -----------------------------------------------------------

    def _declare_parameters(self):
        values = {}
        for spec in sim_params.PARAMETERS:
            try:
                values[spec.name] = self.declare_parameter(
                    spec.name, spec.default, _descriptor(spec)).value
            except InvalidParameterTypeException as error:
                kind = 'double' if isinstance(spec.default, float) else (
                    'list of 3 doubles' if isinstance(spec.default, list) else
                    type(spec.default).__name__)
                raise StartupError(
                    f"parameter '{spec.name}' must be a {kind}"
                    f"{' (write 1.0, not 1)' if 'double' in kind else ''}: {error}") from None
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
        try:
            self._pending = self._params.with_changes(
                **{p.name: p.value for p in parameters})
        except sim_params.ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, parameters):
        # Called only after the whole set was accepted; the next step uses it.
        self._params = self._pending
        self.simulator.params = self._params
        self.get_logger().info(
            'parameters changed: ' + ', '.join(f'{p.name}={_show(p.value)}' for p in parameters))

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
        key = f'{topic}.{kind}'
        self.rejected[key] += 1
        self.get_logger().warning(
            f'rejected {topic} message: {why}; state and held input unchanged '
            f'({sum(self.rejected.values())} rejected so far)',
            throttle_duration_sec=WARN_THROTTLE_S)
        return False

    def _on_torque_cmd(self, msg):
        torque = _vector(msg.vector)
        if self._check('torque_cmd', msg, torque):
            self.simulator.command_torque(torque)

    def _on_disturbance(self, msg):
        torque = _vector(msg.wrench.torque)
        force = _vector(msg.wrench.force)
        if not self._check('disturbance', msg, force + torque):
            return
        if any(force) and not self._force_warned:
            self._force_warned = True
            self.get_logger().warning(
                'disturbance force ignored: attitude only, the torque is applied')
        self.simulator.apply_disturbance(torque)

    # Stepping and output --------------------------------------------------

    def _on_step_timer(self):
        result = self.simulator.step()
        if result.command_expired:
            self.get_logger().warning(
                f'torque_cmd expired: none for {self._params.command_timeout} s of simulated '
                'time; torque back to zero')
        self._publish(result)

    def _publish(self, result):
        stamp_ns = self._anchor_ns + result.time_ns
        header = self._omega_msg.header
        header.stamp.sec, header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        header.frame_id = self._params.frame_id
        v = self._omega_msg.vector
        v.x, v.y, v.z = result.angular_velocity
        self._omega_pub.publish(self._omega_msg)
        self._energy_msg.data = result.kinetic_energy
        self._energy_pub.publish(self._energy_msg)
        self._last = result

    def _log_status(self):
        r = self._last
        if r is None:
            return
        wx, wy, wz = r.angular_velocity
        self.get_logger().info(
            f't = {r.time_ns / 1e9:.3f} s  omega = [{wx:+.4f}, {wy:+.4f}, {wz:+.4f}] rad/s  '
            f'KE = {r.kinetic_energy:.6g} J')


def main(args=None):
    """Run attitude_sim until Ctrl-C or SIGTERM; return the process exit status."""
    try:
        rclpy.init(args=args)
    except Exception as error:  # noqa: B902 rcl raises its own types for bad arguments
        print(f'{NODE_NAME}: cannot start: {error}'.splitlines()[0], file=sys.stderr)
        return 2
    node = None
    try:
        node = AttitudeSim()
        rclpy.spin(node)
    except StartupError as error:
        print(f'{NODE_NAME}: cannot start: {error}', file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
