"""
One fleet of a campaign through ROS 2 controller nodes: fleet_sim in lockstep, supervised.

:func:`fly` runs one fleet in this process: a :class:`CampaignFleet` (fleet_sim in
lockstep with the handshake per vehicle, in a private rclpy context of this process's
own ROS domain) and the fleet's controllers as child processes in that domain, each in
a process group of its own (``start_new_session``): a command once per vehicle, or one
process hosting N instances of an rclpy Node class (:mod:`.node_host`). It steps the
fleet until every vehicle has flown its run's steps or failed, ends every process group
(SIGINT, then SIGKILL), and returns each vehicle's states, saturation and clamp flags
and its failure reason ('' when its run completed):

* ``controller_not_started``: the command did not start (no such file, not
  executable), or its process ended before its first answer, or its node never matched
  the vehicle's imu within ``startup_timeout`` wall-clock s;
* ``controller_timeout``: no answer to an offered state within ``lockstep_timeout``
  wall-clock s (fleet_sim's own rule, :mod:`.fleet_lockstep`); the clock of the first
  state starts once every vehicle's node has matched its imu;
* ``controller_conflict``: a second command for a state already answered, different
  from the first;
* ``controller_wrong_stamp``: a command whose stamp is neither the awaited state's nor
  that of the state last answered;
* ``controller_failed``: a command with a non-finite component;
* ``controller_crashed``: the node's process ended mid-run.

A failed vehicle is out of the fleet's handshake at once (not offered, not waited for);
the other vehicles fly on. A watchdog process kills the controllers' groups should the
process flying the fleet end without ending them. Determinism comes from the lockstep
and the stamps alone: nothing here waits a fixed time to synchronise.
"""

import json
import math
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.logging import LoggingSeverity
from rclpy.parameter import Parameter
from rclpy.task import Future

from .fleet_lockstep import CONTROLLER_TIMEOUT
from .fleet_sim import FleetSim

__all__ = ['CONFLICT', 'CRASHED', 'CampaignFleet', 'FAILED', 'NOT_STARTED', 'REASONS',
           'WRONG_STAMP', 'fly', 'process_context']

NOT_STARTED = 'controller_not_started'
CRASHED = 'controller_crashed'
FAILED = 'controller_failed'
CONFLICT = 'controller_conflict'
WRONG_STAMP = 'controller_wrong_stamp'
REASONS = (NOT_STARTED, CONTROLLER_TIMEOUT, CONFLICT, WRONG_STAMP, FAILED, CRASHED)
_NS = 1_000_000_000
# Wall-clock s between two looks at the processes and the start-up (not a synchronisation).
_CHECK_S = 0.1
# Wall-clock s a node has to end on SIGINT before its group is killed.
_END_S = 5.0
_CONTEXT = {}


def process_context():
    """Return (context, domain) of this process: rclpy in a ROS domain claimed for it."""
    if 'context' not in _CONTEXT:
        from rclpy.signals import SignalHandlerOptions
        from .domain import claim_domain
        domain, lock = claim_domain()
        context = Context()
        rclpy.init(context=context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        _CONTEXT.update(context=context, domain=domain, lock=lock)
    return _CONTEXT['context'], _CONTEXT['domain']


def _finite(torque):
    return all(math.isfinite(v) for v in torque)


def _same(a, b):
    """Return True when two commands are the same bits (a NaN equal to a NaN)."""
    return all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b))


class CampaignFleet(FleetSim):
    """fleet_sim in lockstep that records each vehicle's run and its controller's faults."""

    def __init__(self, steps, **node_kwargs):
        self.steps = steps
        self.done = steps == 0
        super().__init__(**node_kwargs)
        n = self.fleet.n
        self.failure = [''] * n
        # Per vehicle, the (stamp ns, command) of the state it last answered.
        self.taken = [None] * n
        self.orientation = np.empty((steps + 1, 4, n))
        self.orientation[0] = self.fleet.plant.orientation
        self.saturated = np.zeros((steps, n), dtype=bool)
        self.clamped = np.zeros(n, dtype=bool)
        self.diverged = np.zeros(n, dtype=bool)
        # Done once every run flew its steps or failed: the supervisor's spin returns.
        self.finished = Future()
        # Steady ns of the first step and of the last (the stepping's wall time).
        self.first_ns = self.last_ns = None

    def _advance(self):
        if self.done:
            return
        super()._advance()
        self.last_ns = time.monotonic_ns()
        if self.first_ns is None:
            self.first_ns = self.last_ns
        k = self.fleet.step_count
        plant = self._last.plant
        self.orientation[k] = plant.orientation
        self.saturated[k - 1] = plant.saturated
        self.clamped |= plant.clamped
        self.diverged[:] = plant.diverged
        if k >= self.steps:
            self.done = True
            self.finished.set_result(True)

    def _on_torque_cmd(self, v, msg):
        i = v.index
        if self.done or self.out(i):
            return
        stamp = msg.header.stamp.sec * _NS + msg.header.stamp.nanosec
        torque = (msg.vector.x, msg.vector.y, msg.vector.z)
        taken = self.taken[i]
        if taken is not None and stamp == taken[0]:
            if not _same(torque, taken[1]):
                self.fail(i, CONFLICT, f'a second command {list(torque)} for the state '
                          f'stamped {stamp / _NS:.9f}, which it answered with {list(taken[1])}')
            return
        if stamp != self._lockstep.awaited_ns():
            self.fail(i, WRONG_STAMP, f'a command stamped {stamp / _NS:.9f}, awaited '
                      f'{self._lockstep.awaited_ns() / _NS:.9f}')
            return
        if not _finite(torque):
            self.fail(i, FAILED, f'a command that is not finite: {list(torque)}')
            return
        self.taken[i] = (stamp, torque)
        super()._on_torque_cmd(v, msg)

    def out(self, i):
        """Return True when vehicle i's run failed (a fault of its node, or a timeout)."""
        return bool(self.failure[i]) or self._lockstep.timed_out[i]

    def fail(self, i, reason, why):
        """Fail vehicle i's run for reason: out of the handshake, the others fly on."""
        if self.done or self.out(i):
            return
        self.failure[i] = reason
        self._lockstep.timed_out[i] = True
        self.get_logger().error(f'{self.vehicles[i].name}: {reason}: {why}; its run failed, '
                                'the fleet goes on without it')
        if self.all_out() and not self.finished.done():
            self.finished.set_result(False)
        self._lockstep.step_when_answered()

    def reason(self, i):
        """Return vehicle i's failure reason, '' when its run went on to its end."""
        if self.failure[i]:
            return self.failure[i]
        return CONTROLLER_TIMEOUT if self._lockstep.timed_out[i] else ''

    def imu_matched(self, i):
        """Return True when vehicle i's imu (or imu/data_raw) writer has matched a reader."""
        return any(pub.topic_name.endswith(('/imu', '/imu/data_raw'))
                   and pub.get_subscription_count() > 0
                   for pub in self.vehicles[i].outputs.publishers())

    def hold_clock(self):
        """Keep the lockstep timeout's clock from running (the nodes are still starting)."""
        self._lockstep._offered_ns = None

    def start_clock(self):
        """Start the lockstep timeout's clock of the state awaited now."""
        self._lockstep._offered_ns = time.monotonic_ns()

    def all_out(self):
        """Return True when every vehicle's run failed."""
        return all(self.out(i) for i in range(self.fleet.n))


def _parameter(name, value):
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(value, list) and value and all(isinstance(v, int) and not isinstance(
            v, bool) for v in value):
        value = [float(v) for v in value]
    return Parameter(name, value=value)


class _Process:
    """A controller process in a process group of its own, and the vehicles it flies."""

    def __init__(self, args, vehicles, env, log):
        self.vehicles = vehicles
        self.process = None
        self.error = None
        try:
            self.process = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, env=env,
                                            start_new_session=True)
        except OSError as error:
            self.error = f'{type(error).__name__}: {error}'

    @property
    def pid(self):
        """Return the process id (its group's id), or None when it did not start."""
        return None if self.process is None else self.process.pid

    def ended(self):
        """Return True when the process does not run (ended, or never started)."""
        return self.process is None or self.process.poll() is not None

    def signal(self, sig):
        """Send sig to the process's group (nothing when the group is gone)."""
        if self.process is None:
            return
        try:
            os.killpg(self.process.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass


def _start(controller, names, params_files, domain, log_dir):
    """Start the fleet's controllers; return their _Processes."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    kind, target = controller
    made = []
    if kind == 'node':
        base = shlex.split(target)
        for i, (name, path) in enumerate(zip(names, params_files)):
            log = open(os.path.join(log_dir, f'{name}.log'), 'wb')
            args = base + ['--ros-args', '-r', f'__ns:=/{name}', '-p', 'use_sim_time:=true',
                           '--params-file', path]
            made.append(_Process(args, [i], env, log))
            log.close()
        return made
    spec = os.path.join(log_dir, 'nodes.json')
    with open(spec, 'w') as f:
        json.dump({'target': target, 'vehicles': [
            {'name': n, 'params_file': p} for n, p in zip(names, params_files)]}, f)
    log = open(os.path.join(log_dir, 'nodes.log'), 'wb')
    made.append(_Process([sys.executable, '-m', 'quad_attitude_sim.ros.node_host', spec],
                         list(range(len(names))), env, log))
    log.close()
    return made


# The fleet's watchdog: a process of its own that kills the controllers' groups (and
# removes their folder) if the process flying the fleet ends without ending them.
_WATCHDOG = """
import os, shutil, signal, sys, time
parent, folder, groups = int(sys.argv[1]), sys.argv[2], [int(g) for g in sys.argv[3:]]
signal.signal(signal.SIGINT, signal.SIG_IGN)
while os.getppid() == parent:
    time.sleep(0.25)
for group in groups:
    try:
        os.killpg(group, signal.SIGKILL)
    except OSError:
        pass
shutil.rmtree(folder, ignore_errors=True)
"""


def _watchdog(processes, folder):
    """Start the watchdog of the processes' groups (and folder); return its Popen or None."""
    groups = [str(p.pid) for p in processes if p.pid is not None]
    if not groups:
        return None
    return subprocess.Popen([sys.executable, '-c', _WATCHDOG, str(os.getpid()), folder,
                             *groups],
                            stdin=subprocess.DEVNULL, start_new_session=True)


def _end(processes):
    """End every process group: SIGINT, then SIGKILL after _END_S; reap them."""
    for p in processes:
        if not p.ended():
            p.signal(signal.SIGINT)
    deadline = time.monotonic() + _END_S
    for p in processes:
        if p.process is None:
            continue
        try:
            p.process.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
        # The whole group, the leader's children with it.
        p.signal(signal.SIGKILL)
        p.process.wait()


def _tail(path, lines=3):
    try:
        with open(path, 'rb') as f:
            text = f.read().decode(errors='replace')
    except OSError:
        return ''
    return ' | '.join(text.strip().splitlines()[-lines:])


def fly(controller, names, fleet_parameters, controller_parameters, steps, lockstep_timeout,
        startup_timeout, on_start=None):
    """
    Fly one fleet through its controller nodes; return what each vehicle did.

    controller: (kind, target), kind ``node`` (a command line) or ``node_class``
    (``module:Class``). names: the vehicles; fleet_parameters: fleet_sim's parameters
    {name: value} (lockstep is added); controller_parameters: per vehicle, its node's
    parameters {name: value} (written as its params file). steps: RK4 steps of each
    run. on_start(pids): called with the process ids once they are started. Returns
    {'orientation': (steps + 1, 4, N), 'saturated': (steps, N) bool, 'clamped',
    'diverged': (N,) bool, 'failure': N reasons ('' for a run that completed),
    'pids': the controller processes, 'logs': per vehicle the tail of its node's output
    when its run failed, 'stepping': (fleet steps, wall-clock s) from the first step to
    the last}.
    """
    import yaml
    context, domain = process_context()
    parameters = dict(fleet_parameters, vehicles=list(names), lockstep=True,
                      lockstep_timeout=float(lockstep_timeout))
    fleet = CampaignFleet(steps, context=context, parameter_overrides=[
        _parameter(k, v) for k, v in parameters.items()])
    fleet.get_logger().set_level(LoggingSeverity.WARN)
    executor = _executor(context)
    executor.add_node(fleet)
    processes = []
    with tempfile.TemporaryDirectory(prefix='quad_attitude_sim_fleet_') as log_dir:
        files = []
        for name, values in zip(names, controller_parameters):
            path = os.path.join(log_dir, f'{name}.yaml')
            with open(path, 'w') as f:
                yaml.safe_dump({'/**': {'ros__parameters': values}}, f, sort_keys=False)
            files.append(path)
        watchdog = None
        try:
            processes = _start(controller, names, files, domain, log_dir)
            watchdog = _watchdog(processes, log_dir)
            if on_start is not None:
                on_start([p.pid for p in processes if p.pid is not None])
            for p in processes:
                if p.error is not None:
                    for i in p.vehicles:
                        fleet.fail(i, NOT_STARTED, f'{controller[1]!r} did not start: '
                                   f'{p.error}')
            _supervise(fleet, executor, processes, startup_timeout)
        finally:
            _end(processes)
            if watchdog is not None:
                watchdog.kill()
                watchdog.wait()
            logs = {}
            for i, name in enumerate(names):
                if fleet.reason(i):
                    where = f'{name}.log' if controller[0] == 'node' else 'nodes.log'
                    logs[name] = _tail(os.path.join(log_dir, where))
            executor.shutdown()
            fleet.destroy_node()
    n = len(names)
    return {'orientation': fleet.orientation, 'saturated': fleet.saturated,
            'clamped': fleet.clamped.copy(), 'diverged': fleet.diverged.copy(),
            'failure': [fleet.reason(i) for i in range(n)],
            'pids': [p.pid for p in processes if p.pid is not None], 'logs': logs,
            'stepping': (fleet.fleet.step_count - 1, (fleet.last_ns - fleet.first_ns) / 1e9
                         if fleet.first_ns is not None else 0.0)}


def _executor(context):
    """
    Return the fleet's executor: rclpy's EventsExecutor (SingleThreadedExecutor: env single).

    A fleet's node has many entities; the EventsExecutor does not rebuild a wait set of
    them for every callback (always spun with a timeout, as rclpy 7.1.6's needs).
    """
    if os.environ.get('QUAD_ATTITUDE_SIM_EXECUTOR') == 'single':
        return SingleThreadedExecutor(context=context)
    from rclpy.experimental import EventsExecutor
    return EventsExecutor(context=context)


def _supervise(fleet, executor, processes, startup_timeout):
    """Spin the fleet until it is done or every run failed, watching the processes."""
    started = time.monotonic()
    gated = False
    fleet.hold_clock()
    next_check = 0.0
    while not (fleet.done or fleet.all_out()):
        # Bounded: rclpy's EventsExecutor must not be spun without a timeout.
        executor.spin_until_future_complete(fleet.finished, timeout_sec=_CHECK_S)
        now = time.monotonic()
        if now < next_check:
            continue
        next_check = now + _CHECK_S
        for p in processes:
            if p.process is None or p.process.poll() is None:
                continue
            for i in p.vehicles:
                code = p.process.returncode
                if fleet.taken[i] is None:
                    fleet.fail(i, NOT_STARTED, f'its node ended before its first answer '
                               f'(exit status {code})')
                else:
                    fleet.fail(i, CRASHED, f'its node ended mid-run (exit status {code})')
        if gated:
            continue
        waiting = [i for i in range(fleet.fleet.n)
                   if not fleet.out(i) and not fleet.imu_matched(i)]
        if not waiting:
            gated = True
            fleet.start_clock()
        elif now - started > startup_timeout:
            for i in waiting:
                fleet.fail(i, NOT_STARTED, f'its node did not read imu within startup_timeout '
                           f'({startup_timeout:g} s)')
            gated = True
            fleet.start_clock()
        else:
            fleet.hold_clock()
