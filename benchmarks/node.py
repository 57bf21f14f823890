"""
The attitude_sim node's benchmarks: free run, real time, start-up.

The installed attitude_sim executable runs as a subprocess, measured by a probe
node in this process over DDS, on the run's ROS domain with localhost discovery:

* ``node_free_run_steps_per_s``: real_time_factor 0.0, every default topic
  published every step; the probe counts steps from the stamps of the
  angular_velocity messages it receives (stamps are exact multiples of
  step_size, so a message the probe is too slow to take does not hide a step).
  First with angular_velocity subscribed only, then with all five outputs.
* ``node_realtime_cpu_percent``, ``timer_jitter_ms``, ``latency_ms``: the
  default 80 Hz (and the same at 1 kHz, step_size 0.001 s, under
  ``node_realtime_1khz``); CPU of the node process (all its threads, percent of
  a core), first with angular_velocity subscribed and nothing else (the target's
  set-up), then, as ``node_realtime_cpu_percent_commanded``, while commands
  arrive and applied_torque is subscribed too (the latency's set-up);
  |spacing - step_size| of consecutive angular_velocity messages by their DDS
  source timestamps, i.e. when the node published them (the same by arrival
  time at the probe is kept as an extra), in ms; and the time from publishing a
  torque_cmd to receiving the first angular_velocity of the step that applied
  it (identified by the applied_torque of the same stamp), in ms.
* ``node_startup_s``: seconds from process start to the first angular_velocity
  at a probe, the installed executable against the same node in a process that
  first imports numba and loads the cached kernel.

The node's figures are divided by the floors of :mod:`.floors`, measured beside
it in the same run (:func:`figures`).
"""

import math
import subprocess
import sys
import time

from geometry_msgs.msg import Vector3Stamped
import numpy as np
from quad_attitude_sim.ros.qos import QOS
from quad_attitude_sim.ros.testing import installed_config, NodeProcess, stamp_ns
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from .common import (H, machine_load, over_rounds, percentiles, probe_node, program,
                     program_path, ratio_of, stamp_ns_of_raw, stats, steps_between, table_row,
                     unique_namespace)
from .floors import bench_publish_floor, FIVE_TOPICS

# Ratio keys of the node against its floors (report['ratios']).
FREE_RUN_RATIO = 'node free run / publish floor 1 topic'
FREE_RUN_ALL_RATIO = 'node free run all outputs / publish floor 5 topics'
CPU_RATIO = 'node CPU 80 Hz / timer floor 80 Hz'
CPU_1KHZ_RATIO = 'node CPU 1 kHz / timer floor 1 kHz'
# The rates of the real-time runs, with the keys of their raw results.
REALTIME_RUNS = (('80 Hz', '80hz', 'realtime', CPU_RATIO),
                 ('1 kHz', '1khz', 'realtime_1khz', CPU_1KHZ_RATIO))
# The 1 kHz real-time run (a PX4 or Crazyflie rate loop's rate).
STEP_1KHZ = 0.001


def bench_node_free_run(domain, warmup_s, windows, window_s, profile_path=None):
    """
    Measure free-run steps per wall second as a probe in this process counts them.

    Phase 1: the probe subscribes to angular_velocity only (the topic it counts);
    phase 2: it subscribes to all five output topics, so that every publish of
    every step is delivered to a reader in another process. Each phase also gives
    the node's CPU (percent of a core, all threads) and steps per CPU second of it.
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

    namespace = unique_namespace('free_run')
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
            load = machine_load()
            probe.spin_for(warmup_s)
            marks = [time.monotonic_ns()]
            cpu = [node.cpu_seconds()]
            for _ in range(windows):
                probe.spin_for(window_s)
                marks.append(time.monotonic_ns())
                cpu.append(node.cpu_seconds())
            rates, received = [], []
            for a, b in zip(marks, marks[1:]):
                steps, got = steps_between(arrivals, a, b)
                rates.append(steps / ((b - a) / 1e9))
                received.append(got / ((b - a) / 1e9))
            wall = (marks[-1] - marks[0]) / 1e9
            cpu_s = cpu[-1] - cpu[0]
            steps = steps_between(arrivals, marks[0], marks[-1])[0]
            result[phase] = {
                'steps_per_s': stats(rates),
                'probe_received_angular_velocity_per_s': stats(received),
                'node_cpu_percent': cpu_s / wall * 100.0,
                'steps_per_cpu_s': steps / cpu_s if cpu_s > 0 else math.nan,
                'load_at_start': load, 'load_at_end': machine_load(),
            }
    return result


def bench_free_run_and_floors(domain, rounds, warmup_s, windows, window_s):
    """
    Measure the free run and its publish floors alternately, rounds times; return raw results.

    Each round: the 1-topic floor, the same floor without an executor, the node
    (:func:`bench_node_free_run`), the 5-topic floor, each over the same windows.
    A figure is the stats over rounds of the rounds' medians (:func:`over_rounds`),
    so that load on the machine, which changes a process's share of a core from
    one measurement to the next, falls on node and floors alike.
    """
    free = (warmup_s, windows, window_s)
    measured = {'publish_floor_1': [], 'publish_floor_1_no_executor': [], 'free_run': [],
                'publish_floor_5': []}
    for _ in range(rounds):
        measured['publish_floor_1'].append(bench_publish_floor(
            domain, FIVE_TOPICS[:1], *free))
        measured['publish_floor_1_no_executor'].append(bench_publish_floor(
            domain, FIVE_TOPICS[:1], *free, executor=False))
        measured['free_run'].append(bench_node_free_run(domain, *free))
        measured['publish_floor_5'].append(bench_publish_floor(
            domain, FIVE_TOPICS, *free))
    floor_keys = ('iterations_per_s', 'iterations_per_cpu_s', 'node_cpu_percent')
    node_keys = ('steps_per_s', 'steps_per_cpu_s', 'node_cpu_percent',
                 'probe_received_angular_velocity_per_s')
    raw = {name: over_rounds(values, floor_keys) for name, values in measured.items()
           if name != 'free_run'}
    raw['free_run'] = {phase: over_rounds([r[phase] for r in measured['free_run']], node_keys)
                       for phase in measured['free_run'][0]}
    return raw


def bench_node_realtime(domain, warmup_s, windows, window_s, command_period_s=0.1,
                        profile_path=None, step_size=H):
    """Measure CPU, timer jitter and command latency of the node in real time (step_size s)."""
    step_ns = round(step_size * 1e9)
    omega_arrivals = {}        # stamp ns -> arrival ns (probe's monotonic clock)
    omega_sources = {}         # stamp ns -> source timestamp ns (node's clock, at publish)
    applied_first = {}         # applied torque -> first stamp ns that carried it
    sent = []                  # (send ns, torque)

    def on_omega(msg, info):
        stamp = stamp_ns(msg)
        omega_arrivals.setdefault(stamp, time.monotonic_ns())
        omega_sources.setdefault(stamp, info['source_timestamp'])

    def on_applied(msg):
        applied_first.setdefault((msg.vector.x, msg.vector.y, msg.vector.z), stamp_ns(msg))

    rng = np.random.default_rng(9)
    namespace = unique_namespace('realtime')
    ros_args = () if step_size == H else ('-p', f'step_size:={float(step_size)!r}')
    with NodeProcess('--params-file', installed_config(), *ros_args, namespace=namespace,
                     domain=domain, profile_path=profile_path) as node, \
            probe_node(domain, namespace) as probe:
        probe.node.create_subscription(Vector3Stamped, 'angular_velocity', on_omega, QOS)
        probe.spin_until(lambda: omega_arrivals, 30.0, 'angular_velocity', node)
        load = machine_load()
        probe.spin_for(warmup_s)
        # Phase 1, the CPU target's set-up: angular_velocity subscribed, nothing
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
        end_load = machine_load()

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


def bench_node_startup(domain, repeats):
    """
    Return seconds from process start to the first angular_velocity at a probe.

    'installed': the installed attitude_sim executable; 'kernel_loaded': the
    same node in a process that first imports numba and loads the cached kernel
    (warm cache: it is loaded once before timing). Interleaved repeats.
    """
    params_file = installed_config()
    # The kernels into numba's cache, from the same (installed) package as the node's.
    subprocess.run([sys.executable, program_path('compile_kernels'), 'warm'], check=True,
                   stdout=subprocess.DEVNULL)
    seconds = {'installed': [], 'kernel_loaded': []}
    cpu = {'installed': [], 'kernel_loaded': []}
    for k in range(repeats):
        for name in seconds:
            namespace = unique_namespace(f'startup_{name}_{k}')
            arrived = []
            with probe_node(domain, namespace) as probe:
                probe.node.create_subscription(Vector3Stamped, 'angular_velocity',
                                               lambda _: arrived.append(time.monotonic()),
                                               QOS, raw=True)
                run = None if name == 'installed' else program('kernel_node')
                start = time.monotonic()
                with NodeProcess('--params-file', params_file, command=run, namespace=namespace,
                                 domain=domain) as node:
                    probe.spin_until(lambda: arrived, 60.0, 'angular_velocity', node)
                    # CPU seconds of the node so far: its start-up work, which other load on
                    # the machine stretches in wall time but does not add to.
                    cpu[name].append(node.cpu_seconds())
                seconds[name].append(arrived[0] - start)
    result = {name: stats(values) for name, values in seconds.items()}
    result['cpu_s'] = {name: stats(values) for name, values in cpu.items()}
    result['samples'] = seconds
    result['growth_s'] = result['kernel_loaded']['median'] - result['installed']['median']
    result['cpu_growth_s'] = (result['cpu_s']['kernel_loaded']['median']
                              - result['cpu_s']['installed']['median'])
    return result


# Hooks for bench.py -----------------------------------------------------------------

NAMES = ('free_run', 'realtime', 'startup')


def figures(raw, out, floors, ratios):
    """
    Put the node's figures into out, its floors into floors and its ratios into ratios.

    Returns the values of the absolute targets (jitter and latency p99, ms).
    """
    values = {}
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
        ratios[FREE_RUN_RATIO] = ratio_of(out['node_free_run_steps_per_s'],
                                          floors['publish_1_topic_iterations_per_s'])
        ratios[FREE_RUN_ALL_RATIO] = ratio_of(
            out['node_free_run_all_topics_subscribed_steps_per_s'],
            floors['publish_5_topics_iterations_per_s'])
        # The same per CPU second of each process (no targets): what a step costs against
        # what an iteration costs, whatever share of a core each process got.
        for phase, floor, name in (('angular_velocity_subscribed', 'publish_floor_1', '1 topic'),
                                   ('all_topics_subscribed', 'publish_floor_5', '5 topics')):
            per_cpu = floors[f'publish_{name.replace(" ", "_")}_iterations_per_cpu_s'] = raw[
                floor]['iterations_per_cpu_s']['median']
            ratios[f'node free run per CPU second / publish floor {name} per CPU second'] = (
                ratio_of(r[phase]['steps_per_cpu_s']['median'], per_cpu))
        # The floor with no executor at all: rclpy's cheapest publishing (no targets).
        bare = raw['publish_floor_1_no_executor']
        floors['publish_1_topic_no_executor_iterations_per_s'] = bare['iterations_per_s'][
            'median']
        floors['publish_1_topic_no_executor_iterations_per_cpu_s'] = bare[
            'iterations_per_cpu_s']['median']
        ratios['node free run / publish floor 1 topic without executor'] = ratio_of(
            out['node_free_run_steps_per_s'], bare['iterations_per_s']['median'])
        ratios['node free run per CPU second / floor without executor per CPU second'] = (
            ratio_of(r['angular_velocity_subscribed']['steps_per_cpu_s']['median'],
                     bare['iterations_per_cpu_s']['median']))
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
            ratios[ratio] = ratio_of(cpu, floor)
            # Two more floors for the reading of that ratio (no targets).
            floors[f'timer_{tag}_single_threaded_cpu_percent'] = raw[
                f'timer_floor_{tag}_single']['cpu_percent']
            floors[f'publish_1_topic_{tag}_cpu_percent'] = raw[
                f'publish_floor_{tag}']['node_cpu_percent']
            ratios[f'node CPU {rate} / publishing timer floor {rate}'] = ratio_of(
                cpu, floors[f'publish_1_topic_{tag}_cpu_percent'])
            ratios[f'node CPU {rate} / SingleThreadedExecutor timer floor {rate}'] = ratio_of(
                cpu, floors[f'timer_{tag}_single_threaded_cpu_percent'])
            ratios[f'node CPU {rate} commanded, 2 topics / timer floor {rate}'] = ratio_of(
                raw[key]['cpu_percent_commanded'], floor)
    if 'node_startup' in raw:
        n = raw['node_startup']
        out['node_startup_s'] = {'installed': n['installed']['median'],
                                 'kernel_loaded': n['kernel_loaded']['median'],
                                 'growth_s': n['growth_s'],
                                 'cpu_installed': n['cpu_s']['installed']['median'],
                                 'cpu_kernel_loaded': n['cpu_s']['kernel_loaded']['median'],
                                 'cpu_growth_s': n['cpu_growth_s']}
    return values


def table(raw, ratios):
    """Return the printed lines of the node's figures and the floors beside them."""
    lines = []
    if 'free_run' in raw:
        for phase, label, floor, ratio in (
                ('angular_velocity_subscribed', 'angular_velocity subscribed',
                 'publish_floor_1', FREE_RUN_RATIO),
                ('all_topics_subscribed', 'all 5 topics subscribed', 'publish_floor_5',
                 FREE_RUN_ALL_RATIO)):
            floor_rows = [(f'floor: bare node, {len(raw[floor]["topics"])} topic(s) per '
                           'iteration', raw[floor])]
            if floor == 'publish_floor_1':
                floor_rows.append(('floor: the same without an executor',
                                   raw['publish_floor_1_no_executor']))
            for title, f in floor_rows:
                lines.append(table_row(
                    title, f['iterations_per_s'], 'iterations/s',
                    f'{f["iterations_per_cpu_s"]["median"]:.4g}/CPU s, floor CPU '
                    f'{f["node_cpu_percent"]["median"]:.0f} %, load '
                    f'{f["load_at_start"]["loadavg_1min"]:.2f}'))
            r = raw['free_run'][phase]
            topics = '1 topic' if floor == 'publish_floor_1' else '5 topics'
            per_cpu = ratios[
                f'node free run per CPU second / publish floor {topics} per CPU second']
            lines.append(table_row(
                f'node free run ({label})', r['steps_per_s'], 'steps/s',
                f'{ratios[ratio]:.3f} x floor ({per_cpu:.3f} per CPU s); '
                f'{r["steps_per_cpu_s"]["median"]:.4g}/CPU s, node CPU '
                f'{r["node_cpu_percent"]["median"]:.0f} %, probe took '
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
            lines.append(table_row(f'node {rate} CPU (whole {r["seconds"]:.0f} s: '
                                   f'{r["cpu_percent"]:.2f})', r['cpu_percent_windows'],
                                   '% of a core', f'{ratios[ratio]:.2f} x floor (whole run); '
                                   'angular_velocity subscribed; min/max over windows'))
            commanded = ratios[f'node CPU {rate} commanded, 2 topics / timer floor {rate}']
            lines.append(table_row(f'node {rate} CPU commanded (whole '
                                   f'{r["commanded_seconds"]:.0f} s: '
                                   f'{r["cpu_percent_commanded"]:.2f})',
                                   r['cpu_percent_commanded_windows'], '% of a core',
                                   f'{commanded:.2f} x floor; + applied_torque subscribed, '
                                   'torque_cmd every 0.05 to 0.15 s'))
            lines.append(table_row(
                f'{rate} jitter p99 (whole run: {r["jitter_ms"]["p99"]:.3f})',
                r['jitter_p99_windows'], 'ms',
                f'p50 {r["jitter_ms"]["p50"]:.3f} ms, {r["jitter_samples"]} gaps; '
                f'at the probe p99 {r["jitter_ms_of_arrival_at_probe"]["p99"]:.3f}'))
            lines.append(table_row(
                f'{rate} latency p99 (whole run: {r["latency_ms"]["p99"]:.3f})',
                r['latency_p99_windows'], 'ms',
                f'p50 {r["latency_ms"]["p50"]:.3f} ms, {r["latency_samples"]} of '
                f'{r["commands_sent"]} commands'))
    if 'node_startup' in raw:
        n = raw['node_startup']
        for name in ('installed', 'kernel_loaded'):
            lines.append(table_row(f'node start-up to first message, {name}', n[name], 's',
                                   f'CPU {n["cpu_s"][name]["median"]:.3f} s'))
        lines.append(f'{"  start-up growth with the kernel loaded":<44} {n["growth_s"]:>12.3f} s'
                     f' (CPU {n["cpu_growth_s"]:.3f} s)')
    return lines
