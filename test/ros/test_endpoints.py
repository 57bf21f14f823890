"""Lazy publishing, endpoints without QoS event handlers, incompatible QoS peers (over DDS)."""

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from harness import installed_config, NodeProcess, spin_for, spin_until, stamp_ns, STEP_NS
from quad_attitude_sim.ros import endpoints
from quad_attitude_sim.ros.attitude_sim import AttitudeSim
from quad_attitude_sim.ros.qos import QOS
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

# A late tick catches up with several steps at once: a deep queue keeps them all.
DEEP = QoSProfile(depth=1000, reliability=QOS.reliability, history=QOS.history)
OUTPUTS = ('angular_velocity', 'angular_acceleration', 'applied_torque', 'imu',
           'kinetic_energy')


def _diagnostic_values(arrays):
    """Return the key/value dict of the latest simulation status received."""
    statuses = [s for a in arrays for s in a.status if s.name.endswith(': simulation')]
    return {kv.key: kv.value for kv in statuses[-1].values} if statuses else {}


class _Run:
    """attitude_sim in this process at 80 Hz and a probe node with no subscriptions yet."""

    def __init__(self, context, namespace):
        self.sim = AttitudeSim(context=context, namespace=namespace)
        self.probe = rclpy.create_node('probe', namespace=namespace, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.sim)
        self.executor.add_node(self.probe)
        self.received = {}
        self.diagnostics = self.subscribe(DiagnosticArray, '/diagnostics')

    def subscribe(self, msg_type, topic, qos=DEEP):
        got = self.received.setdefault(topic, [])
        self.probe.create_subscription(msg_type, topic, got.append, qos)
        return got

    def close(self):
        self.executor.shutdown()
        self.sim.destroy_node()
        self.probe.destroy_node()


def test_every_endpoint_is_created_without_qos_event_handlers(context, namespace):
    run = _Run(context, namespace)
    try:
        ours = list(run.sim.publishers) + list(run.sim.subscriptions)
        handlers = [h for e in ours for h in e.event_handlers]
        # The node's own endpoints have none; what remains is rclpy's /parameter_events.
        own = [e for e in ours if e.topic_name != '/parameter_events' and e.event_handlers]
        assert own == [], [e.topic_name for e in own]
        assert len(handlers) <= 2
    finally:
        run.close()


def test_the_handshake_gives_the_imu_writer_its_matched_callback_and_nothing_else(
        context, namespace):
    from rclpy.event_handler import PublisherEventCallbacks, QoSPublisherEventType
    from rclpy.parameter import Parameter
    sim = AttitudeSim(context=context, namespace=namespace, parameter_overrides=[
        Parameter('lockstep', value=True), Parameter('lockstep_handshake', value=True)])
    try:
        handlers = {e.topic_name: [h.event_type for h in e.event_handlers]
                    for e in list(sim.publishers) + list(sim.subscriptions)
                    if e.topic_name != '/parameter_events'}
        assert handlers.pop(f'{namespace}/imu') == [QoSPublisherEventType.RCL_PUBLISHER_MATCHED]
        # The raw IMU writers too: in the three-process loop the estimator reads them.
        for raw in ('imu/data_raw', 'imu/mag'):
            assert handlers.pop(f'{namespace}/{raw}') == [
                QoSPublisherEventType.RCL_PUBLISHER_MATCHED]
        assert all(h == [] for h in handlers.values()), handlers
    finally:
        sim.destroy_node()
    # The caller's container is copied, never changed; rclpy's defaults are never added.
    node = rclpy.create_node('probe', namespace=namespace, context=context)
    try:
        callbacks = PublisherEventCallbacks(matched=print)
        pub = endpoints.create_publisher(node, Imu, 'imu', QOS, event_callbacks=callbacks)
        assert callbacks.use_default_callbacks is True
        assert [h.event_type for h in pub.event_handlers] == [
            QoSPublisherEventType.RCL_PUBLISHER_MATCHED]
    finally:
        node.destroy_node()


def test_only_subscribed_outputs_are_published_and_a_late_subscriber_gets_every_step(
        context, namespace):
    run = _Run(context, namespace)
    try:
        omega = run.subscribe(Vector3Stamped, 'angular_velocity')
        assert spin_until(run.executor, lambda: len(omega) >= 5, timeout_s=10)
        assert run.sim._outputs.published() == ['angular_velocity']
        assert spin_until(run.executor, lambda: _diagnostic_values(run.diagnostics).get(
            'published outputs') == 'angular_velocity', timeout_s=5)

        # Subscribe in the middle of the run; note the step at which the node's
        # publisher first counts the match (checked between callbacks).
        imu = run.subscribe(Imu, 'imu')
        energy = run.subscribe(Float64, 'kinetic_energy')
        imu_pub = run.sim._outputs['imu'][0].publisher
        assert spin_until(run.executor, lambda: imu_pub.get_subscription_count() > 0,
                          timeout_s=10)
        matched_at = run.sim.simulator.step_count
        spin_for(run.executor, 1.0)
        last = run.sim.simulator.step_count

        def steps(got):
            return [(stamp_ns(m) - run.sim._anchor_ns) // STEP_NS for m in got]
        # Until what was published by then has arrived.
        assert spin_until(run.executor, lambda: steps(imu)[-1] >= last and
                          steps(omega)[-1] >= last, timeout_s=5)
        for got in (imu, omega):
            # Complete from the next step on: no gap from the first received to the last.
            s = steps(got)
            assert all(b - a == 1 for a, b in zip(s, s[1:])), [
                (a, b) for a, b in zip(s, s[1:]) if b - a != 1]
        imu_steps = steps(imu)
        assert imu_steps[0] <= matched_at + 1, (imu_steps[0], matched_at)
        # kinetic_energy has no stamp: count it against the imu of the same steps.
        assert len(energy) >= len(imu) - 1
        assert sorted(run.sim._outputs.published()) == ['angular_velocity', 'imu',
                                                        'kinetic_energy']
        assert spin_until(run.executor, lambda: _diagnostic_values(run.diagnostics).get(
            'published outputs') == 'angular_velocity, imu, kinetic_energy', timeout_s=5)

        # A subscription that goes away stops its output.
        for sub in list(run.probe.subscriptions):
            if sub.topic_name.endswith('/imu'):
                run.probe.destroy_subscription(sub)
        assert spin_until(run.executor, lambda: 'imu' not in run.sim._outputs.published(),
                          timeout_s=10)
    finally:
        run.close()


def test_unsubscribed_outputs_cost_no_publish(context, namespace):
    run = _Run(context, namespace)
    try:
        spin_for(run.executor, 0.5)
        assert run.sim.simulator.step_count > 5
        assert run.sim._outputs.published() == []
        assert spin_until(run.executor, lambda: _diagnostic_values(run.diagnostics).get(
            'published outputs') == 'none', timeout_s=5)
        # The reusable messages were never filled: a published one would carry a stamp.
        for topic in OUTPUTS:
            msg = run.sim._outputs[topic][1]
            if hasattr(msg, 'vector'):
                assert (msg.vector.x, msg.vector.y, msg.vector.z) == (0.0, 0.0, 0.0)
    finally:
        run.close()


def test_incompatible_qos_peers_are_reported_once_and_a_best_effort_reader_is_served(
        context, namespace):
    """
    Over DDS, against the installed executable: RELIABLE, VOLATILE is what it offers and asks.

    A BEST_EFFORT subscription asks less than the RELIABLE publisher offers, so it
    matches (and must not be reported); a TRANSIENT_LOCAL subscription asks more than
    VOLATILE, and a BEST_EFFORT publisher offers less than a RELIABLE subscription
    asks: neither can ever match, and each is reported.
    """
    node = NodeProcess('--params-file', installed_config(), namespace=namespace)
    probe = rclpy.create_node('probe', namespace=namespace, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    omega, energy, diagnostics = [], [], []
    probe.create_subscription(Vector3Stamped, 'angular_velocity', omega.append, best_effort)
    probe.create_subscription(Float64, 'kinetic_energy', energy.append, latched)
    probe.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, QOS)
    torque_pub = probe.create_publisher(Vector3Stamped, 'torque_cmd', best_effort)

    def reported():
        return _diagnostic_values(diagnostics).get('incompatible QoS peers', 'none')
    try:
        assert spin_until(executor, lambda: len(omega) >= 10, timeout_s=20), node.output()
        assert spin_until(executor, lambda: reported().count('; ') == 1, timeout_s=10), \
            reported()
        text = reported()
        assert 'kinetic_energy: subscription of' in text and 'transient local' in text, text
        assert 'torque_cmd: publisher of' in text and 'Best effort publisher' in text, text
        assert 'angular_velocity' not in text
        values = _diagnostic_values(diagnostics)
        assert values['published outputs'] == 'angular_velocity'
        status = [s for a in diagnostics for s in a.status][-1]
        assert 'incompatible QoS peer' in status.message
        # Nothing incompatible ever arrives, however long it waits.
        spin_for(executor, 2.5)
        assert energy == []
        assert torque_pub.get_subscription_count() == 0
    finally:
        code, output, _ = node.finish(2)
        executor.shutdown()
        probe.destroy_node()
    assert code == 0, output
    warnings = [line for line in output.splitlines() if 'incompatible QoS on' in line]
    # Once per peer, not once per diagnostics period.
    assert len(warnings) == 2, output
