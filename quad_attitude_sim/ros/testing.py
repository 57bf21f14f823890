"""
Drive the installed executables from Python, as a test or a benchmark does.

* :func:`executable` and :func:`installed_config`: an installed program and config
  file, found the way ``ros2 run`` finds them (the ament index).
* :class:`NodeProcess`: a program run as a real subprocess, its output kept in a
  file, its CPU time and memory readable, ended with SIGINT.
* :class:`Probe`: a node in this process that plays the controller of the nodes
  under test: it publishes torque_cmd and disturbance and records the outputs.
* :func:`spin_until`, :func:`spin_for`: spin an executor against a deadline.

Nothing here stands in for ROS: the processes are the installed executables, the
probe is an rclpy node over DDS. The package's test suite and its benchmarks use
this module, and so can the tests of a controller written against the nodes.
"""

import os
import signal
import subprocess
import sys
import tempfile
import time

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from .qos import QOS

__all__ = ['executable', 'installed_config', 'NodeProcess', 'PACKAGE', 'Probe', 'spin_for',
           'spin_until', 'stamp_ns']

PACKAGE = 'quad_attitude_sim'
# Seconds a stopped process is given to end after SIGINT before it is killed.
STOP_TIMEOUT_S = 10.0


def executable(name='attitude_sim'):
    """Return the path of an installed program of the package, found as `ros2 run` finds it."""
    # `ros2 run PKG EXE` runs <prefix of PKG in the ament index>/lib/PKG/EXE.
    path = os.path.join(get_package_prefix(PACKAGE), 'lib', PACKAGE, name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an executable (is the package built?)')
    return path


def installed_config(name='params.yaml'):
    """Return the path of an installed config file (config/params.yaml by default)."""
    return os.path.join(get_package_share_directory(PACKAGE), 'config', name)


def spin_until(executor, predicate, timeout_s=5.0):
    """Spin executor until predicate() is true or timeout_s passes; return predicate()."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return predicate()
        executor.spin_once(timeout_sec=0.01)
    return True


def spin_for(executor, seconds):
    """Spin executor for a wall-clock duration (s)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.005)


def stamp_ns(msg):
    """Return a message's header stamp as integer nanoseconds."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class NodeProcess:
    """
    A program as a real subprocess, its output (stdout and stderr) kept in a file.

    By default the installed executable name with ``--ros-args`` and ros_args;
    command is a whole command line instead (ros_args are appended to it). With
    namespace, ``-r __ns:=namespace`` is appended, so the command must end in a
    ``--ros-args`` section. env: variables added to this process's environment;
    domain: the ROS_DOMAIN_ID of the process; profile_path: run it under cProfile,
    writing the profile there. A context manager: leaving it stops the process.
    """

    def __init__(self, *ros_args, name='attitude_sim', namespace=None, command=None, env=None,
                 domain=None, profile_path=None):
        args = list(command) if command is not None else [executable(name), '--ros-args']
        args += ros_args
        if namespace:
            args += ['-r', f'__ns:={namespace}']
        if profile_path is not None:
            # A Python program (an installed executable is a Python script) under cProfile.
            script = args[1:] if args[0] == sys.executable else args
            args = [sys.executable, '-m', 'cProfile', '-o', profile_path] + script
        extra = dict(env or {})
        if domain is not None:
            extra['ROS_DOMAIN_ID'] = str(domain)
        # A file, not a pipe: a long run never blocks on a full pipe. Opened to append,
        # so the child always writes at the end while output() reads from the start.
        self._log = tempfile.TemporaryFile(mode='a+b')
        self.process = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT,
                                        env=dict(os.environ, **extra) if extra else None)
        self.pid = self.process.pid
        self._psutil = None

    @property
    def psutil(self):
        """Return the psutil.Process of the subprocess."""
        if self._psutil is None:
            import psutil
            self._psutil = psutil.Process(self.pid)
        return self._psutil

    def alive(self):
        """Return True while the process runs."""
        return self.process.poll() is None

    def output(self):
        """Return everything the process printed so far."""
        fd = self._log.fileno()
        return os.pread(fd, os.fstat(fd).st_size, 0).decode(errors='replace')

    def log_tail(self, lines=20):
        """Return the last lines the process printed, for an error message."""
        return ''.join(self.output().splitlines(keepends=True)[-lines:])

    def wait_for(self, text, timeout_s=30.0):
        """Wait until the output contains text; raise RuntimeError if the process ends first."""
        deadline = time.monotonic() + timeout_s
        while text not in self.output():
            if time.monotonic() > deadline or not self.alive():
                raise RuntimeError(f'{self.process.args[0]} printed no {text!r} within '
                                   f'{timeout_s} s:\n{self.log_tail()}')
            time.sleep(0.05)

    def cpu_seconds(self):
        """Return user + system CPU seconds used so far by all the process's threads."""
        times = self.psutil.cpu_times()
        return times.user + times.system

    def rss_bytes(self):
        """Return the resident set size of the process in bytes."""
        return self.psutil.memory_info().rss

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
            raise TimeoutError(f'process did not end within {timeout} s:\n{self.output()}')
        return self.process.returncode, self.output(), time.monotonic() - started

    def stop(self):
        """SIGINT the process if it runs, and kill it if it has not ended STOP_TIMEOUT_S later."""
        if self.alive():
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


class Probe:
    """
    A node that plays the controller: publishes inputs, records the simulator's outputs.

    In context (an initialised rclpy Context), or, without one, in a private context
    of its own on domain (None: ROS_DOMAIN_ID), shut down by :meth:`close`. record:
    subscribe to attitude_sim's outputs, /clock and /diagnostics (lists of messages
    as attributes: omega, energy, acceleration, applied, imu, clock, diagnostics);
    inputs: create the torque_cmd and disturbance publishers; depth: a subscription
    queue deeper than the node's, to keep every message of a fast run. The node is
    :attr:`node`; :attr:`executor` is an executor of its own, made on first use
    (leave it unused to spin the node in another executor). A context manager.
    """

    def __init__(self, context=None, namespace=None, name='probe', depth=None, record=True,
                 inputs=True, domain=None, **node_kwargs):
        self._own_context = context is None
        if context is None:
            context = Context()
            rclpy.init(context=context, domain_id=domain)
        self.context = context
        self._executor = None
        self.node = rclpy.create_node(name, namespace=namespace, context=context, **node_kwargs)
        self._qos = QOS if depth is None else QoSProfile(
            reliability=QOS.reliability, history=QOS.history, depth=depth)
        self.subscriptions = {}
        if inputs:
            self.torque_pub = self.node.create_publisher(Vector3Stamped, 'torque_cmd', QOS)
            self.disturbance_pub = self.node.create_publisher(WrenchStamped, 'disturbance', QOS)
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

    @property
    def executor(self):
        """Return the probe's own SingleThreadedExecutor (made and the node added on first use)."""
        if self._executor is None:
            self._executor = SingleThreadedExecutor(context=self.context)
            self._executor.add_node(self.node)
        return self._executor

    def connected(self):
        """Return True once both publishers have a subscriber and outputs are arriving."""
        return (self.torque_pub.get_subscription_count() > 0
                and self.disturbance_pub.get_subscription_count() > 0
                and len(self.omega) > 0)

    def send_torque(self, x, y, z, frame_id=''):
        """Publish a torque_cmd (N m)."""
        msg = Vector3Stamped()
        msg.header.frame_id = frame_id
        msg.vector.x, msg.vector.y, msg.vector.z = float(x), float(y), float(z)
        self.torque_pub.publish(msg)

    def send_disturbance(self, torque, force=(0.0, 0.0, 0.0), frame_id=''):
        """Publish a disturbance wrench (torque in N m, force in N)."""
        msg = WrenchStamped()
        msg.header.frame_id = frame_id
        w = msg.wrench
        w.torque.x, w.torque.y, w.torque.z = map(float, torque)
        w.force.x, w.force.y, w.force.z = map(float, force)
        self.disturbance_pub.publish(msg)

    def spin_until(self, predicate, timeout_s, what, process=None):
        """Spin the own executor until predicate() holds; raise RuntimeError naming what."""
        deadline = time.monotonic() + timeout_s
        executor = self.executor
        while not predicate():
            if time.monotonic() > deadline:
                tail = '' if process is None else f'; process output:\n{process.log_tail()}'
                raise RuntimeError(f'probe: no {what} within {timeout_s} s{tail}')
            executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds):
        """Spin the own executor for a wall-clock duration (s)."""
        spin_for(self.executor, seconds)

    def close(self):
        """Destroy the node, and the executor and context that are the probe's own."""
        if self._executor is not None:
            self._executor.shutdown()
        self.node.destroy_node()
        if self._own_context:
            rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
