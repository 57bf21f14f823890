"""
The demo: the study's time series, live over DDS, from the installed executables.

``demo`` (``make demo``) starts the installed ``attitude_sim`` and ``scenario``
executables as two processes, found in the ament index as ``ros2 run`` finds
them, so it needs neither ``ros2`` nor ``ros2 launch``. attitude_sim runs with
its shipped ``config/params.yaml`` from omega0 = [0, 0, 0.5] rad/s; scenario
runs with its shipped ``config/scenario.yaml`` (the phase-shifted sinusoid on
torque_cmd). A recorder node in this process subscribes to angular_velocity,
kinetic_energy, torque_cmd and disturbance, and to applied_torque and
angular_acceleration where the node publishes them, for ``--duration`` s. Then
it stops both processes with SIGINT, writes the study's Figs. 2-5 from what the
topics carried into ``--out`` (default ``out/demo``) and prints where they are.
Nothing is computed in place of a topic that never arrived: the summary says
so and the figure shows what exists.

``demo --closed-loop`` runs the closed loop instead: attitude_sim (real time,
from rest at level), attitude_controller (``config/attitude_controller.yaml``)
and scenario with ``config/scenario_closed_loop.yaml``, which publishes the
closed-loop study's attitude steps on attitude_setpoint and nothing on the
torque topics. From the recorded imu, torque_cmd and attitude_setpoint it
writes the closed-loop study's step-response figures and per-axis figures
(``--out``, default ``out/demo-closed-loop``), next to the offline study's
numbers for the same set-up.

Both modes also write every recorded topic, and the attitude for the viewers
(imu and pose; pose in the closed loop, where imu is recorded anyway), into
``demo.mcap`` in ``--out`` (:mod:`.bag`).
"""

import argparse
import csv
import os
import signal
import subprocess
import sys
import time

from ament_index_python.packages import (get_package_prefix, get_package_share_directory,
                                         PackageNotFoundError)
from geometry_msgs.msg import PoseStamped, QuaternionStamped, Vector3Stamped, WrenchStamped
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from . import figures, study
from .study import read_node_params, TIMESERIES_OMEGA0
from ..control import params as core_params
from ..control.closed_loop import run_closed_loop
from ..physics import quaternion
from ..ros import bag as bags
from ..ros.qos import QOS
from ..ros.scenario import parameter_values, read_params_file
from ..sim import profiles

__all__ = ['Recorder', 'main']

PACKAGE = 'quad_attitude_sim'
PROG = 'demo'
# Subscribers the scenario waits for on each topic: attitude_sim and the recorder.
SUBSCRIBERS = 2
# Wall seconds: for attitude_sim's first output, for a process to end after SIGINT,
# and for the last messages to arrive after the scenario ended.
START_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 10.0
TAIL_S = 0.25

# topic -> (message type, how to read its values, unit)
TOPICS = {
    'angular_velocity': (Vector3Stamped, lambda m: (m.vector.x, m.vector.y, m.vector.z),
                         'rad/s'),
    'kinetic_energy': (Float64, lambda m: (m.data,), 'J'),
    'applied_torque': (Vector3Stamped, lambda m: (m.vector.x, m.vector.y, m.vector.z), 'N m'),
    'angular_acceleration': (Vector3Stamped, lambda m: (m.vector.x, m.vector.y, m.vector.z),
                             'rad/s^2'),
    'torque_cmd': (Vector3Stamped, lambda m: (m.vector.x, m.vector.y, m.vector.z), 'N m'),
    'disturbance': (WrenchStamped, lambda m: (m.wrench.torque.x, m.wrench.torque.y,
                                              m.wrench.torque.z), 'N m'),
}
# Recorded into the bag only (no CSV, no figure): the attitude, for RViz and Foxglove.
BAG_ONLY = {'imu': Imu, 'pose': PoseStamped}
BAG_FILE = 'demo.mcap'
# attitude_sim's QoS with a recorder's deep queue: a loaded demo loses no message.
RECORD_QOS = QoSProfile(reliability=QOS.reliability, history=QOS.history,
                        depth=bags.RECORD_DEPTH)
# Topics the attitude_sim of this branch may not publish yet; the demo works without them.
OPTIONAL = ('applied_torque', 'angular_acceleration')


class DemoError(Exception):
    """The demo could not run; printed as one line."""


# The closed-loop run's topics: topic -> (message type, how to read it, unit).
CLOSED_LOOP_TOPICS = {
    'imu': (Imu, lambda m: (m.orientation.x, m.orientation.y, m.orientation.z,
                            m.orientation.w, m.angular_velocity.x, m.angular_velocity.y,
                            m.angular_velocity.z), 'quaternion [x, y, z, w], rad/s'),
    'torque_cmd': TOPICS['torque_cmd'],
    'applied_torque': TOPICS['applied_torque'],
    'attitude_setpoint': (QuaternionStamped, lambda m: (m.quaternion.x, m.quaternion.y,
                                                        m.quaternion.z, m.quaternion.w),
                          'quaternion [x, y, z, w]'),
}
# Into the closed loop's bag only: the attitude for RViz and Foxglove (imu is in the CSVs).
CLOSED_LOOP_BAG_ONLY = {'pose': PoseStamped}
# Subscribers the closed-loop scenario waits for on attitude_setpoint: controller, recorder.
CLOSED_LOOP_SUBSCRIBERS = 2


class Recorder:
    """
    A node that records every message of its topics (TOPICS) with its arrival time.

    For each topic, ``samples[topic]`` is a list of (arrival ns on the
    recorder's clock, header stamp ns or None, values tuple). Every message of
    the topics and of bag_only (topic -> message type, default BAG_ONLY) also
    goes into bag (a :class:`.bag.BagWriter`), the arrival time as its log time,
    each channel with its publishers' offered QoS and type hash.
    """

    def __init__(self, context, bag, namespace='', topics=None, bag_only=None):
        self.node = rclpy.create_node('demo_recorder', namespace=namespace or None,
                                      context=context)
        self.topics = TOPICS if topics is None else topics
        bag_only = BAG_ONLY if bag_only is None else bag_only
        self.samples = {topic: [] for topic in self.topics}
        clock = self.node.get_clock()
        kinds = {**{t: k for t, (k, _, _) in self.topics.items()}, **bag_only}
        for topic, kind in kinds.items():
            # Serialised as DDS carried it: the bag stores these bytes, the CSV decodes them.
            name = self.node.resolve_topic_name(topic)
            # The publishers' QoS and type hash are asked when the channel is written.
            bag.add_topic(name, bags.type_name_of(kind), self._publishers(name))
            then = (self._callback(topic, kind, self.topics[topic][1])
                    if topic in self.topics else None)
            self.node.create_subscription(
                kind, topic, bags.recording_callback(bag, name, clock, then), RECORD_QOS,
                raw=True)

    def _publishers(self, name):
        return lambda: self.node.get_publishers_info_by_topic(name)

    def _callback(self, topic, kind, read):
        store = self.samples[topic]

        def record(data, arrival_ns):
            msg = deserialize_message(data, kind)
            stamp = getattr(msg, 'header', None)
            stamp_ns = None if stamp is None else (
                stamp.stamp.sec * 1_000_000_000 + stamp.stamp.nanosec)
            store.append((arrival_ns, stamp_ns, read(msg)))
        return record

    def count(self, topic):
        """Return the number of messages recorded on topic."""
        return len(self.samples[topic])

    def series(self, topic, origin_ns):
        """Return (t in s since origin_ns, values of shape (n, k)) for arrivals at or after it."""
        rows = [(a, v) for a, _, v in self.samples[topic] if a >= origin_ns]
        if not rows:
            return None
        t = (np.array([a for a, _ in rows], dtype=np.int64) - origin_ns) * 1e-9
        return t, np.array([v for _, v in rows], dtype=float)


def _installed(name):
    try:
        path = os.path.join(get_package_prefix(PACKAGE), 'lib', PACKAGE, name)
    except PackageNotFoundError:
        raise DemoError(f'{PACKAGE} is not in the ament index: build it and source '
                        'install/setup.bash (make demo does both)') from None
    if not os.access(path, os.X_OK):
        raise DemoError(f'{path} is not an executable: rebuild the package')
    return path


def _config(name):
    return os.path.join(get_package_share_directory(PACKAGE), 'config', name)


def _vector_arg(values):
    return '[' + ','.join(repr(float(v)) for v in values) + ']'


def _parameter_args(values):
    """Return ['-p', 'name:=value', ...] with each value written as YAML reads it back."""
    def text(value):
        if isinstance(value, str):
            return f"'{value}'"       # quoted, so that off stays a string
        if isinstance(value, bool):
            return 'true' if value else 'false'
        if isinstance(value, float):
            return repr(value)
        if isinstance(value, (list, tuple)):
            return '[' + ','.join(text(v) for v in value) + ']'
        return str(value)
    return [arg for name, value in values.items() for arg in ('-p', f'{name}:={text(value)}')]


def _start(name, args, log_dir):
    log = open(os.path.join(log_dir, f'{name}.log'), 'w')
    process = subprocess.Popen([_installed(name), '--ros-args', *args], stdout=log,
                               stderr=subprocess.STDOUT)
    process.log = log
    return process


def _scenario_done(recorder, duration):
    """Return True once the recorder has the zero torque that scenario sends at its end."""
    torques = recorder.samples['torque_cmd']
    if not torques:
        return False
    _, stamp, values = torques[-1]
    return values == (0.0, 0.0, 0.0) and stamp - torques[0][1] >= duration * 1e9


def _stop(process, wait_s=0.0):
    """
    Give process wait_s s to end by itself, then SIGINT it; kill it if that fails too.

    Return its exit status.
    """
    if wait_s > 0.0:
        try:
            process.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            pass
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    process.log.close()
    return process.returncode


def _shut_down(processes, executor, recorder, context, bag):
    """
    Stop processes ({name: Popen}, in start order) last first, then close the recorder.

    scenario gets STOP_TIMEOUT_S to send its zeros and end; the others are
    signalled at once. Returns {name: exit status}.
    """
    # A topic that had no message yet gets its channel while its publishers still exist.
    bag.write_channels()
    codes = {name: _stop(p, STOP_TIMEOUT_S if name == 'scenario' else 0.0)
             for name, p in reversed(list(processes.items()))}
    executor.shutdown()
    recorder.node.destroy_node()
    rclpy.try_shutdown(context=context)
    bag.close()
    return codes


def _check_exits(codes, out):
    """Raise DemoError naming the first process that exited with a non-zero status."""
    for name, code in codes.items():
        if code != 0:
            raise DemoError(f'{name} exited with status {code}: see {out}/{name}.log')


def _log_tail(process, lines=5):
    with open(process.log.name) as f:
        return ''.join(f.readlines()[-lines:]).strip()


def _spin_until(executor, predicate, timeout_s, tick=None):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
        if tick is not None:
            tick()
    return True


class _ProgressLine:
    """Print a progress line about once a second (in place on a terminal)."""

    def __init__(self, recorder, duration, stream=sys.stdout):
        self._recorder, self._duration, self._stream = recorder, duration, stream
        self._start = None
        self._next = 0.0
        self._tty = stream.isatty()

    def __call__(self):
        if self._start is None:
            if not self._recorder.count('torque_cmd'):
                return
            self._start = time.monotonic()
        elapsed = time.monotonic() - self._start
        if elapsed < self._next:
            return
        self._next += 1.0
        counts = ', '.join(f'{self._recorder.count(t)} {t}' for t in
                           ('angular_velocity', 'kinetic_energy', 'torque_cmd'))
        line = f'recording {min(elapsed, self._duration):4.1f} / {self._duration:g} s: {counts}'
        print(('\r' + line) if self._tty else line, end='' if self._tty else '\n',
              file=self._stream, flush=True)

    def done(self):
        if self._tty:
            print(file=self._stream)


def _bag_line(bag):
    return (f'{bag.message_count} messages on {len(bag.counts)} topics written to {bag.path} '
            '(MCAP: ros2 bag, Foxglove, PlotJuggler)')


def _write_csv(path, recorder, topic, origin_ns):
    unit = recorder.topics[topic][2]
    rows = recorder.samples[topic]
    names = ['data'] if topic == 'kinetic_energy' else [f'{topic}_{a}' for a in figures.AXES]
    if topic == 'imu':
        names = [f'orientation_{a}' for a in 'xyzw'] + [f'angular_velocity_{a}'
                                                        for a in figures.AXES]
        unit = None
    elif topic == 'attitude_setpoint':
        names, unit = [f'quaternion_{a}' for a in 'xyzw'], None
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f)
        # Stamps stay integer nanoseconds: a float of seconds since 1970 keeps only 0.2 us.
        writer.writerow(['t [s]', 'stamp [ns]'] + [
            f'{n} [{unit or ("rad/s" if "angular_velocity" in n else "1")}]' for n in names])
        for arrival, stamp, values in rows:
            writer.writerow([repr((arrival - origin_ns) * 1e-9),
                             '' if stamp is None else str(stamp),
                             *(repr(float(v)) for v in values)])
    return path


def record(duration, out, namespace='', omega0=TIMESERIES_OMEGA0, stream=sys.stdout):
    """
    Run attitude_sim and scenario for duration s, record the topics, write the figures.

    Returns (summary lines, {figure name: path}, exit status of the children).
    """
    os.makedirs(out, exist_ok=True)
    node_params = _config('params.yaml')
    scenario_params = _config('scenario.yaml')
    scenario = read_params_file(scenario_params, duration=duration)
    sim_params = read_node_params(node_params)
    remap = ['-r', f'__ns:={namespace}'] if namespace else []

    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    bag = bags.BagWriter(os.path.join(out, BAG_FILE))
    recorder = Recorder(context, bag, namespace)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(recorder.node)
    sim = scen = None
    try:
        sim = _start('attitude_sim', ['--params-file', node_params, '-p',
                                      f'initial_angular_velocity:={_vector_arg(omega0)}',
                                      *remap], out)
        print(f'started attitude_sim (pid {sim.pid}), waiting for its output', file=stream,
              flush=True)
        # Discovery is per pair of endpoints: the recorder must be receiving before t = 0.
        if not _spin_until(executor, lambda: recorder.count('angular_velocity') > 0
                           or sim.poll() is not None, START_TIMEOUT_S) or sim.poll() is not None:
            raise DemoError('attitude_sim published nothing on angular_velocity: '
                            + _log_tail(sim))
        # scenario's t = 0 waits for the subscriptions of attitude_sim and the recorder.
        scen = _start('scenario', ['--params-file', scenario_params,
                                   '-p', f'duration:={float(duration)!r}',
                                   '-p', f'wait_for_subscribers:={SUBSCRIBERS}', *remap], out)
        print(f'started scenario (pid {scen.pid}): {scenario.torque_cmd.describe()} on '
              f'torque_cmd at {scenario.rate:g} Hz for {duration:g} s', file=stream, flush=True)
        progress = _ProgressLine(recorder, duration, stream)

        def over():
            return (sim.poll() is not None or scen.poll() is not None
                    or _scenario_done(recorder, duration))
        ended = _spin_until(executor, over, START_TIMEOUT_S + duration, progress)
        progress.done()
        if sim.poll() is not None:
            raise DemoError(f'attitude_sim ended early (status {sim.returncode}): '
                            + _log_tail(sim))
        if not ended:
            raise DemoError('scenario did not end by itself: ' + _log_tail(scen))
        # The steps that follow the final zeros are still on their way.
        _spin_until(executor, lambda: False, TAIL_S)
    finally:
        codes = _shut_down({name: p for name, p in (('attitude_sim', sim), ('scenario', scen))
                            if p is not None}, executor, recorder, context, bag)
    _check_exits(codes, out)
    if not recorder.count('torque_cmd'):
        raise DemoError('no torque_cmd message arrived from scenario')
    origin = recorder.samples['torque_cmd'][0][0]

    summary = [f'{name} exited cleanly (status 0)' for name in codes]
    summary.append(_bag_line(bag))
    data = {topic: recorder.series(topic, origin) for topic in TOPICS}
    for topic in TOPICS:
        n = recorder.count(topic)
        if n:
            path = _write_csv(os.path.join(out, topic + '.csv'), recorder, topic, origin)
            summary.append(f'{topic}: {n} messages, written to {path}')
        else:
            summary.append(f'{topic}: no message arrived'
                           + (' (this attitude_sim does not publish it)'
                              if topic in OPTIONAL else ''))
    setup = (f'live over DDS: attitude_sim (RK4 h = {sim_params.step_size:g} s, zero-order hold, '
             f'rate clamp +-{profiles.describe_vector(sim_params.max_angular_velocity)} rad/s), '
             f'omega0 = {profiles.describe_vector(omega0)} rad/s\nscenario: '
             f'{scenario.torque_cmd.describe()} on torque_cmd at {scenario.rate:g} Hz')
    written = figures.timeseries_figures(
        out, setup, figures.Timeseries(
            angular_velocity=data['angular_velocity'], torque=data['applied_torque'],
            torque_cmd=data['torque_cmd'], angular_acceleration=data['angular_acceleration'],
            kinetic_energy=(None if data['kinetic_energy'] is None else
                            (data['kinetic_energy'][0], data['kinetic_energy'][1][:, 0]))),
        energy_note=' (not conserved: the torques do work)',
        xlabel='Time since the first torque_cmd arrived (s)')
    if data['applied_torque'] is None and 'torque' in written:
        summary.append('Fig. 3 shows the commanded torque (torque_cmd): applied_torque never '
                       'arrived')
    for name in figures.TIMESERIES_FILES:
        if name not in written:
            summary.append(f'Fig. for {name} not written: its topic never arrived')
    if data['kinetic_energy'] is not None:
        e = data['kinetic_energy'][1][:, 0]
        summary.append(f'kinetic energy between {e.min():.6g} and {e.max():.6g} J: not '
                       'conserved, the torques do work')
    return summary, written, codes


def _stamped_series(recorder, topic, origin_ns):
    """Return (t in s of the header stamps since origin_ns, values (n, k)), or None."""
    rows = sorted({stamp: values for _, stamp, values in recorder.samples[topic]}.items())
    if not rows:
        return None
    t = (np.array([s for s, _ in rows], dtype=np.int64) - origin_ns) * 1e-9
    return t, np.array([v for _, v in rows], dtype=float)


def record_closed_loop(duration, out, namespace='', stream=sys.stdout):
    """
    Run attitude_sim, attitude_controller and scenario (attitude steps) for duration s.

    Records imu, torque_cmd, applied_torque and attitude_setpoint (CSVs, and
    with pose into the bag), writes the closed-loop step-response figures and
    per-axis figures from them, and returns (summary lines, {figure name: path},
    exit status of the children).
    """
    os.makedirs(out, exist_ok=True)
    node_params = _config('params.yaml')
    controller_params = _config('attitude_controller.yaml')
    scenario_params = _config('scenario_closed_loop.yaml')
    scenario = read_params_file(scenario_params, duration=duration)
    sim_params = read_node_params(node_params)
    controller = read_node_params(controller_params, 'attitude_controller',
                                  core_params.validate_controller, 'config')
    remap = ['-r', f'__ns:={namespace}'] if namespace else []

    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    bag = bags.BagWriter(os.path.join(out, BAG_FILE))
    recorder = Recorder(context, bag, namespace, CLOSED_LOOP_TOPICS, CLOSED_LOOP_BAG_ONLY)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(recorder.node)
    processes = {}
    try:
        processes['attitude_sim'] = sim = _start(
            'attitude_sim', ['--params-file', node_params, *remap], out)
        processes['attitude_controller'] = control = _start(
            'attitude_controller', ['--params-file', controller_params, *remap], out)
        print(f'started attitude_sim (pid {sim.pid}) and attitude_controller (pid '
              f'{control.pid}), waiting for the loop to close', file=stream, flush=True)

        def alive():
            return all(p.poll() is None for p in processes.values())
        # The loop is closed once the controller answers imu (torque_cmd arrives), and the
        # recording holds it once imu and applied_torque arrive too: each reader of the
        # recorder matches on its own, so the scenario's steps start after all three.

        def recording():
            return all(recorder.count(topic) > 0
                       for topic in ('torque_cmd', 'imu', 'applied_torque'))
        if not _spin_until(executor, lambda: recording() or not alive(),
                           START_TIMEOUT_S) or not alive():
            raise DemoError('the loop did not close: ' + _log_tail(sim) + ' / '
                            + _log_tail(control))
        # Every value as -p too: a params file's node key (scenario:) matches no node in a
        # namespace, and the schedule must reach scenario wherever it runs.
        values = dict(parameter_values(scenario), wait_for_subscribers=CLOSED_LOOP_SUBSCRIBERS)
        processes['scenario'] = scen = _start(
            'scenario', ['--params-file', scenario_params, *_parameter_args(values), *remap],
            out)
        print(f'started scenario (pid {scen.pid}): {scenario.attitude_setpoint.describe()} on '
              f'attitude_setpoint at {scenario.rate:g} Hz for {duration:g} s', file=stream,
              flush=True)
        ended = _spin_until(executor, lambda: scen.poll() is not None or sim.poll() is not None
                            or control.poll() is not None, START_TIMEOUT_S + duration)
        if not ended or scen.poll() is None:
            raise DemoError('scenario did not end by itself: ' + _log_tail(scen))
        _spin_until(executor, lambda: False, TAIL_S)
    finally:
        codes = _shut_down(processes, executor, recorder, context, bag)
    _check_exits(codes, out)
    if not recorder.count('attitude_setpoint'):
        raise DemoError('no attitude_setpoint message arrived from scenario')
    # t = 0 is scenario's start: its first message carries that instant as its stamp.
    origin = min(stamp for _, stamp, _ in recorder.samples['attitude_setpoint'])
    summary = [f'{name} exited cleanly (status 0)' for name in codes]
    summary.append(_bag_line(bag))
    for topic in CLOSED_LOOP_TOPICS:
        n = recorder.count(topic)
        if n:
            path = _write_csv(os.path.join(out, topic + '.csv'), recorder, topic, origin)
            summary.append(f'{topic}: {n} messages, written to {path}')
        else:
            summary.append(f'{topic}: no message arrived')

    imu = _stamped_series(recorder, 'imu', origin)
    setpoints = _stamped_series(recorder, 'attitude_setpoint', origin)
    torques = _stamped_series(recorder, 'torque_cmd', origin)
    t, values = imu
    euler = quaternion.to_euler_array(values[:, :4])
    saturated = None
    if torques is not None:
        # One torque_cmd per imu, stamped with its stamp: saturated where it is at the limit.
        limit = np.array(controller.max_torque)
        at_limit = {round(ts * 1e9): np.abs(v) >= limit for ts, v in zip(*torques)}
        saturated = np.array([at_limit.get(round(ti * 1e9), np.zeros(3, dtype=bool))
                              for ti in t])
    # The figures' t = 0 is the recording's start (its first stamp on any topic), so that
    # every axis starts at 0; the metrics and CSVs keep scenario's start as their t = 0.
    first = min(min(stamp for _, stamp, _ in recorder.samples[topic])
                for topic in ('imu', 'torque_cmd', 'attitude_setpoint')
                if recorder.samples[topic])
    shift = (origin - first) * 1e-9
    line = (f'live over DDS: attitude_sim (real time, RK4 h = {sim_params.step_size:g} s) and '
            f'attitude_controller, {study._controller_line(controller)}\nscenario: '
            f'{scenario.attitude_setpoint.describe()}; it started at t = {shift:.2f} s')
    written = figures.closed_loop_figures(
        out, line, figures.ClosedLoop(
            t + shift, euler,
            euler_setpoint=None if setpoints is None else (
                setpoints[0] + shift, quaternion.to_euler_array(setpoints[1])),
            rates=values[:, 4:7],
            torque=None if torques is None else (torques[0] + shift, torques[1]),
            max_torque=controller.max_torque), xlabel="Time since the recording's start (s)")
    times = scenario.attitude_setpoint.step_times()
    rows = study.step_metrics(t, euler, saturated, study.STEP_ANGLE, times, end=duration)
    written['metrics'] = study.write_metrics_csv(os.path.join(out, 'closed_loop_metrics.csv'),
                                                 rows)
    # The same set-up offline, for comparison: the study's figures of the same steps.
    offline = run_closed_loop(sim_params, controller, round(duration / sim_params.step_size),
                              attitude_setpoint=scenario.attitude_setpoint)
    offline_rows = study.step_metrics(offline.time, quaternion.to_euler_array(
        offline.orientation), offline.saturated, study.STEP_ANGLE, times, end=duration)
    for live, ideal in zip(rows, offline_rows):
        summary.append('live    ' + study._metric_text(live))
        summary.append('offline ' + study._metric_text(ideal))
    return summary, written, codes


def main(argv=None):
    """Run the demo; return the exit status."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Run attitude_sim and scenario over DDS, record the topics, '
                               "and plot the study's Figs. 2-5 from them.")
    parser.add_argument('--closed-loop', action='store_true',
                        help='run attitude_sim with attitude_controller and the attitude steps '
                             'of the closed-loop study instead, and plot the step responses')
    parser.add_argument('--duration', type=float, metavar='S',
                        help='seconds of the scenario to record (default: 10; with '
                             f"--closed-loop {study.DURATIONS['closed-loop']:g})")
    parser.add_argument('--out', metavar='DIR',
                        help='folder for figures, CSVs, the MCAP bag and logs (default: '
                             'out/demo, with --closed-loop out/demo-closed-loop)')
    parser.add_argument('--namespace', default='', metavar='NS',
                        help='ROS namespace for both nodes and their topics (default: none)')
    args = parser.parse_args(argv)
    if args.duration is None:
        args.duration = study.DURATIONS['closed-loop'] if args.closed_loop else 10.0
    if args.out is None:
        args.out = os.path.join('out', 'demo-closed-loop' if args.closed_loop else 'demo')
    if not (args.duration > 0 and args.duration < float('inf')):
        print(f'{PROG}: error: --duration must be finite and > 0 (s), got {args.duration}',
              file=sys.stderr)
        return 2
    try:
        run = record_closed_loop if args.closed_loop else record
        summary, written, _ = run(args.duration, args.out, args.namespace)
    except DemoError as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted; the nodes were stopped', file=sys.stderr)
        return 130
    for line in summary:
        print(line)
    print(f'figures in {os.path.abspath(args.out)}:')
    for path in written.values():
        print(f'  {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
