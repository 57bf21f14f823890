"""
The sensing benchmark: the CPU of the IMU's raw topics and of the estimator, as ratios.

In one run, each process measured with psutil (user + system CPU of all its threads)
over the same wall windows, alternating so that load on the machine falls on all alike:

* ``sensing_sim_*_cpu_percent``: the installed attitude_sim at 80 Hz (its params.yaml
  and the real-IMU noise file config/imu_adis16448.yaml) with, subscribed by a probe in
  this process and nothing else, ``angular_velocity`` (the node's own CPU set-up),
  ``imu/data_raw``, or ``imu/data_raw`` and ``imu/mag``;
* ``sensing_estimator*_cpu_percent``: the installed attitude_estimator fed by such an
  attitude_sim at 80 Hz, its ``imu/data`` subscribed by the probe (the simulator's CPU
  is not counted in it), with use_mag (the default) and without;
* ``timer_floor_80hz_cpu_percent``: the floor, a bare node with an empty 80 Hz timer
  spun as the nodes are spun (:func:`.floors.bench_timer_floor`).

The ratios, ``report['ratios']``: ``attitude_sim with imu/data_raw / timer floor`` and
``attitude_estimator / timer floor`` (targets: each <= 2).

``make bench BENCH_ARGS='--only sensing'``, or alone: ``python -m benchmarks.sensing
[--smoke] [--domain N]``.
"""

import argparse
import json
import statistics
import sys
import time


from .common import machine_load, probe_node, ros_domain, stats, unique_namespace
from .floors import bench_timer_floor

__all__ = ['CONFIG', 'RATIO_KEYS', 'run', 'table_lines']

CONFIG = {'full': {'repeats': 3, 'warmup_s': 2.0, 'window_s': 10.0},
          'smoke': {'repeats': 1, 'warmup_s': 0.5, 'window_s': 1.0}}
H = 0.0125
TARGET = 2.0


def _types():
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import Imu, MagneticField
    return {'angular_velocity': Vector3Stamped, 'imu/data_raw': Imu, 'imu/mag': MagneticField,
            'imu/data': Imu}


TOPICS = _types()
# Each case: the topics the probe reads, and the estimator's ROS arguments (None: none).
CASES = {
    'sensing_sim_baseline': (('angular_velocity',), None),
    'sensing_sim_raw': (('imu/data_raw',), None),
    'sensing_sim_raw_mag': (('imu/data_raw', 'imu/mag'), None),
    'sensing_estimator': (('imu/data',), ()),
    'sensing_estimator_no_mag': (('imu/data',), ('-p', 'use_mag:=false')),
}
CASE_LABELS = {
    'sensing_sim_baseline': 'attitude_sim with angular_velocity',
    'sensing_sim_raw': 'attitude_sim with imu/data_raw',
    'sensing_sim_raw_mag': 'attitude_sim with imu/data_raw + imu/mag',
    'sensing_estimator': 'attitude_estimator',
    'sensing_estimator_no_mag': 'attitude_estimator, use_mag false',
}
SIM_RATIO = 'attitude_sim with imu/data_raw / timer floor'
ESTIMATOR_RATIO = 'attitude_estimator / timer floor'
RATIO_KEYS = (SIM_RATIO, ESTIMATOR_RATIO)


def _cpu_over(processes, probe, seconds):
    """Spin the probe for seconds; return each process's CPU percent of one core."""
    start = time.monotonic()
    before = [p.cpu_seconds() for p in processes]
    probe.spin_for(seconds)
    wall = time.monotonic() - start
    return [(p.cpu_seconds() - b) / wall * 100.0 for p, b in zip(processes, before)]


def _measure(domain, warmup_s, window_s, topics, estimator_args=None):
    """
    Return (sim CPU %, estimator CPU % or None, messages per s on the first topic).

    The installed attitude_sim at 80 Hz with the real-IMU noise file; the probe
    subscribes to topics (names of TOPICS); with estimator_args, the installed
    attitude_estimator runs beside it with those ROS arguments.
    """
    from quad_attitude_sim.ros.qos import QOS
    from quad_attitude_sim.ros.testing import installed_config, NodeProcess
    from rclpy.qos import qos_profile_sensor_data

    namespace = unique_namespace('sensing_' + '_'.join(t.replace('/', '_') for t in topics))
    received = []
    sim = NodeProcess('--params-file', installed_config('imu_adis16448.yaml'),
                      namespace=namespace, domain=domain)
    estimator = None
    try:
        if estimator_args is not None:
            estimator = NodeProcess('--params-file', installed_config('attitude_estimator.yaml'),
                                    *estimator_args, name='attitude_estimator',
                                    namespace=namespace, domain=domain)
        with probe_node(domain, namespace) as probe:
            for i, topic in enumerate(topics):
                # imu/data as imu_filter_madgwick's readers take it; the sim's as the node's.
                qos = qos_profile_sensor_data if topic == 'imu/data' else QOS
                probe.node.create_subscription(
                    TOPICS[topic], topic, received.append if i == 0 else (lambda _: None),
                    qos, raw=True)
            probe.spin_until(lambda: len(received) > 10, 30.0, f'{topics[0]} messages', sim)
            probe.spin_for(warmup_s)
            count = len(received)
            processes = [sim] + ([estimator] if estimator else [])
            start = time.monotonic()
            cpu = _cpu_over(processes, probe, window_s)
            rate = (len(received) - count) / (time.monotonic() - start)
    finally:
        if estimator is not None:
            estimator.stop()
        sim.stop()
    return cpu[0], (cpu[1] if estimator is not None else None), rate


def run(domain, kind='full'):
    """Return the figures of the sensing benchmark (see the module docstring)."""
    c = CONFIG[kind]
    rows = {name: [] for name in CASES}
    rates = {name: [] for name in CASES}
    floors = []
    load = machine_load()
    for _ in range(c['repeats']):
        floors.append(bench_timer_floor(domain, H, c['warmup_s'], c['window_s'])['cpu_percent'])
        for name, (topics, estimator_args) in CASES.items():
            sim, estimator, rate = _measure(domain, c['warmup_s'], c['window_s'], topics,
                                            estimator_args)
            rows[name].append(sim if estimator is None else estimator)
            rates[name].append(rate)
    floor = statistics.median(floors)
    figures = {f'{name}_cpu_percent': stats(values) for name, values in rows.items()}
    figures['timer_floor_80hz_cpu_percent'] = stats(floors)
    figures['messages_per_s'] = rates
    figures['ratios'] = {f'{CASE_LABELS[name]} / timer floor': statistics.median(values) / floor
                         for name, values in rows.items()}
    figures['target'] = f'{SIM_RATIO} and {ESTIMATOR_RATIO} <= {TARGET:g}'
    figures['load_at_start'], figures['load_at_end'] = load, machine_load()
    return figures


def table_lines(figures):
    """Return the lines the runner prints for these figures."""
    lines = []
    for name, label in list(CASE_LABELS.items()) + [
            ('timer_floor_80hz', 'empty 80 Hz timer node (floor)')]:
        s = figures[f'{name}_cpu_percent']
        lines.append(f'{label + ", 80 Hz":<48} {s["median"]:7.2f} % CPU (min {s["min"]:.2f}, '
                     f'max {s["max"]:.2f})')
    for name, value in figures['ratios'].items():
        verdict = ('' if name not in RATIO_KEYS else
                   f' ({"meets" if value <= TARGET else "misses"} <= {TARGET:g})')
        lines.append(f'{name:<48} {value:7.2f}x{verdict}')
    return lines


def main(argv=None):
    """Run the sensing benchmark alone; print its lines and its JSON."""
    parser = argparse.ArgumentParser(prog='python -m benchmarks.sensing')
    parser.add_argument('--smoke', action='store_true')
    parser.add_argument('--domain', type=int)
    args = parser.parse_args(argv)
    with ros_domain(args.domain) as domain:
        figures = run(domain, 'smoke' if args.smoke else 'full')
    print('\n'.join(table_lines(figures)))
    print(json.dumps(figures, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
