"""
Publishers and subscriptions that cost little per step and per wake-up.

* :func:`create_publisher`, :func:`create_subscription`: endpoints without
  rclpy's default QoS event handlers. rclpy gives every endpoint two (the
  incompatible-QoS and incompatible-type warnings), each a Waitable that the
  SingleThreadedExecutor rebuilds into its wait set at every wake-up. An
  endpoint that needs an event (attitude_sim's lockstep handshake waits for
  the match of its imu writer) passes just that handler.
* :class:`LazyOutputs`: lazy publishing. Outputs with no matched subscription
  are neither filled nor published; a subscription that matches is served from
  the next step on, because the check runs once per step and costs one C call
  per output.
* :func:`publish_status`: a node's one /diagnostics status.
* :func:`input_problem`: why an input message of a simulator node must be rejected.
* :class:`QosPeers`: the incompatible-QoS warning without its event handler,
  found by polling the ROS graph (once a second, from diagnostics): peers on
  our topics whose QoS can never match ours, each logged once and listed.
"""

import copy
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import qos_check_compatible, QoSCompatibility

from ..sim.mixer import ROTOR_NAMES

__all__ = ['LazyOutputs', 'LazyPublisher', 'QosPeers', 'create_publisher',
           'create_subscription', 'input_problem', 'motor_speeds', 'publish_status']


def _without_defaults(kind, event_callbacks):
    # A copy, so the caller's container is never changed; its handlers, none of rclpy's.
    callbacks = kind() if event_callbacks is None else copy.copy(event_callbacks)
    callbacks.use_default_callbacks = False
    return callbacks


def create_publisher(node, msg_type, topic, qos, event_callbacks=None):
    """
    Return node's publisher on topic, without rclpy's default QoS event handlers.

    event_callbacks: an optional :class:`rclpy.event_handler.PublisherEventCallbacks`
    whose handlers (e.g. ``matched``) are the publisher's only ones; its
    ``use_default_callbacks`` is ignored, the defaults are never added.
    """
    return node.create_publisher(
        msg_type, topic, qos,
        event_callbacks=_without_defaults(PublisherEventCallbacks, event_callbacks))


def create_subscription(node, msg_type, topic, callback, qos, event_callbacks=None, **kwargs):
    """
    Return node's subscription on topic, without rclpy's default QoS event handlers.

    event_callbacks: an optional :class:`rclpy.event_handler.SubscriptionEventCallbacks`
    whose handlers are the subscription's only ones, as for :func:`create_publisher`;
    kwargs go to ``Node.create_subscription`` (e.g. ``raw``).
    """
    return node.create_subscription(
        msg_type, topic, callback, qos,
        event_callbacks=_without_defaults(SubscriptionEventCallbacks, event_callbacks),
        **kwargs)


class LazyPublisher:
    """
    A publisher whose output is filled and sent only while :attr:`active`.

    :meth:`LazyOutputs.refresh` sets :attr:`active`. Code tests it, fills the output's
    message, and sends it with ``send(msg)``, the handle's own publish: only for the
    publisher's own message type (rclpy's type check is skipped).
    """

    __slots__ = ('name', 'publisher', 'active', 'send', '_matched')

    def __init__(self, name, publisher):
        self.name = name
        self.publisher = publisher
        self.active = False
        # The handle's own calls: rclpy's Publisher.get_subscription_count and publish
        # wrap the same calls in a guard against destruction from another thread (0.7 us
        # against 0.16 us for the count; 0.7 us of a publish), and publish adds a type
        # check. Outputs live as long as their node, are used from its executor only, and
        # each sends the one message of its own type that it was made with.
        handle = publisher.handle
        self._matched = handle.get_subscription_count
        self.send = handle.publish


class LazyOutputs:
    """
    A node's lazily published outputs: ``{name: (LazyPublisher, message)}``.

    Build it from a dict of ``name: (publisher, reusable message)``; every entry of
    that dict becomes lazy, so an output added later is lazy by being in the dict.
    Call :meth:`refresh` once per step, before filling the outputs. A fleet node
    with N vehicles keeps one LazyOutputs per vehicle (or one over all of them).
    """

    def __init__(self, outputs):
        self.outputs = {name: (LazyPublisher(name, publisher), msg)
                        for name, (publisher, msg) in outputs.items()}
        self._lazy = tuple(pub for pub, _ in self.outputs.values())

    def __getitem__(self, name):
        return self.outputs[name]

    def __contains__(self, name):
        return name in self.outputs

    def __iter__(self):
        return iter(self.outputs)

    def items(self):
        """Return the (name, (LazyPublisher, message)) pairs."""
        return self.outputs.items()

    def refresh(self):
        """Mark each output active when a subscription is matched to it now; return any()."""
        some = False
        for pub in self._lazy:
            if pub._matched():
                pub.active = some = True
            else:
                pub.active = False
        return some

    def published(self):
        """Return the names of the active outputs, as of the last refresh."""
        return [pub.name for pub in self._lazy if pub.active]

    def publishers(self):
        """Return the underlying rclpy publishers."""
        return [pub.publisher for pub in self._lazy]


def _policy(reason):
    # rmw's reason is 'ERROR: <why>;' per policy that fails; the first says enough.
    first = reason.split(';')[0].strip()
    return first.split(':', 1)[-1].strip() if first else 'incompatible QoS'


class QosPeers:
    """
    Find peers whose QoS can never match one of our endpoints, by polling the graph.

    Matching in DDS is request-offered: a publisher must offer at least what a
    subscription requests (reliability, durability, deadline, liveliness). A
    BEST_EFFORT subscription is served by our RELIABLE publishers; a BEST_EFFORT
    publisher never reaches our RELIABLE subscriptions, nor does our VOLATILE
    publisher reach a TRANSIENT_LOCAL subscription. :meth:`check` costs two C
    calls per endpoint while every peer in the graph is matched, and reads the
    endpoints' QoS only when some peer is not.
    """

    def __init__(self, node, publishers=(), subscriptions=()):
        self._node = node
        self._publishers = list(publishers)
        self._subscriptions = list(subscriptions)
        self._logged = set()
        self.incompatible = []      # 'topic: /peer/node (reason)' of the last check

    def check(self):
        """Return the incompatible peers now, logging each new one once (warning)."""
        node, found = self._node, []
        for pub in self._publishers:
            topic = pub.topic_name
            if node.count_subscribers(topic) > pub.get_subscription_count():
                ours = self._own(node.get_publishers_info_by_topic(topic), pub.qos_profile)
                for peer in node.get_subscriptions_info_by_topic(topic):
                    found += self._incompatible(topic, 'subscription', peer,
                                                ours, peer.qos_profile)
        for sub in self._subscriptions:
            topic = sub.topic_name
            if node.count_publishers(topic) > sub.get_publisher_count():
                ours = self._own(node.get_subscriptions_info_by_topic(topic), sub.qos_profile)
                for peer in node.get_publishers_info_by_topic(topic):
                    found += self._incompatible(topic, 'publisher', peer,
                                                peer.qos_profile, ours)
        self.incompatible = found
        return found

    def _own(self, infos, fallback):
        # Our endpoint as the graph reports it: the profile we created says 0 for an
        # unset deadline or lease, the graph says infinite, and qos_check_compatible takes
        # 0 against infinite for a mismatch. Compare like with like.
        name, namespace = self._node.get_name(), self._node.get_namespace()
        for info in infos:
            if info.node_name == name and info.node_namespace == namespace:
                return info.qos_profile
        return fallback

    def _incompatible(self, topic, kind, peer, offered, requested):
        compatibility, reason = qos_check_compatible(offered, requested)
        if compatibility != QoSCompatibility.ERROR:
            return []
        who = f'{peer.node_namespace.rstrip("/")}/{peer.node_name}'
        text = f'{topic}: {kind} of {who} ({_policy(reason)})'
        key = (topic, tuple(peer.endpoint_gid))
        if key not in self._logged:
            self._logged.add(key)
            self._node.get_logger().warning(
                f'incompatible QoS on {topic}: the {kind} of {who} can never match this '
                f'node (ours: {_describe(offered if kind == "subscription" else requested)}; '
                f'{_policy(reason)})')
        return [text]


def _describe(qos):
    return f'{qos.reliability.name}, {qos.durability.name}, {qos.history.name} {qos.depth}'


def publish_status(node, publisher, suffix, level, message, hardware_id, values):
    """
    Publish one DiagnosticStatus on /diagnostics, named '<node's full name>: <suffix>'.

    values: {key: value}, each value shown with str(); stamped with node's clock.
    """
    status = DiagnosticStatus(
        level=level, name=f'{node.get_fully_qualified_name()}: {suffix}', message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = node.get_clock().now().to_msg()
    publisher.publish(array)


def input_problem(msg, values, frame_id):
    """
    Return (kind, why) when an input must be rejected, or None.

    kind is 'non_finite' (some value is NaN or inf) or 'frame_id' (the header's
    frame is neither frame_id nor empty).
    """
    if not all(math.isfinite(x) for x in values):
        return 'non_finite', f'non-finite value in {values}'
    frame = msg.header.frame_id
    if frame != '' and frame != frame_id:
        return 'frame_id', f"frame_id '{frame[:64]}' is neither '{frame_id}' nor empty"
    return None


def motor_speeds(msg):
    """
    Return (speeds, problem) of a motor_cmd: 4 rotor speeds (rad/s) in rotor order.

    velocity holds the speeds: rotors 1 to 4 when name is empty, else in name's order,
    name a permutation of rotor_1 ... rotor_4. problem is None, or (kind, why) for a
    wrong length, wrong names or a negative speed; a non-finite speed and the frame are
    :func:`.endpoints.input_problem`'s.
    """
    velocity = msg.velocity
    if len(velocity) != 4:
        return None, ('length', f'velocity must hold 4 rotor speeds (rad/s), got '
                      f'{len(velocity)}')
    names = list(msg.name)
    if names:
        if len(names) != 4 or sorted(names) != sorted(ROTOR_NAMES):
            return None, ('names', f'name must be empty or the 4 rotors '
                          f'{", ".join(ROTOR_NAMES)} in any order, got {names[:8]}')
        by_name = dict(zip(names, velocity))
        speeds = tuple(by_name[n] for n in ROTOR_NAMES)
    else:
        speeds = tuple(velocity)
    if any(v < 0.0 for v in speeds):
        return None, ('negative', f'rotor speeds must be >= 0 rad/s, got {list(speeds)}')
    return speeds, None
