"""
The scenario node: publishes torque_cmd, disturbance and attitude_setpoint from profiles.

Each topic gets a profile from :mod:`.profiles`, chosen by parameters under the
topic's name (``torque_cmd.profile``, ``torque_cmd.amplitude``, ...,
``disturbance.profile``, ..., ``attitude_setpoint.profile``, ...); the
profile ``off`` publishes nothing on that topic (attitude_setpoint's default,
so the study's time series is unchanged). Every 1 / rate s of
the node's clock (ROS time, so with ``use_sim_time:=true`` it follows
``/clock``) it publishes each profile's value at t, the time since it started.
It starts once each topic that is on has ``wait_for_subscribers`` subscribers
(so the first command is not lost to discovery), and after ``duration`` s it
publishes a zero torque and a zero wrench (on the torque topics that are on;
the attitude setpoint stays where it is) and ends by itself, exit status 0. Ctrl-C and
SIGTERM end it the same way, zeros first, so no disturbance is left held in
the simulator. A bad parameter ends it at start-up with one line naming the
parameter, its value and the rule, and a non-zero exit status.

Faults (:class:`~.profiles.FaultSchedule`, parameters ``faults.<fault>.times``,
``faults.motor_efficiency.motors``, ``faults.<fault>.values`` for the faults
motor_efficiency, gyro_stuck_axes and imu_dropout) are set at their times on the
parameters of the node ``faults.node`` (attitude_sim by default, in the scenario's
namespace) through its parameter services, each change once; the scenario waits for
those services before t = 0 and sets the faults back to healthy when it stops. The
same schedule replays offline in :func:`~..control.closed_loop.run_closed_loop`.
"""

from dataclasses import dataclass
import math
from numbers import Integral, Real
import sys

from geometry_msgs.msg import QuaternionStamped, Vector3Stamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.node import Node
from rclpy.task import Future

from . import node_main, parameters
from .node_main import StartupError
from .qos import QOS
from ..sim import profiles
from ..sim.params import node_section, ParameterError

__all__ = ['CHANNELS', 'Scenario', 'ScenarioConfig', 'configure', 'flatten', 'main',
           'parameter_values', 'read_params_file']

NODE_NAME = 'scenario'

# Topic -> the profile it runs unless told otherwise: the study's time series.
CHANNELS = {'torque_cmd': 'sinusoid', 'disturbance': 'zero', 'attitude_setpoint': 'off'}
# The profile kinds each topic takes (besides OFF).
CHANNEL_KINDS = {'torque_cmd': profiles.TORQUE_KINDS, 'disturbance': profiles.TORQUE_KINDS,
                 'attitude_setpoint': profiles.ATTITUDE_KINDS}
OFF = 'off'
RATE_MAX = 1000.0   # Hz; an rclpy timer manages about 6.7 kHz at most
SETTINGS = {
    'rate': 100.0,
    'duration': 10.0,
    'frame_id': 'base_link',
    'wait_for_subscribers': 1,
    'world_frame_id': 'world',
}
# The parameter block of the fault schedule, and the node whose parameters it sets.
FAULTS = 'faults'
FAULT_NODE = 'attitude_sim'
# Parameters every rclpy node declares by itself.
_BUILTIN = ('use_sim_time', 'start_type_description_service')
# What configure() takes, in words.
KNOWN_TEXT = ', '.join(list(SETTINGS) + [f'{t}.profile, {t}.<value>' for t in CHANNELS]
                       + ['faults.node, faults.<fault>.times, faults.<fault>.values, '
                          'faults.motor_efficiency.motors'])
# Seconds to wait for subscribers to acknowledge the final zeros.
FLUSH_TIMEOUT_S = 1.0


@dataclass(frozen=True)
class ScenarioConfig:
    """
    A validated scenario.

    torque_cmd, disturbance: :class:`~.profiles.Profile` (N m over s), or None
    when off; attitude_setpoint: an attitude profile (quaternion over s) or None
    (off); rate in Hz; duration in s (0.0: until stopped); frame_id stamped on
    the torque messages (the body frame); wait_for_subscribers: subscribers
    each topic needs before t = 0; world_frame_id stamped on attitude_setpoint
    (the frame the attitude is relative to).
    """

    torque_cmd: profiles.Profile
    disturbance: profiles.Profile
    rate: float
    duration: float
    frame_id: str
    wait_for_subscribers: int
    attitude_setpoint: profiles.Profile = None
    world_frame_id: str = 'world'
    faults: profiles.FaultSchedule = None     # None: no faults are set
    fault_node: str = 'attitude_sim'          # whose parameters the faults are

    def channels(self):
        """Return {topic: profile} of the topics that are on."""
        return {topic: getattr(self, topic) for topic in CHANNELS
                if getattr(self, topic) is not None}


def _is_number(value):
    return isinstance(value, Real) and not isinstance(value, bool)


def _known(name):
    """Return True when name is a setting, a topic's value or a fault's (as configure() reads)."""
    topic, _, key = name.partition('.')
    return name in SETTINGS or (bool(key) and (topic in CHANNELS or topic == FAULTS))


def configure(values):
    """
    Validate flat parameter values by name and return a :class:`ScenarioConfig`.

    Names are ``rate``, ``duration``, ``frame_id``, ``wait_for_subscribers``,
    ``world_frame_id`` and ``<topic>.profile`` / ``<topic>.<value>`` for topic
    in torque_cmd, disturbance and attitude_setpoint (``<topic>.profile: off``
    turns a topic off); missing ones take their defaults. Raises
    :class:`~.params.ParameterError` naming the first bad parameter.
    """
    blocks = {topic: {'profile': kind} for topic, kind in CHANNELS.items()}
    settings = dict(SETTINGS)
    faults, fault_node = {}, FAULT_NODE
    for name, value in values.items():
        topic, _, key = name.partition('.')
        if topic == FAULTS and key == 'node':
            fault_node = value
        elif topic == FAULTS and key:
            fault, _, field = key.partition('.')
            faults.setdefault(fault, {})[field] = value
        elif key and topic in blocks:
            blocks[topic][key] = value
        elif name in settings:
            settings[name] = value
        else:
            raise ParameterError(name, value, f'unknown parameter; known: {KNOWN_TEXT}')
    made = {}
    for topic, block in blocks.items():
        # YAML 1.1 (ROS parameter files, -p values) reads an unquoted off as false.
        if block['profile'] is False:
            block['profile'] = OFF
        if block['profile'] == OFF:
            extra = sorted(set(block) - {'profile'})
            if extra:
                raise ParameterError(f'{topic}.{extra[0]}', block[extra[0]],
                                     f"not a value of profile '{OFF}'; it takes no values")
            made[topic] = None
        else:
            made[topic] = profiles.from_dict(block, prefix=f'{topic}.',
                                             kinds=(OFF,) + CHANNEL_KINDS[topic])
    rate = settings['rate']
    if not (_is_number(rate) and math.isfinite(rate) and 0.0 < rate <= RATE_MAX):
        raise ParameterError('rate', rate, f'must be a number, finite, > 0 and <= {RATE_MAX:g} '
                             '(Hz)')
    duration = settings['duration']
    if not (_is_number(duration) and math.isfinite(duration) and duration >= 0.0):
        raise ParameterError('duration', duration,
                             'must be a number, finite and >= 0 (s; 0.0 runs until stopped)')
    for name in ('frame_id', 'world_frame_id'):
        if not isinstance(settings[name], str):
            raise ParameterError(name, settings[name], 'must be a string')
    count = settings['wait_for_subscribers']
    if not (isinstance(count, Integral) and not isinstance(count, bool) and count >= 0):
        raise ParameterError('wait_for_subscribers', count, 'must be an integer >= 0')
    schedule = profiles.FaultSchedule.from_dict(faults) if faults else None
    if not isinstance(fault_node, str) or not fault_node:
        raise ParameterError('faults.node', fault_node, 'must be a node name')
    return ScenarioConfig(made['torque_cmd'], made['disturbance'], float(rate),
                          float(duration), settings['frame_id'], int(count),
                          made['attitude_setpoint'], settings['world_frame_id'], schedule,
                          fault_node)


def parameter_values(config):
    """Return every parameter of a config by name, as the node declares them."""
    out = {name: getattr(config, name) for name in SETTINGS}
    for topic in CHANNELS:
        profile = getattr(config, topic)
        for key, value in (profile.as_dict() if profile is not None else
                           {'profile': OFF}).items():
            out[f'{topic}.{key}'] = value
    if config.faults is not None:
        out[f'{FAULTS}.node'] = config.fault_node
        out.update(flatten(config.faults.as_dict(), f'{FAULTS}.'))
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

    The file's ``scenario: ros__parameters:`` section (or ``/**/scenario:``, ``/**:``,
    see :func:`~..sim.params.node_section`) is read;
    overrides (flat names) replace its values, as ``-p`` does on the command
    line.
    """
    import yaml
    with open(path) as f:
        document = yaml.safe_load(f) or {}
    section = node_section(document, NODE_NAME) or {}
    values = flatten(section)
    values.update(overrides)
    return configure(values)


def _set(vector, values):
    vector.x, vector.y, vector.z = values


def _set_torque(msg, values):
    _set(msg.vector, values)


def _set_wrench(msg, values):
    _set(msg.wrench.torque, values)


def _set_quaternion(msg, values):
    q = msg.quaternion
    q.x, q.y, q.z, q.w = values


# Topic -> (message type, how a profile's value goes into it, zero it sends when stopping).
_MESSAGES = {
    'torque_cmd': (Vector3Stamped, _set_torque, (0.0, 0.0, 0.0)),
    'disturbance': (WrenchStamped, _set_wrench, (0.0, 0.0, 0.0)),
    'attitude_setpoint': (QuaternionStamped, _set_quaternion, None),
}


class Scenario(Node):
    """Publish each topic that is on from its profile, in the node's clock."""

    def __init__(self, **node_kwargs):
        # Overrides are declared as given: a topic's value names depend on its profile.
        # A name that is no setting and no topic's is refused (or, from a params file
        # section for every node, warned about) by the nodes' one check.
        super().__init__(NODE_NAME, automatically_declare_parameters_from_overrides=True,
                         **node_kwargs)
        try:
            ignored = parameters.check_overrides(
                self, known=_known, names=parameter_values(configure({})), known_text=KNOWN_TEXT)
            for name in ignored:
                self.undeclare_parameter(name)
            given = {name: self.get_parameter(name).value
                     for name in self.list_parameters([], 0).names
                     if name not in _BUILTIN and not name.startswith('qos_overrides.')}
            self.config = configure(given)
        except ParameterError as error:
            self.destroy_node()
            raise StartupError(str(error)) from None
        except StartupError:
            self.destroy_node()
            raise
        for name, value in parameter_values(self.config).items():
            if not self.has_parameter(name):
                self.declare_parameter(name, value)
        self.add_on_set_parameters_callback(self._refuse_changes)

        c = self.config
        # (publisher, reusable message, setter, profile, zero to send when stopping)
        self._channels = []
        for topic, profile in c.channels().items():
            kind, setter, zero = _MESSAGES[topic]
            msg = kind()
            msg.header.frame_id = c.world_frame_id if topic == 'attitude_setpoint' else \
                c.frame_id
            self._channels.append((self.create_publisher(kind, topic, QOS), msg, setter,
                                   profile, zero))
        self.start_ns = None
        self.finished = Future()
        # The faults: the parameter client of their node, the values sent last, replies.
        self._faults = None
        if c.faults is not None:
            from rclpy.parameter_client import AsyncParameterClient
            self._faults = AsyncParameterClient(self, c.fault_node)
            self._fault_state = dict.fromkeys(c.faults.events)
            for name in self._fault_state:
                self._fault_state[name] = _plain(profiles.FAULTS[name])
            self._fault_replies = []
        self._timer = self.create_timer(1.0 / c.rate, self._tick)
        self.get_logger().info(
            '; '.join(f'{topic}: {profile.describe() if profile is not None else OFF}'
                      for topic in CHANNELS for profile in [getattr(c, topic)])
            + f'; {c.rate:g} Hz for ' + (f'{c.duration:g} s' if c.duration else 'until stopped')
            + (f'; faults on {c.fault_node}: {c.faults.describe()}' if c.faults else ''))
        if c.wait_for_subscribers:
            self.get_logger().info(
                f'waiting for {c.wait_for_subscribers} subscriber(s) on '
                + ' and '.join(c.channels()))

    def _refuse_changes(self, parameters):
        return SetParametersResult(
            successful=False, reason='scenario parameters are read at start-up only')

    def _ready(self, now_ns):
        if now_ns <= 0:
            return False   # simulated time and no /clock yet
        need = self.config.wait_for_subscribers
        if self._faults is not None and not self._faults.services_are_ready():
            return False
        return all(pub.get_subscription_count() >= need for pub, *_ in self._channels)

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
        stamp = now.to_msg()
        for pub, msg, setter, profile, _ in self._channels:
            msg.header.stamp = stamp
            setter(msg, profile(t))
            pub.publish(msg)
        if self._faults is not None:
            self._set_faults(self.config.faults(t), f't = {t:.3f} s')

    def _set_faults(self, state, when):
        """Set on the fault node the faults whose value differs from the one sent last."""
        from rclpy.parameter import Parameter
        changes = {name: _plain(value) for name, value in state.items()
                   if _plain(value) != self._fault_state[name]}
        if not changes:
            return
        self._fault_state.update(changes)
        future = self._faults.set_parameters(
            [Parameter(name, value=value) for name, value in changes.items()])
        future.add_done_callback(lambda f, c=changes, w=when: self._fault_set(f, c, w))
        self._fault_replies.append(future)

    def _fault_set(self, future, changes, when):
        results = future.result().results if future.result() is not None else []
        for (name, value), result in zip(changes.items(), results):
            if result.successful:
                self.get_logger().info(f'fault at {when}: {name} = {value}')
            else:
                self.get_logger().error(f'{self.config.fault_node} refused {name} = {value}: '
                                        f'{result.reason}')

    def stop(self):
        """Publish a zero torque and a zero wrench, stop the timer, and mark finished."""
        self._timer.cancel()
        stamp = self.get_clock().now().to_msg()
        for pub, msg, setter, _, zero in self._channels:
            if zero is not None:    # an attitude setpoint has no zero: it stays
                msg.header.stamp = stamp
                setter(msg, zero)
                pub.publish(msg)
        if self._faults is not None and self.start_ns is not None:
            self._set_faults({name: profiles.FAULTS[name] for name in self._fault_state},
                             'the end (healthy again)')
        if not self.finished.done():
            self.finished.set_result(True)

    def flush(self, timeout_s=FLUSH_TIMEOUT_S):
        """Wait (at most timeout_s) for subscribers to acknowledge what was sent, faults too."""
        from rclpy.duration import Duration
        timeout = Duration(nanoseconds=int(timeout_s * 1e9))
        acked = all(pub.wait_for_all_acked(timeout) for pub, *_ in self._channels)
        if self._faults is not None and not all(f.done() for f in self._fault_replies):
            self._wait_for_replies(timeout_s)
        return acked

    def _wait_for_replies(self, timeout_s):
        """Spin (the node's executor, or one of its own) until the faults' replies are in."""
        executor = self.executor
        own = executor is None
        if own:
            from rclpy.executors import SingleThreadedExecutor
            executor = SingleThreadedExecutor(context=self.context)
            executor.add_node(self)
        try:
            for future in self._fault_replies:
                executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        finally:
            if own:
                executor.remove_node(self)
                executor.shutdown()


def _plain(value):
    """Return a fault value as a ROS parameter takes it (lists of floats, not tuples)."""
    return [float(v) for v in value] if isinstance(value, tuple) else value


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
