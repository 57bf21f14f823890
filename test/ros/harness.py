"""
Helpers for tests that run real rclpy nodes over DDS: the in-process rig, the step grid.

The processes, the probe and the spinning helpers are the package's own
(:mod:`quad_attitude_sim.ros.testing`), shared with the benchmarks; they are
re-exported here for the tests.
"""

from quad_attitude_sim.ros.attitude_sim import AttitudeSim
from quad_attitude_sim.ros.testing import (executable, installed_config,  # noqa: F401
                                           NodeProcess, Probe, spin_for, spin_until, stamp_ns)
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

STEP_NS = 12_500_000


class Rig:
    """An attitude_sim node and a probe in one executor, connected before use."""

    def __init__(self, context, namespace, probe_kwargs=None, **overrides):
        self.sim = AttitudeSim(
            context=context, namespace=namespace,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.probe = Probe(context, namespace, **(probe_kwargs or {}))
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.sim)
        self.executor.add_node(self.probe.node)
        connected = self.probe.connected if not overrides.get('lockstep') else (
            lambda: self.probe.torque_pub.get_subscription_count() > 0
            and self.probe.disturbance_pub.get_subscription_count() > 0
            # Matched, not merely seen in the graph: the first step must not be lost.
            and self.probe.subscriptions['angular_velocity'].get_publisher_count() > 0)
        assert spin_until(self.executor, connected), 'probe never connected'
        if overrides.get('lockstep'):
            # Discovery is asymmetric (our reader may know the node's writer before the
            # writer knows our reader); in lockstep each message is a step, none may be lost.
            spin_for(self.executor, 0.5)

    def step_of(self, msg):
        """Return the step index of a published message, from its stamp."""
        offset = stamp_ns(msg) - self.sim._anchor_ns
        assert offset % STEP_NS == 0
        return offset // STEP_NS

    def send_and_wait(self, x, y, z):
        """Publish a torque and return the step count at which the node took it."""
        self.probe.send_torque(x, y, z)
        assert spin_until(self.executor, lambda: self.sim.simulator.command == (x, y, z))
        return self.sim.simulator.step_count

    def spin_until_step(self, k):
        assert spin_until(self.executor,
                          lambda: self.probe.omega and self.step_of(self.probe.omega[-1]) >= k)

    def received(self):
        """Return {step: omega} of every angular_velocity message received."""
        return {self.step_of(m): (m.vector.x, m.vector.y, m.vector.z) for m in self.probe.omega}

    def close(self):
        self.executor.shutdown()
        self.sim.destroy_node()
        self.probe.node.destroy_node()
