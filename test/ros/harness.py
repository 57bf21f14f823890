"""Helpers for tests that run real rclpy nodes over DDS: spinning, probes, processes."""

import os
import subprocess
import tempfile
import time

from ament_index_python.packages import get_package_prefix, get_package_share_directory

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from quad_attitude_sim.ros.attitude_sim import AttitudeSim, QOS
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

STEP_NS = 12_500_000


def spin_until(executor, predicate, timeout_s=5.0):
    """Spin executor until predicate() is true or timeout_s passes; return predicate()."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return predicate()
        executor.spin_once(timeout_sec=0.01)
    return True


def spin_for(executor, seconds):
    """Spin executor for a wall-clock duration."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.005)


def stamp_ns(msg):
    """Return a header stamp as integer nanoseconds."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Probe:
    """A node that plays the controller: publishes inputs, records the simulator's outputs."""

    def __init__(self, context, namespace, name='probe', depth=None, record=True,
                 **node_kwargs):
        self.node = rclpy.create_node(name, namespace=namespace, context=context, **node_kwargs)
        # A deeper subscription queue than the node's keeps every message of a fast run.
        self._qos = QOS if depth is None else QoSProfile(
            reliability=QOS.reliability, history=QOS.history, depth=depth)
        self.torque_pub = self.node.create_publisher(Vector3Stamped, 'torque_cmd', QOS)
        self.disturbance_pub = self.node.create_publisher(WrenchStamped, 'disturbance', QOS)
        self.subscriptions = {}
        if not record:
            return
        self.omega = self._record(Vector3Stamped, 'angular_velocity')
        self.energy = self._record(Float64, 'kinetic_energy')
        self.acceleration = self._record(Vector3Stamped, 'angular_acceleration')
        self.applied = self._record(Vector3Stamped, 'applied_torque')
        self.imu = self._record(Imu, 'imu')
        self.clock = self._record(Clock, '/clock')
        self.diagnostics = self._record(DiagnosticArray, '/diagnostics')

    def _record(self, msg_type, topic):
        received = []
        self.subscriptions[topic] = self.node.create_subscription(
            msg_type, topic, received.append, self._qos)
        return received

    def connected(self):
        """Return True once both publishers have a subscriber and outputs are arriving."""
        return (self.torque_pub.get_subscription_count() > 0
                and self.disturbance_pub.get_subscription_count() > 0
                and len(self.omega) > 0)

    def send_torque(self, x, y, z, frame_id=''):
        msg = Vector3Stamped()
        msg.header.frame_id = frame_id
        msg.vector.x, msg.vector.y, msg.vector.z = float(x), float(y), float(z)
        self.torque_pub.publish(msg)

    def send_disturbance(self, torque, force=(0.0, 0.0, 0.0), frame_id=''):
        msg = WrenchStamped()
        msg.header.frame_id = frame_id
        w = msg.wrench
        w.torque.x, w.torque.y, w.torque.z = map(float, torque)
        w.force.x, w.force.y, w.force.z = map(float, force)
        self.disturbance_pub.publish(msg)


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


PACKAGE = 'quad_attitude_sim'


def executable(name='attitude_sim'):
    """Return the installed executable's path, found exactly as `ros2 run` finds it."""
    # `ros2 run PKG EXE` runs <prefix of PKG in the ament index>/lib/PKG/EXE.
    path = os.path.join(get_package_prefix(PACKAGE), 'lib', PACKAGE, name)
    assert os.access(path, os.X_OK), f'{path} is not an executable'
    return path


def installed_config():
    """Return the path of the installed config/params.yaml."""
    return os.path.join(get_package_share_directory(PACKAGE), 'config', 'params.yaml')


class NodeProcess:
    """An installed executable run as a real subprocess, its output kept in a file."""

    def __init__(self, *ros_args, namespace=None, name='attitude_sim', command=None):
        args = command or [executable(name), '--ros-args', *ros_args]
        if namespace:
            args += ['-r', f'__ns:={namespace}']
        # A file, not a pipe: a long run must never block on a full pipe.
        self._log = tempfile.TemporaryFile(mode='w+')
        self.process = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT,
                                        text=True)
        self.pid = self.process.pid

    def rss_bytes(self):
        """Return the resident set size of the process, from /proc."""
        with open(f'/proc/{self.pid}/status') as status:
            for line in status:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) * 1024
        raise RuntimeError('no VmRSS')

    def alive(self):
        return self.process.poll() is None

    def output(self):
        self._log.seek(0)
        return self._log.read()

    def finish(self, signum=None, timeout=10.0):
        """Send signum (if any), wait up to timeout s; return (exit code, output, seconds)."""
        started = time.monotonic()
        if signum is not None and self.alive():
            self.process.send_signal(signum)
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            raise AssertionError(f'process did not end within {timeout} s:\n{self.output()}')
        return self.process.returncode, self.output(), time.monotonic() - started
