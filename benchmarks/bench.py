"""
Benchmarks, each against a baseline measured in the same run: ``make bench``.

Core (in this process, repeats interleaved so that load on the machine falls
on every variant alike):

* ``rk4_step_us``: one single-body zero-order-hold RK4 step through
  :func:`rigid_body.rk4_step`, against the same step written the way the
  reference study writes it (a new numpy array per derivative evaluation,
  numpy arithmetic on 3-vectors) and against a hand-unrolled plain-float loop,
  the floor for Python. Each is timed over a trajectory of many steps.
* ``simulator_step_us``: :meth:`Simulator.step` (torque held, nothing saturated;
  ideal plant, and as extra rows the lag, the tensor, a torque-free run) against
  bare :func:`rigid_body.rk4_step_attitude`, the same way (``benchmarks/step.py``).
* ``batch_ns_per_body_step``: :func:`rigid_body.simulate` on N bodies
  (``record=False``) against a straightforward numpy RK4 over (N, 3) arrays
  that allocates temporaries freely.

Node (the installed attitude_sim executable as a subprocess, measured by a
probe node in this process over DDS, on a ROS domain claimed for this run and
localhost discovery):

* ``node_free_run_steps_per_s``: real_time_factor 0.0, every default topic
  published every step; the probe counts steps from the stamps of the
  angular_velocity messages it receives (stamps are exact multiples of
  step_size, so a message the probe is too slow to take does not hide a step).
* ``node_realtime_cpu_percent``, ``timer_jitter_ms``, ``latency_ms``: the
  default 80 Hz (and the same at 1 kHz, step_size 0.001 s, under
  ``node_realtime_1khz``); CPU of the node process (all its threads) from psutil,
  first with angular_velocity subscribed and nothing else (the target's set-up),
  then, as ``node_realtime_cpu_percent_commanded``, while commands arrive and
  applied_torque is subscribed too (the latency's set-up);
  |spacing - step_size| of consecutive angular_velocity messages by their DDS
  source timestamps, i.e. when the node published them (the same by arrival
  time at the probe is kept as an extra); and the time from publishing a
  torque_cmd to receiving the first angular_velocity of the step that applied
  it (identified by the applied_torque of the same stamp).

Floors (``benchmarks/floors.py``): bare rclpy processes spun as the node is
spun, measured right beside it in the same run: publishing 1 Vector3Stamped, or
the node's 5 messages, per iteration in the node's free-run slice loop; an empty
timer at 80 Hz and at 1 kHz. The node's figures divided by them are the ratios
that the targets (issue 12) are written in; other benchmarks may add their own
floors and ratios (``report['floors']``, ``report['ratios']``): the lockstep
closed loop of attitude_sim and attitude_controller against two bare processes
bouncing a Vector3Stamped (``benchmarks/closed_loop.py``) is one. The
compiled kernel and the Gymnasium environments (``benchmarks/kernel.py``) and
the fleet (``benchmarks/fleet.py``: the largest N of vehicles that fleet_sim
keeps in real time at 80 Hz, every vehicle observed, and its memory against
one attitude_sim) add theirs.

Prints a table (median, min, max over repeats, each floor and each ratio, the
targets) and writes the figures as JSON. ``--profile DIR`` instead runs the same
workloads under cProfile and prints where the time goes.
"""

import argparse
import cProfile
import json
import math
import operator
import os
import platform
import pstats
import struct
import sys
import time

from geometry_msgs.msg import Vector3Stamped
import numpy as np
import psutil
from quad_attitude_sim.physics import rigid_body
from quad_attitude_sim.ros.attitude_sim import QOS
from quad_attitude_sim.ros.domain import claim_domain
from quad_attitude_sim.ros.testing import installed_config, NodeProcess, Probe
from quad_attitude_sim.sim import params
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from . import closed_loop, fleet, floors, kernel, step

PACKAGE = 'quad_attitude_sim'
STUDY_J = (0.002, 0.002, 0.004)
OMEGA0 = (1.0, -2.0, 0.5)
# Small enough that a long trajectory stays bounded (about 1 rad/s gained per 20 s).
TORQUE = (1e-4, -1e-4, 5e-5)
DEFAULTS = params.defaults()
STEP_NS = DEFAULTS.step_ns
H = STEP_NS / 1e9

# Ratio keys of the node against its floors (report['ratios']).
FREE_RUN_RATIO = 'node free run / publish floor 1 topic'
FREE_RUN_ALL_RATIO = 'node free run all outputs / publish floor 5 topics'
CPU_RATIO = 'node CPU 80 Hz / timer floor 80 Hz'
CPU_1KHZ_RATIO = 'node CPU 1 kHz / timer floor 1 kHz'
# The rates of the real-time runs, with the keys of their raw results.
REALTIME_RUNS = (('80 Hz', '80hz', 'realtime', CPU_RATIO),
                 ('1 kHz', '1khz', 'realtime_1khz', CPU_1KHZ_RATIO))
# Written by the lockstep closed-loop benchmark (issue 9, benchmarks/closed_loop.py).
CLOSED_LOOP_RATIO = closed_loop.RATIO_KEY

# Targets (issues 5 and 12): (figure, relation, limit, what it says). The node's are
# ratios to rclpy floors of the same run; jitter and latency are absolute.
TARGETS = (
    ('rk4_step project / numpy_baseline', '<=', 0.1, 'project <= numpy_baseline / 10'),
    ('rk4_step project / plain_float', '<=', 2.5, 'project <= 2.5 x plain_float'),
    ('batch N=100000 project / numpy_naive', '<=', 0.5, 'project <= numpy_naive / 2'),
    (step.RATIO, '<=', 1.5, '<= 1.5 x bare rk4_step_attitude'),
    (FREE_RUN_RATIO, '>=', 0.5, '>= 0.5 x bare node publishing 1 Vector3Stamped'),
    (FREE_RUN_ALL_RATIO, '>=', 0.7, '>= 0.7 x bare node publishing the same 5'),
    (CLOSED_LOOP_RATIO, '>=', 0.8, '>= 0.8 x two-process Vector3Stamped bounce'),
    (CPU_RATIO, '<=', 2.0, '<= 2 x empty 80 Hz timer node'),
    (CPU_1KHZ_RATIO, '<=', 2.0, '<= 2 x empty 1 kHz timer node'),
    ('timer jitter p99 ms', '<=', 2.0, 'p99 <= 2 ms (80 Hz)'),
    ('latency p99 ms', '<=', H * 1e3 + 2.0,
     f'p99 <= step_size + 2 ms = {H * 1e3 + 2.0:g} ms (80 Hz)'),
)
# The 1 kHz real-time run (a PX4 or Crazyflie rate loop's rate).
STEP_1KHZ = 0.001

FULL = {
    'rk4_steps': 20_000, 'rk4_repeats': 7, 'step_steps': 5_000, 'step_repeats': 31,
    'batch_sizes': (1_000, 100_000, 1_000_000), 'batch_body_steps': 4_000_000,
    'batch_repeats': 5,
    'free_warmup_s': 1.0, 'free_windows': 5, 'free_window_s': 1.0,
    'rt_warmup_s': 1.0, 'rt_windows': 4, 'rt_window_s': 5.0, 'floor_s': 8.0,
    'rt_1khz_windows': 2, 'rt_1khz_window_s': 5.0,
    'closed_loop': closed_loop.FULL,
}
# A moment of each, for the smoke test: it proves the benchmarks run, not how fast.
SMOKE = {
    'rk4_steps': 300, 'rk4_repeats': 2, 'step_steps': 300, 'step_repeats': 2,
    'batch_sizes': (10, 300), 'batch_body_steps': 3_000, 'batch_repeats': 2,
    'free_warmup_s': 0.2, 'free_windows': 2, 'free_window_s': 0.3,
    # An empty 80 Hz timer uses about 2 % of a core: 2 s are enough CPU ticks to count.
    'rt_warmup_s': 0.2, 'rt_windows': 2, 'rt_window_s': 0.6, 'floor_s': 2.0,
    'rt_1khz_windows': 2, 'rt_1khz_window_s': 0.6,
    'closed_loop': closed_loop.SMOKE,
}


# Statistics ------------------------------------------------------------------

def stats(values):
    """Return median, min, max and count of a list of numbers."""
    values = [float(v) for v in values]
    if not values:
        return {'median': math.nan, 'min': math.nan, 'max': math.nan, 'n': 0}
    return {'median': float(np.median(values)), 'min': min(values), 'max': max(values),
            'n': len(values)}


def percentiles(values):
    """Return the p50 and p99 of a list of numbers (NaN when empty)."""
    if len(values) == 0:
        return {'p50': math.nan, 'p99': math.nan}
    p50, p99 = np.percentile(values, [50, 99])
    return {'p50': float(p50), 'p99': float(p99)}


def _interleaved(variants, repeats, warmup=1):
    """
    Time each variant repeats times, round-robin, after warm-up runs.

    variants maps a name to a function of no arguments; returns (seconds per
    run by name, the last result by name).
    """
    results = {}
    for _ in range(warmup):
        for name, run in variants.items():
            results[name] = run()
    seconds = {name: [] for name in variants}
    for _ in range(repeats):
        for name, run in variants.items():
            start = time.perf_counter()
            results[name] = run()
            seconds[name].append(time.perf_counter() - start)
    return seconds, results


# Single-body RK4 ---------------------------------------------------------------

def study_rhs(w, J, tau):
    """Euler's equations as the reference study writes them: a new numpy array each call."""
    return np.array([(tau[0] + (J[1] - J[2]) * w[1] * w[2]) / J[0],
                     (tau[1] + (J[2] - J[0]) * w[2] * w[0]) / J[1],
                     (tau[2] + (J[0] - J[1]) * w[0] * w[1]) / J[2]])


def study_rk4_step(w, J, tau, h):
    """Take one RK4 step the study's way: numpy arithmetic on 3-vectors."""
    k1 = study_rhs(w, J, tau)
    k2 = study_rhs(w + h / 2 * k1, J, tau)
    k3 = study_rhs(w + h / 2 * k2, J, tau)
    k4 = study_rhs(w + h * k3, J, tau)
    return w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def project_steps(n, omega, inertia, torque, h):
    """Take n steps through the public core API; return the final omega."""
    step = rigid_body.rk4_step
    for _ in range(n):
        omega = step(omega, inertia, torque, h)
    return tuple(omega)


def numpy_steps(n, omega, inertia, torque, h):
    """Take n steps of :func:`study_rk4_step`; return the final omega."""
    w, inertia, torque = np.array(omega), np.array(inertia), np.array(torque)
    for _ in range(n):
        w = study_rk4_step(w, inertia, torque, h)
    return tuple(w.tolist())


def plain_float_steps(n, omega, inertia, torque, h):
    """Take n steps hand-unrolled on local floats: the floor for Python."""
    wx, wy, wz = omega
    jx, jy, jz = inertia
    tx, ty, tz = torque
    cx, cy, cz = jy - jz, jz - jx, jx - jy
    half, sixth = 0.5 * h, h / 6.0
    for _ in range(n):
        a1x = (tx + cx * wy * wz) / jx
        a1y = (ty + cy * wz * wx) / jy
        a1z = (tz + cz * wx * wy) / jz
        bx, by, bz = wx + half * a1x, wy + half * a1y, wz + half * a1z
        a2x = (tx + cx * by * bz) / jx
        a2y = (ty + cy * bz * bx) / jy
        a2z = (tz + cz * bx * by) / jz
        bx, by, bz = wx + half * a2x, wy + half * a2y, wz + half * a2z
        a3x = (tx + cx * by * bz) / jx
        a3y = (ty + cy * bz * bx) / jy
        a3z = (tz + cz * bx * by) / jz
        bx, by, bz = wx + h * a3x, wy + h * a3y, wz + h * a3z
        a4x = (tx + cx * by * bz) / jx
        a4y = (ty + cy * bz * bx) / jy
        a4z = (tz + cz * bx * by) / jz
        wx = wx + sixth * (a1x + 2.0 * a2x + 2.0 * a3x + a4x)
        wy = wy + sixth * (a1y + 2.0 * a2y + 2.0 * a3y + a4y)
        wz = wz + sixth * (a1z + 2.0 * a2z + 2.0 * a3z + a4z)
    return (wx, wy, wz)


def bench_rk4_step(steps, repeats):
    """Return microseconds per single-body step for the project, the study's numpy, floats."""
    variants = {
        name: (lambda f=f: f(steps, OMEGA0, STUDY_J, TORQUE, H))
        for name, f in (('project', project_steps), ('numpy_baseline', numpy_steps),
                        ('plain_float', plain_float_steps))}
    seconds, finals = _interleaved(variants, repeats)
    result = {name: stats([s / steps * 1e6 for s in seconds[name]]) for name in variants}
    result['steps'] = steps
    # All three do the same operations in the same order, so they must agree to the bit.
    result['same_bits'] = len(set(finals.values())) == 1
    return result


# Batch ---------------------------------------------------------------------------

def naive_rhs(w, J, tau):
    """Euler's equations over (N, 3) arrays, a fresh array per operation."""
    return np.stack([(tau[:, 0] + (J[1] - J[2]) * w[:, 1] * w[:, 2]) / J[0],
                     (tau[:, 1] + (J[2] - J[0]) * w[:, 2] * w[:, 0]) / J[1],
                     (tau[:, 2] + (J[0] - J[1]) * w[:, 0] * w[:, 1]) / J[2]], axis=1)


def numpy_naive_simulate(omega0, inertia, torque, h, steps):
    """Integrate (N, 3) bodies with a straightforward numpy RK4; return the final omega."""
    w, J = np.array(omega0), np.asarray(inertia)
    for _ in range(steps):
        k1 = naive_rhs(w, J, torque)
        k2 = naive_rhs(w + h / 2 * k1, J, torque)
        k3 = naive_rhs(w + h / 2 * k2, J, torque)
        k4 = naive_rhs(w + h * k3, J, torque)
        w = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return w


def bench_batch(sizes, body_steps, repeats):
    """
    Return ns per body and step, project against the naive numpy RK4, for each N.

    Issue 5's figure: since the compiled kernel (issue 11) it is the kernel benchmark's
    workload without the old in-place loop, run at this benchmark's sizes.
    """
    return kernel.bench_kernel(sizes, body_steps, repeats, inplace=False)


# Node over DDS --------------------------------------------------------------------

def probe_node(domain, namespace):
    """Return a bare probe node in a private context on domain: no publisher, no subscription."""
    return Probe(namespace=namespace, domain=domain, name='bench_probe', record=False,
                 inputs=False)


def program(code, *args):
    """Return the command line that runs Python code (a string) with args, then --ros-args."""
    return [sys.executable, '-c', code, *args, '--ros-args']


def _namespace(name):
    return f'/bench_{os.getpid()}_{name}'


def stamp_ns_of_raw(data):
    """Return header.stamp in ns of a serialized stamped message (CDR, little-endian)."""
    if data[1] == 1:    # encapsulation CDR_LE: int32 sec and uint32 nanosec follow it
        sec, nanosec = struct.unpack_from('<iI', data, 4)
    else:
        stamp = deserialize_message(data, Vector3Stamped).header.stamp
        sec, nanosec = stamp.sec, stamp.nanosec
    return sec * 1_000_000_000 + nanosec


def _steps_between(arrivals, start_ns, end_ns):
    """Count steps between two wall instants from the last stamp received before each."""
    before = [s for t, s in arrivals if t <= start_ns]
    until = [s for t, s in arrivals if t <= end_ns]
    if not before or not until:
        return math.nan, 0
    received = sum(1 for t, _ in arrivals if start_ns < t <= end_ns)
    return (until[-1] - before[-1]) / STEP_NS, received


def _machine_load():
    return {'loadavg_1min': os.getloadavg()[0], 'cpu_percent_all_cores': psutil.cpu_percent()}


def bench_node_free_run(domain, warmup_s, windows, window_s, profile_path=None):
    """
    Measure free-run steps per wall second as a probe in this process counts them.

    Phase 1: the probe subscribes to angular_velocity only (the topic it counts);
    phase 2: it subscribes to all five output topics, so that every publish of
    every step is delivered to a reader in another process.
    """
    arrivals = []

    def on_omega(data):
        arrivals.append((time.monotonic_ns(), stamp_ns_of_raw(data)))

    counts = {}

    def counter(topic):
        counts[topic] = 0

        def count(_):
            counts[topic] += 1
        return count

    namespace = _namespace('free_run')
    result = {}
    with NodeProcess('--params-file', installed_config(), '-p', 'real_time_factor:=0.0',
                     namespace=namespace, domain=domain, profile_path=profile_path) as node, \
            probe_node(domain, namespace) as probe:
        probe.node.create_subscription(Vector3Stamped, 'angular_velocity', on_omega, QOS,
                                       raw=True)
        probe.spin_until(lambda: arrivals, 30.0, 'angular_velocity', node)
        for phase in ('angular_velocity_subscribed', 'all_topics_subscribed'):
            if phase == 'all_topics_subscribed':
                for topic, msg_type in (('angular_acceleration', Vector3Stamped),
                                        ('applied_torque', Vector3Stamped), ('imu', Imu),
                                        ('kinetic_energy', Float64)):
                    probe.node.create_subscription(msg_type, topic, counter(topic), QOS,
                                                   raw=True)
                probe.spin_until(lambda: all(counts.values()), 10.0, 'other topics', node)
            load = _machine_load()
            probe.spin_for(warmup_s)
            marks = [time.monotonic_ns()]
            cpu = [node.cpu_seconds()]
            for _ in range(windows):
                probe.spin_for(window_s)
                marks.append(time.monotonic_ns())
                cpu.append(node.cpu_seconds())
            rates, received = [], []
            for a, b in zip(marks, marks[1:]):
                steps, got = _steps_between(arrivals, a, b)
                rates.append(steps / ((b - a) / 1e9))
                received.append(got / ((b - a) / 1e9))
            wall = (marks[-1] - marks[0]) / 1e9
            result[phase] = {
                'steps_per_s': stats(rates),
                'probe_received_angular_velocity_per_s': stats(received),
                'node_cpu_percent': (cpu[-1] - cpu[0]) / wall * 100.0,
                'load_at_start': load, 'load_at_end': _machine_load(),
            }
    return result


def bench_node_realtime(domain, warmup_s, windows, window_s, command_period_s=0.1,
                        profile_path=None, step_size=H):
    """Measure CPU, timer jitter and command latency of the node in real time (step_size s)."""
    step_ns = round(step_size * 1e9)
    omega_arrivals = {}        # stamp ns -> arrival ns (probe's monotonic clock)
    omega_sources = {}         # stamp ns -> source timestamp ns (node's clock, at publish)
    applied_first = {}         # applied torque -> first stamp ns that carried it
    sent = []                  # (send ns, torque)

    def on_omega(msg, info):
        stamp = _stamp_ns(msg)
        omega_arrivals.setdefault(stamp, time.monotonic_ns())
        omega_sources.setdefault(stamp, info['source_timestamp'])

    def on_applied(msg):
        applied_first.setdefault((msg.vector.x, msg.vector.y, msg.vector.z), _stamp_ns(msg))

    rng = np.random.default_rng(9)
    namespace = _namespace('realtime')
    ros_args = () if step_size == H else ('-p', f'step_size:={float(step_size)!r}')
    with NodeProcess('--params-file', installed_config(), *ros_args, namespace=namespace,
                     domain=domain, profile_path=profile_path) as node, \
            probe_node(domain, namespace) as probe:
        probe.node.create_subscription(Vector3Stamped, 'angular_velocity', on_omega, QOS)
        probe.spin_until(lambda: omega_arrivals, 30.0, 'angular_velocity', node)
        load = _machine_load()
        probe.spin_for(warmup_s)
        # Phase 1, the CPU target's set-up (issue 12): angular_velocity subscribed, nothing
        # else, no commands.
        idle_marks, idle_cpu = [time.monotonic_ns()], [node.cpu_seconds()]
        for _ in range(windows):
            probe.spin_for(window_s)
            idle_marks.append(time.monotonic_ns())
            idle_cpu.append(node.cpu_seconds())
        # Phase 2: commands, and applied_torque subscribed to tell which step applied each;
        # jitter, latency and the CPU of this heavier set-up.
        probe.node.create_subscription(Vector3Stamped, 'applied_torque', on_applied, QOS)
        torque_pub = probe.node.create_publisher(Vector3Stamped, 'torque_cmd', QOS)
        probe.spin_until(lambda: applied_first and torque_pub.get_subscription_count() > 0,
                         30.0, 'applied_torque', node)
        probe.spin_for(warmup_s)
        command = Vector3Stamped()
        marks, cpu = [time.monotonic_ns()], [node.cpu_seconds()]
        next_send = time.monotonic()
        for _ in range(windows):
            end = time.monotonic() + window_s
            while (now := time.monotonic()) < end:
                if now >= next_send:
                    k = len(sent) + 1
                    # Distinct, within max_torque, alternating so the body stays slow.
                    torque = (0.01 * (-1) ** k, 1e-6 * k, 0.0)
                    command.vector.x, command.vector.y, command.vector.z = torque
                    sent.append((time.monotonic_ns(), torque))
                    torque_pub.publish(command)
                    next_send = now + command_period_s * rng.uniform(0.5, 1.5)
                probe.executor.spin_once(timeout_sec=min(0.001, max(end - now, 0.0)))
            marks.append(time.monotonic_ns())
            cpu.append(node.cpu_seconds())
        # Replies to the last commands.
        probe.spin_for(max(0.3, 3 * step_size))
        end_load = _machine_load()

    def spacing_error_ms(stamps, times):
        # |spacing - step_size| of messages of consecutive steps.
        return [abs((t1 - t0) - step_ns) / 1e6
                for s0, s1, t0, t1 in zip(stamps, stamps[1:], times, times[1:])
                if s1 - s0 == step_ns]

    def within(a, b, arrivals=False):
        stamps = sorted(s for s, t in omega_arrivals.items() if a <= t <= b)
        clock = omega_arrivals if arrivals else omega_sources
        jitter = spacing_error_ms(stamps, [clock[s] for s in stamps])
        latency = []
        for sent_ns, torque in sent:
            if a <= sent_ns <= b and torque in applied_first:
                received = omega_arrivals.get(applied_first[torque])
                if received is not None:
                    latency.append((received - sent_ns) / 1e6)
        return jitter, latency

    per_window = [within(a, b) for a, b in zip(marks, marks[1:])]
    jitter, latency = within(marks[0], marks[-1])
    arrival_jitter, _ = within(marks[0], marks[-1], arrivals=True)

    def cpu_percent(marks, cpu):
        # The whole phase's and each window's.
        return ((cpu[-1] - cpu[0]) / ((marks[-1] - marks[0]) / 1e9) * 100.0,
                stats([(c1 - c0) / ((b - a) / 1e9) * 100.0
                       for a, b, c0, c1 in zip(marks, marks[1:], cpu, cpu[1:])]))

    idle, idle_windows = cpu_percent(idle_marks, idle_cpu)
    commanded, commanded_windows = cpu_percent(marks, cpu)
    seconds = (idle_marks[-1] - idle_marks[0]) / 1e9
    return {
        'seconds': seconds,
        'cpu_percent': idle,
        'cpu_percent_windows': idle_windows,
        'commanded_seconds': (marks[-1] - marks[0]) / 1e9,
        'cpu_percent_commanded': commanded,
        'cpu_percent_commanded_windows': commanded_windows,
        'jitter_ms': percentiles(jitter),
        'jitter_p99_windows': stats([percentiles(j)['p99'] for j, _ in per_window if j]),
        'jitter_samples': len(jitter),
        'jitter_ms_of_arrival_at_probe': percentiles(arrival_jitter),
        'latency_ms': percentiles(latency),
        'latency_p99_windows': stats([percentiles(lat)['p99'] for _, lat in per_window if lat]),
        'latency_samples': len(latency),
        'commands_sent': sum(1 for t, _ in sent if marks[0] <= t <= marks[-1]),
        'load_at_start': load, 'load_at_end': end_load, 'step_size': step_size,
    }


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


# Report ---------------------------------------------------------------------------

def machine():
    """Describe the machine and software the figures come from."""
    model = 'unknown'
    try:
        with open('/proc/cpuinfo') as cpuinfo:
            for line in cpuinfo:
                if line.startswith('model name'):
                    model = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        'nproc': len(os.sched_getaffinity(0)), 'cpu_model': model,
        'python': platform.python_version(), 'numpy': np.__version__,
        'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
        'platform': platform.platform(),
    }


_RELATIONS = {'<=': operator.le, '>=': operator.ge, '<': operator.lt}


def _ratio(value, floor):
    # A floor too small to measure (CPU counted in 10 ms ticks) gives no ratio.
    return value / floor if floor > 0 else math.nan


def _figures(raw):
    """Return the issue's keys, the baselines' ratios and the targets, from raw results."""
    out = {}
    ratios = {}
    if 'rk4' in raw:
        r = raw['rk4']
        out['rk4_step_us'] = {k: r[k]['median'] for k in
                              ('project', 'numpy_baseline', 'plain_float')}
        ratios['rk4_step project / numpy_baseline'] = (r['project']['median'] /
                                                       r['numpy_baseline']['median'])
        ratios['rk4_step project / plain_float'] = (r['project']['median'] /
                                                    r['plain_float']['median'])
    if 'step' in raw:
        out['simulator_step_us'], step_ratios = step.figures(raw['step'], stats)
        ratios.update(step_ratios)
    if 'batch' in raw:
        out['batch_ns_per_body_step'] = [
            {'N': row['N'], 'project': row['project']['median'],
             'numpy_naive': row['numpy_naive']['median']} for row in raw['batch']]
        for row in raw['batch']:
            ratios[f'batch N={row["N"]} project / numpy_naive'] = (
                row['project']['median'] / row['numpy_naive']['median'])
    kernel.add_figures(raw, out, ratios)
    floors = {}
    if 'free_run' in raw:
        r = raw['free_run']
        out['node_free_run_steps_per_s'] = r['angular_velocity_subscribed']['steps_per_s'][
            'median']
        out['node_free_run_all_topics_subscribed_steps_per_s'] = r['all_topics_subscribed'][
            'steps_per_s']['median']
        floors['publish_1_topic_iterations_per_s'] = raw['publish_floor_1'][
            'iterations_per_s']['median']
        floors['publish_5_topics_iterations_per_s'] = raw['publish_floor_5'][
            'iterations_per_s']['median']
        ratios[FREE_RUN_RATIO] = _ratio(out['node_free_run_steps_per_s'],
                                        floors['publish_1_topic_iterations_per_s'])
        ratios[FREE_RUN_ALL_RATIO] = _ratio(out['node_free_run_all_topics_subscribed_steps_per_s'],
                                            floors['publish_5_topics_iterations_per_s'])
    values = dict(ratios)
    if 'realtime' in raw:
        r = raw['realtime']
        out['node_realtime_cpu_percent'] = r['cpu_percent']
        out['node_realtime_cpu_percent_commanded'] = r['cpu_percent_commanded']
        out['timer_jitter_ms'] = r['jitter_ms']
        out['latency_ms'] = r['latency_ms']
        values['timer jitter p99 ms'] = r['jitter_ms']['p99']
        values['latency p99 ms'] = r['latency_ms']['p99']
        r = raw['realtime_1khz']
        out['node_realtime_1khz'] = {'cpu_percent': r['cpu_percent'],
                                     'cpu_percent_commanded': r['cpu_percent_commanded'],
                                     'timer_jitter_ms': r['jitter_ms'],
                                     'latency_ms': r['latency_ms']}
        for rate, tag, key, ratio in REALTIME_RUNS:
            cpu = raw[key]['cpu_percent']
            floor = floors[f'timer_{tag}_cpu_percent'] = raw[f'timer_floor_{tag}']['cpu_percent']
            values[ratio] = ratios[ratio] = _ratio(cpu, floor)
            # Two more floors for the reading of that ratio (no targets).
            floors[f'timer_{tag}_single_threaded_cpu_percent'] = raw[
                f'timer_floor_{tag}_single']['cpu_percent']
            floors[f'publish_1_topic_{tag}_cpu_percent'] = raw[
                f'publish_floor_{tag}']['node_cpu_percent']
            ratios[f'node CPU {rate} / publishing timer floor {rate}'] = _ratio(
                cpu, floors[f'publish_1_topic_{tag}_cpu_percent'])
            ratios[f'node CPU {rate} / SingleThreadedExecutor timer floor {rate}'] = _ratio(
                cpu, floors[f'timer_{tag}_single_threaded_cpu_percent'])
            ratios[f'node CPU {rate} commanded, 2 topics / timer floor {rate}'] = _ratio(
                raw[key]['cpu_percent_commanded'], floor)
    # The lockstep closed loop (issue 9): its floor, its rate and their ratio.
    values.update(closed_loop.figures(raw, out, floors, ratios))
    values.update(fleet.add_figures(raw, out, ratios))
    # Floors and ratios of benchmarks registered elsewhere (raw['floors'], raw['ratios']).
    floors.update(raw.get('floors', {}))
    ratios.update(raw.get('ratios', {}))
    values.update(raw.get('ratios', {}))
    targets = []
    for name, relation, limit, text in TARGETS + kernel.TARGETS + fleet.TARGETS:
        if name in values:
            value = values[name]
            met = _RELATIONS[relation](value, limit)
            targets.append({'figure': name, 'value': value, 'target': text, 'met': bool(met)})
    out['floors'] = floors
    out['ratios'] = ratios
    out['targets'] = targets
    return out


def _row(name, s, unit, note=''):
    return (f'{name:<44} {s["median"]:>12.4g} {s["min"]:>12.4g} {s["max"]:>12.4g}  '
            f'{unit:<14} {note}')


def table(raw, figures):
    """Return the printed report: one line per figure, then the targets."""
    lines = [f'{"benchmark":<44} {"median":>12} {"min":>12} {"max":>12}  {"unit":<14} note',
             '-' * 110]
    ratios = figures['ratios']
    if 'rk4' in raw:
        r = raw['rk4']
        lines.append(_row('rk4_step project', r['project'], 'us/step',
                          f'{ratios["rk4_step project / numpy_baseline"]:.3f} x numpy_baseline, '
                          f'{ratios["rk4_step project / plain_float"]:.2f} x plain_float'))
        lines.append(_row('rk4_step numpy_baseline (study style)', r['numpy_baseline'],
                          'us/step'))
        lines.append(_row('rk4_step plain_float (floor)', r['plain_float'], 'us/step',
                          f'same bits: {r["same_bits"]}'))
    if 'step' in raw:
        lines += step.rows(raw['step'], ratios, stats, _row)
    for row in raw.get('batch', []):
        n = row['N']
        lines.append(_row(f'batch N={n} project', row['project'], 'ns/body-step',
                          f'{ratios[f"batch N={n} project / numpy_naive"]:.3f} x numpy_naive, '
                          f'{row["steps"]} steps'))
        lines.append(_row(f'batch N={n} numpy_naive', row['numpy_naive'], 'ns/body-step',
                          f'same bits: {row["same_bits"]}'))
    if 'free_run' in raw:
        for phase, label, floor, ratio in (
                ('angular_velocity_subscribed', 'angular_velocity subscribed',
                 'publish_floor_1', FREE_RUN_RATIO),
                ('all_topics_subscribed', 'all 5 topics subscribed', 'publish_floor_5',
                 FREE_RUN_ALL_RATIO)):
            f = raw[floor]
            lines.append(_row(f'floor: bare node, {len(f["topics"])} topic(s) per iteration',
                              f['iterations_per_s'], 'iterations/s',
                              f'floor CPU {f["node_cpu_percent"]:.0f} %, '
                              f'load {f["load_at_start"]["loadavg_1min"]:.2f}'))
            r = raw['free_run'][phase]
            lines.append(_row(f'node free run ({label})', r['steps_per_s'], 'steps/s',
                              f'{ratios[ratio]:.3f} x floor; node CPU '
                              f'{r["node_cpu_percent"]:.0f} %, probe took '
                              f'{r["probe_received_angular_velocity_per_s"]["median"]:.0f}/s, '
                              f'load {r["load_at_start"]["loadavg_1min"]:.2f}'))
    if 'realtime' in raw:
        for rate, tag, key, ratio in REALTIME_RUNS:
            r = raw[key]
            for floor_key, what in ((f'timer_floor_{tag}', 'empty timer'),
                                    (f'timer_floor_{tag}_single', 'empty timer, STE'),
                                    (f'publish_floor_{tag}', 'timer + 1 publish')):
                floor = raw[floor_key]
                cpu = floor.get('cpu_percent', floor.get('node_cpu_percent'))
                lines.append(f'{f"floor: {rate} {what} node CPU":<44} '
                             f'{cpu:>12.4g} {"":>12} {"":>12}  {"% of a core":<14}')
            lines.append(_row(f'node {rate} CPU (whole {r["seconds"]:.0f} s: '
                              f'{r["cpu_percent"]:.2f})', r['cpu_percent_windows'],
                              '% of a core', f'{ratios[ratio]:.2f} x floor (whole run); '
                              'angular_velocity subscribed; min/max over windows'))
            commanded = ratios[f'node CPU {rate} commanded, 2 topics / timer floor {rate}']
            lines.append(_row(f'node {rate} CPU commanded (whole '
                              f'{r["commanded_seconds"]:.0f} s: '
                              f'{r["cpu_percent_commanded"]:.2f})',
                              r['cpu_percent_commanded_windows'], '% of a core',
                              f'{commanded:.2f} x floor; + applied_torque subscribed, '
                              'torque_cmd every 0.05 to 0.15 s'))
            lines.append(_row(f'{rate} jitter p99 (whole run: {r["jitter_ms"]["p99"]:.3f})',
                              r['jitter_p99_windows'], 'ms',
                              f'p50 {r["jitter_ms"]["p50"]:.3f} ms, {r["jitter_samples"]} gaps; '
                              'at the probe p99 '
                              f'{r["jitter_ms_of_arrival_at_probe"]["p99"]:.3f}'))
            lines.append(_row(f'{rate} latency p99 (whole run: {r["latency_ms"]["p99"]:.3f})',
                              r['latency_p99_windows'], 'ms',
                              f'p50 {r["latency_ms"]["p50"]:.3f} ms, {r["latency_samples"]} of '
                              f'{r["commands_sent"]} commands'))
    lines += closed_loop.table_lines(raw, _row)
    lines += kernel.table(raw, ratios)
    lines += fleet.table(raw)
    lines += ['', 'floors (bare rclpy processes, same run):']
    lines += [f'  {name:<62} {value:>10.4g}' for name, value in figures['floors'].items()]
    lines += ['', 'ratios:']
    lines += [f'  {name:<62} {value:>10.4g}' for name, value in ratios.items()]
    lines += ['', 'targets (issues 5, 9, 11, 12 and 14):']
    for t in figures['targets']:
        lines.append(f'  {"met   " if t["met"] else "MISSED"}  {t["figure"]:<40} '
                     f'{t["value"]:>10.4g}   {t["target"]}')
    lines.append(kernel.switch_verdict(figures))
    return '\n'.join(lines)


# Profiles ---------------------------------------------------------------------------

def _print_profile(path, title, limit=18):
    print(f'\n=== {title} ({path}) ===')
    pstats.Stats(path).sort_stats('tottime').print_stats(limit)


def profile(directory, domain):
    """Run the workloads under cProfile, save .prof files in directory and print them."""
    os.makedirs(directory, exist_ok=True)
    core = [
        ('rk4_step', lambda: project_steps(50_000, OMEGA0, STUDY_J, TORQUE, H)),
        ('simulator_step', lambda: step.simulator_steps(
            step.make_simulator({}), TORQUE, 20_000)),
        ('batch_N100000', lambda: bench_batch([100_000], 4_000_000, 1)),
    ]
    for name, run in core:
        path = os.path.join(directory, f'{name}.prof')
        cProfile.runctx('run()', globals(), {'run': run}, path)
        _print_profile(path, name)
    path = os.path.join(directory, 'node_free_run.prof')
    bench_node_free_run(domain, 1.0, 1, 3.0, profile_path=path)
    _print_profile(path, 'attitude_sim free run (node process)')
    path = os.path.join(directory, 'node_realtime.prof')
    bench_node_realtime(domain, 1.0, 1, 10.0, profile_path=path)
    _print_profile(path, 'attitude_sim at 80 Hz (node process)')


def run(config, domain, only=None):
    """Run the benchmarks named in only (all by default) and return their raw results."""
    wanted = set(only or ('rk4', 'batch', 'free_run', 'realtime', 'closed_loop')
                 + kernel.NAMES + fleet.NAMES)
    raw = {'machine': machine(), 'load_at_start': _machine_load()}
    if 'rk4' in wanted:
        raw['rk4'] = bench_rk4_step(config['rk4_steps'], config['rk4_repeats'])
        raw['step'] = step.bench_simulator_step(config['step_steps'], config['step_repeats'],
                                                _interleaved)
    if 'batch' in wanted:
        raw['batch'] = bench_batch(config['batch_sizes'], config['batch_body_steps'],
                                   config['batch_repeats'])
    if 'free_run' in wanted:
        # Floors right before and right after the node, with the same windows.
        free = (config['free_warmup_s'], config['free_windows'], config['free_window_s'])
        raw['publish_floor_1'] = floors.bench_publish_floor(
            domain, floors.FIVE_TOPICS[:1], *free)
        raw['free_run'] = bench_node_free_run(domain, *free)
        raw['publish_floor_5'] = floors.bench_publish_floor(
            domain, floors.FIVE_TOPICS, *free)
    if 'realtime' in wanted:
        raw['realtime'] = bench_node_realtime(domain, config['rt_warmup_s'],
                                              config['rt_windows'], config['rt_window_s'])
        raw['realtime_1khz'] = bench_node_realtime(
            domain, config['rt_warmup_s'], config['rt_1khz_windows'],
            config['rt_1khz_window_s'], step_size=STEP_1KHZ)
        for tag, period in (('80hz', H), ('1khz', STEP_1KHZ)):
            raw[f'timer_floor_{tag}'] = floors.bench_timer_floor(
                domain, period, config['rt_warmup_s'], config['floor_s'])
            raw[f'timer_floor_{tag}_single'] = floors.bench_timer_floor(
                domain, period, config['rt_warmup_s'], config['floor_s'], executor='single')
            raw[f'publish_floor_{tag}'] = floors.bench_publish_floor(
                domain, floors.FIVE_TOPICS[:1], config['rt_warmup_s'], 1,
                config['floor_s'], period_s=period)
    raw.update(kernel.run(kernel.CONFIG['smoke' if config is SMOKE else 'full'], domain,
                          wanted))
    if 'closed_loop' in wanted:
        raw['closed_loop'] = closed_loop.run(domain, config['closed_loop'], stats,
                                             _machine_load)
    raw.update(fleet.run('smoke' if config is SMOKE else 'full', domain, wanted))
    raw['load_at_end'] = _machine_load()
    return raw


def main(argv=None):
    """Run the benchmarks, print the table and write the JSON report; return 0."""
    parser = argparse.ArgumentParser(prog='python -m benchmarks.bench',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--out', default='out/bench.json', help='JSON report to write')
    parser.add_argument('--smoke', action='store_true',
                        help='a moment of each benchmark (for the test suite), no figures')
    parser.add_argument('--only', nargs='+',
                        choices=('rk4', 'batch', 'free_run', 'realtime', 'closed_loop')
                        + kernel.NAMES + fleet.NAMES,
                        help='run only these benchmarks')
    parser.add_argument('--domain', type=int,
                        help='ROS_DOMAIN_ID to use (default: claim a free one with a lock file)')
    parser.add_argument('--profile', metavar='DIR',
                        help='instead of figures, profile the workloads with cProfile into DIR')
    args = parser.parse_args(argv)

    lock = None
    if args.domain is None:
        domain, lock = claim_domain()
    else:
        domain = args.domain
    # The probe's own participant: nothing from the network, as for the node.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    psutil.cpu_percent()    # starts the machine-wide CPU counter
    try:
        if args.profile:
            profile(args.profile, domain)
            return 0
        raw = run(SMOKE if args.smoke else FULL, domain, args.only)
    finally:
        if lock is not None:
            lock.close()
    figures = _figures(raw)
    report = dict(figures)
    report.update({'machine': raw['machine'], 'smoke': args.smoke, 'domain': domain,
                   'load_at_start': raw['load_at_start'], 'load_at_end': raw['load_at_end'],
                   'raw': {k: v for k, v in raw.items()
                           if k not in ('machine', 'load_at_start', 'load_at_end')}})
    print(table(raw, figures))
    m = raw['machine']
    print(f'\nmachine: {m["nproc"]} CPUs, {m["cpu_model"]}; Python {m["python"]}, numpy '
          f'{m["numpy"]}; load average (1 min) {raw["load_at_start"]["loadavg_1min"]:.2f} at '
          f'start, {raw["load_at_end"]["loadavg_1min"]:.2f} at end')
    directory = os.path.dirname(args.out)
    if directory:
        os.makedirs(directory, exist_ok=True)
    with open(args.out, 'w') as f:
        json.dump(report, f, indent=2)
        f.write('\n')
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
