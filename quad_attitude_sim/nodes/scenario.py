"""
The scenario node: publishes torque_cmd and disturbance from profiles over time.

Each of the two topics gets a profile from :mod:`.profiles`, chosen by
parameters under the topic's name (``torque_cmd.profile``,
``torque_cmd.amplitude``, ..., ``disturbance.profile``, ...). Every 1 / rate s of
the node's clock (ROS time, so with ``use_sim_time:=true`` it follows
``/clock``) it publishes each profile's value at t, the time since it started.
It starts once each topic has ``wait_for_subscribers`` subscribers (so the
first command is not lost to discovery), and after ``duration`` s it publishes
a zero torque and a zero wrench and ends by itself, exit status 0. Ctrl-C and
SIGTERM end it the same way, zeros first, so no disturbance is left held in
the simulator. A bad parameter ends it at start-up with one line naming the
parameter, its value and the rule, and a non-zero exit status.
"""

from dataclasses import dataclass
import math
from numbers import Integral, Real
import sys

from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.node import Node
from rclpy.task import Future

from . import node_main
from .attitude_sim import QOS
from .node_main import StartupError
from ..core import profiles
from ..core.params import ParameterError

__all__ = ['CHANNELS', 'Scenario', 'ScenarioConfig', 'configure', 'flatten', 'main',
           'parameter_values', 'read_params_file']

NODE_NAME = 'scenario'

# Topic -> the profile it runs unless told otherwise: the study's time series.
CHANNELS = {'torque_cmd': 'sinusoid', 'disturbance': 'zero'}
RATE_MAX = 1000.0   # Hz; an rclpy timer manages about 6.7 kHz at most
SETTINGS = {
    'rate': 100.0,
    'duration': 10.0,
    'frame_id': 'base_link',
    'wait_for_subscribers': 1,
}
# Parameters every rclpy node declares by itself.
_BUILTIN = ('use_sim_time', 'start_type_description_service')
# Seconds to wait for subscribers to acknowledge the final zeros.
FLUSH_TIMEOUT_S = 1.0


@dataclass(frozen=True)
class ScenarioConfig:
    """
    A validated scenario.

    torque_cmd, disturbance: :class:`~.profiles.Profile` (N m over s); rate in
    Hz; duration in s (0.0: until stopped); frame_id stamped on every message;
    wait_for_subscribers: subscribers each topic needs before t = 0.
    """

    torque_cmd: profiles.Profile
    disturbance: profiles.Profile
    rate: float
    duration: float
    frame_id: str
    wait_for_subscribers: int


def _is_number(value):
    return isinstance(value, Real) and not isinstance(value, bool)


def configure(values):
    """
    Validate flat parameter values by name and return a :class:`ScenarioConfig`.

    Names are ``rate``, ``duration``, ``frame_id``, ``wait_for_subscribers``
    and ``<topic>.profile`` / ``<topic>.<value>`` for topic in torque_cmd and
    disturbance; missing ones take their defaults. Raises
    :class:`~.params.ParameterError` naming the first bad parameter.
    """
    blocks = {topic: {'profile': kind} for topic, kind in CHANNELS.items()}
    settings = dict(SETTINGS)
    for name, value in values.items():
        topic, _, key = name.partition('.')
        if key and topic in blocks:
            blocks[topic][key] = value
        elif name in settings:
            settings[name] = value
        else:
            raise ParameterError(name, value, 'unknown parameter; known: ' + ', '.join(
                list(SETTINGS) + [f'{t}.profile, {t}.<value>' for t in CHANNELS]))
    made = {topic: profiles.from_dict(block, prefix=f'{topic}.')
            for topic, block in blocks.items()}
    rate = settings['rate']
    if not (_is_number(rate) and math.isfinite(rate) and 0.0 < rate <= RATE_MAX):
        raise ParameterError('rate', rate, f'must be a number, finite, > 0 and <= {RATE_MAX:g} '
                             '(Hz)')
    duration = settings['duration']
    if not (_is_number(duration) and math.isfinite(duration) and duration >= 0.0):
        raise ParameterError('duration', duration,
                             'must be a number, finite and >= 0 (s; 0.0 runs until stopped)')
    if not isinstance(settings['frame_id'], str):
        raise ParameterError('frame_id', settings['frame_id'], 'must be a string')
    count = settings['wait_for_subscribers']
    if not (isinstance(count, Integral) and not isinstance(count, bool) and count >= 0):
        raise ParameterError('wait_for_subscribers', count, 'must be an integer >= 0')
    return ScenarioConfig(made['torque_cmd'], made['disturbance'], float(rate),
                          float(duration), settings['frame_id'], int(count))


def parameter_values(config):
    """Return every parameter of a config by name, as the node declares them."""
    out = {name: getattr(config, name) for name in SETTINGS}
    for topic in CHANNELS:
        for key, value in getattr(config, topic).as_dict().items():
            out[f'{topic}.{key}'] = value
    return out


def flatten(mapping, prefix=''):
    """Return nested YAML parameters ({'a': {'b': 1}}) as dotted names ({'a.b': 1})."""
    out = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            out.update(flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def read_params_file(path, **overrides):
    """
    Return the :class:`ScenarioConfig` of a ``--params-file`` style YAML file.

    The file's ``scenario: ros__parameters:`` section (or ``/**:``) is read;
    overrides (flat names) replace its values, as ``-p`` does on the command
    line.
    """
    import yaml
    with open(path) as f:
        document = yaml.safe_load(f) or {}
    section = {}
    for node in (NODE_NAME, '/' + NODE_NAME, '/**'):
        block = document.get(node) if isinstance(document, dict) else None
        if isinstance(block, dict) and isinstance(block.get('ros__parameters'), dict):
            section = block['ros__parameters']
            break
    values = flatten(section)
    values.update(overrides)
    return configure(values)


def _set(vector, values):
    vector.x, vector.y, vector.z = values


class Scenario(Node):
    """Publish torque_cmd and disturbance from their profiles, in the node's clock."""

    def __init__(self, **node_kwargs):
        # Overrides are declared as given, so every name can be checked: a typo is an
        # error rather than a silently ignored value.
        super().__init__(NODE_NAME, automatically_declare_parameters_from_overrides=True,
                         **node_kwargs)
        given = {name: self.get_parameter(name).value
                 for name in self.list_parameters([], 0).names
                 if name not in _BUILTIN and not name.startswith('qos_overrides.')}
        try:
            self.config = configure(given)
        except ParameterError as error:
            self.destroy_node()
            raise StartupError(str(error)) from None
        for name, value in parameter_values(self.config).items():
            if not self.has_parameter(name):
                self.declare_parameter(name, value)
        self.add_on_set_parameters_callback(self._refuse_changes)

        c = self.config
        self._torque_pub = self.create_publisher(Vector3Stamped, 'torque_cmd', QOS)
        self._disturbance_pub = self.create_publisher(WrenchStamped, 'disturbance', QOS)
        self._torque_msg = Vector3Stamped()
        self._disturbance_msg = WrenchStamped()
        self._torque_msg.header.frame_id = c.frame_id
        self._disturbance_msg.header.frame_id = c.frame_id
        self.start_ns = None
        self.finished = Future()
        self._timer = self.create_timer(1.0 / c.rate, self._tick)
        self.get_logger().info(
            f'torque_cmd: {c.torque_cmd.describe()}; disturbance: {c.disturbance.describe()}; '
            f'{c.rate:g} Hz for ' + (f'{c.duration:g} s' if c.duration else 'until stopped'))
        if c.wait_for_subscribers:
            self.get_logger().info(
                f'waiting for {c.wait_for_subscribers} subscriber(s) on torque_cmd and '
                'disturbance')

    def _refuse_changes(self, parameters):
        return SetParametersResult(
            successful=False, reason='scenario parameters are read at start-up only')

    def _ready(self, now_ns):
        if now_ns <= 0:
            return False   # simulated time and no /clock yet
        need = self.config.wait_for_subscribers
        return (self._torque_pub.get_subscription_count() >= need
                and self._disturbance_pub.get_subscription_count() >= need)

    def _tick(self):
        now = self.get_clock().now()
        if self.start_ns is None:
            if not self._ready(now.nanoseconds):
                return
            self.start_ns = now.nanoseconds
            self.get_logger().info('started')
        t = (now.nanoseconds - self.start_ns) * 1e-9
        if self.config.duration and t >= self.config.duration:
            self.stop()
            self.get_logger().info(f'done after {t:.3f} s; published zero torque and wrench')
            return
        self._publish(now.to_msg(), self.config.torque_cmd(t), self.config.disturbance(t))

    def _publish(self, stamp, torque, disturbance):
        self._torque_msg.header.stamp = stamp
        _set(self._torque_msg.vector, torque)
        self._torque_pub.publish(self._torque_msg)
        self._disturbance_msg.header.stamp = stamp
        _set(self._disturbance_msg.wrench.torque, disturbance)
        self._disturbance_pub.publish(self._disturbance_msg)

    def stop(self):
        """Publish a zero torque and a zero wrench, stop the timer, and mark finished."""
        self._timer.cancel()
        zero = (0.0, 0.0, 0.0)
        self._publish(self.get_clock().now().to_msg(), zero, zero)
        if not self.finished.done():
            self.finished.set_result(True)

    def flush(self, timeout_s=FLUSH_TIMEOUT_S):
        """Wait (at most timeout_s) for every subscriber to acknowledge what was sent."""
        from rclpy.duration import Duration
        timeout = Duration(nanoseconds=int(timeout_s * 1e9))
        return (self._torque_pub.wait_for_all_acked(timeout)
                and self._disturbance_pub.wait_for_all_acked(timeout))


def _spin(node):
    rclpy.spin_until_future_complete(node, node.finished)
    node.flush()


def _say_goodbye(node):
    # Ctrl-C or SIGTERM: the zeros still go out before the process ends.
    node.stop()
    node.flush()


def main(args=None):
    """Run the scenario until its duration ends, Ctrl-C or SIGTERM; return the exit status."""
    return node_main.run(NODE_NAME, Scenario, spin=_spin, on_interrupt=_say_goodbye, args=args)


if __name__ == '__main__':
    sys.exit(main())
