"""
The fleet benchmark, part of ``make bench`` (``--only fleet``).

The installed fleet_sim runs as a subprocess at the default 80 Hz with
vehicle_count N, and one observer process (this one: the benchmark's probe
node) subscribes to every vehicle's angular_velocity. Once fleet_sim's
diagnostics say that all N vehicles are publishing, the achieved real-time
factor is simulated time over wall time between two of its diagnostics about
``window_s`` apart, and fleet_sim's CPU (all threads) and resident memory are
read over the same window. N grows through ``sizes`` until the factor falls
below 0.99; the largest N that held it is the figure. One attitude_sim,
measured the same way in the same run (angular_velocity subscribed), is the
baseline of the memory target: RSS(N = 100) < 3 x RSS(attitude_sim); the
figures at N = 100 are also put beside one attitude_sim's CPU. The reference
N is run once more with Fast DDS's defaults instead of the fleet's profile
(``config/fleet_sim.fastdds.xml``), to show what the profile saves.
"""

import math
import os
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from quad_attitude_sim.ros.qos import QOS
from quad_attitude_sim.ros.testing import installed_config, NodeProcess

from .common import H, machine_load, probe_node, unique_namespace

NAMES = ('fleet',)
REAL_TIME = 0.99
RSS_RATIO = 'fleet RSS at reference N / attitude_sim RSS'
CPU_RATIO = 'fleet CPU at reference N / attitude_sim CPU'
LARGEST = 'fleet largest N at real-time factor >= 0.99 (80 Hz)'
TARGETS = (
    (LARGEST, '>=', 100, 'N >= 100 in real time'),
    (RSS_RATIO, '<', 3.0, '< 3 x one attitude_sim (reference N = 100)'),
)
# A Fast DDS profiles file with no profiles: Fast DDS's defaults, and fleet_sim leaves
# the variable that names it alone.
EMPTY_DDS_PROFILES = ('<?xml version="1.0" encoding="UTF-8" ?>\n<profiles xmlns='
                      '"http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"/>\n')
# reference: the N of the memory and CPU figures (100, the target's; the smoke run's own).
CONFIG = {
    'full': {'sizes': (25, 50, 100, 150, 200, 300, 400, 800), 'reference': 100,
             'window_s': 10.0, 'settle_s': 2.0},
    'smoke': {'sizes': (3,), 'reference': 3, 'window_s': 1.5, 'settle_s': 0.2},
}


def _status(msg):
    return {kv.key: kv.value for kv in msg.status[0].values}


def _measure(domain, name, n, window_s, settle_s, env=None):
    """Run one node (fleet_sim with n vehicles, or attitude_sim); return its figures."""
    namespace = unique_namespace(f'{name}_{n}')
    diagnostics = []
    received = [0]

    def on_diagnostics(msg):
        if msg.status and msg.status[0].name.startswith(namespace):
            diagnostics.append((time.monotonic(), _status(msg)))

    def count(_):
        received[0] += 1

    if name == 'fleet_sim':
        args = ['-p', f'vehicle_count:={n}']
        topics = [f'uav{i}/angular_velocity' for i in range(n)]
        config = None
    else:
        args, topics, config = [], ['angular_velocity'], 'params.yaml'
    if config is not None:
        args = ['--params-file', installed_config(config)] + args
    with NodeProcess(*args, name=name, namespace=namespace, domain=domain, env=env) as node, \
            probe_node(domain, namespace) as probe:
        probe.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, QOS)
        for topic in topics:
            probe.node.create_subscription(Vector3Stamped, topic, count, QOS, raw=True)
        publishing = 'vehicles publishing' if name == 'fleet_sim' else 'published outputs'
        expected = f'{n}: ' if name == 'fleet_sim' else 'angular_velocity'
        started = time.monotonic()
        probe.spin_until(lambda: diagnostics and diagnostics[-1][1][publishing].startswith(
            expected), 120.0, f'{n} vehicles publishing', node)
        ready_s = time.monotonic() - started
        probe.spin_for(settle_s)
        first = len(diagnostics)
        probe.spin_until(lambda: len(diagnostics) > first, 5.0, 'diagnostics', node)
        t0, s0 = diagnostics[-1]
        cpu0, got0 = node.cpu_seconds(), received[0]
        probe.spin_for(window_s)
        mark = len(diagnostics)
        probe.spin_until(lambda: len(diagnostics) > mark, 5.0, 'diagnostics', node)
        t1, s1 = diagnostics[-1]
        cpu1, got1 = node.cpu_seconds(), received[0]
        rss = node.rss_bytes()
    wall = t1 - t0
    simulated = float(s1['simulated time (s)']) - float(s0['simulated time (s)'])
    return {'N': n, 'real_time_factor': simulated / wall, 'wall_s': wall,
            'cpu_percent': (cpu1 - cpu0) / wall * 100.0, 'rss_mb': rss / 2**20,
            'observer_received_per_s': (got1 - got0) / wall,
            'expected_per_s': len(topics) / H, 'ready_s': ready_s,
            'timer_overruns': int(s1['timer overruns'])}


def run(config, domain, wanted):
    """Run the fleet benchmark if wanted; return its raw results by name."""
    if 'fleet' not in wanted:
        return {}
    c = CONFIG[config]
    single = _measure(domain, 'attitude_sim', 1, c['window_s'], c['settle_s'])
    rows = []
    for n in c['sizes']:
        rows.append(_measure(domain, 'fleet_sim', n, c['window_s'], c['settle_s']))
        if rows[-1]['real_time_factor'] < REAL_TIME:
            break
    # What the fleet's Fast DDS profile saves: the reference N again with a profile file
    # of no profiles, i.e. Fast DDS's defaults.
    with tempfile.TemporaryDirectory() as scratch:
        empty = os.path.join(scratch, 'no_profiles.xml')
        with open(empty, 'w') as f:
            f.write(EMPTY_DDS_PROFILES)
        defaults = _measure(domain, 'fleet_sim', c['reference'], c['window_s'],
                            c['settle_s'], env={'FASTRTPS_DEFAULT_PROFILES_FILE': empty})
    return {'fleet': {'attitude_sim': single, 'sizes': rows, 'reference': c['reference'],
                      'fast_dds_defaults': defaults, 'load': machine_load()}}


def add_figures(raw, out, ratios):
    """Add the fleet's keys to the report (out) and its ratios; return the target values."""
    if 'fleet' not in raw:
        return {}
    r = raw['fleet']
    held = [row['N'] for row in r['sizes'] if row['real_time_factor'] >= REAL_TIME]
    largest = max(held) if held else 0
    at = {row['N']: row for row in r['sizes']}
    reference = at.get(r['reference'])
    out['fleet'] = {
        'largest_n_real_time': largest,
        'reference_n': r['reference'],
        'tried': [{k: row[k] for k in ('N', 'real_time_factor', 'cpu_percent', 'rss_mb',
                                       'observer_received_per_s')} for row in r['sizes']],
        'attitude_sim_rss_mb': r['attitude_sim']['rss_mb'],
        'attitude_sim_cpu_percent': r['attitude_sim']['cpu_percent'],
    }
    if 'fast_dds_defaults' in r:
        out['fleet']['rss_mb_at_reference_fast_dds_defaults'] = (
            r['fast_dds_defaults']['rss_mb'])
    values = {LARGEST: largest}
    if reference is not None:
        out['fleet']['cpu_percent_at_reference'] = reference['cpu_percent']
        out['fleet']['rss_mb_at_reference'] = reference['rss_mb']
        values[RSS_RATIO] = ratios[RSS_RATIO] = (reference['rss_mb']
                                                 / r['attitude_sim']['rss_mb'])
        ratios[CPU_RATIO] = (
            reference['cpu_percent'] / r['attitude_sim']['cpu_percent']
            if r['attitude_sim']['cpu_percent'] > 0 else math.nan)
    return values


def table(raw):
    """Return the fleet's lines of the printed table."""
    if 'fleet' not in raw:
        return []
    r = raw['fleet']
    one = r['attitude_sim']
    lines = [f'{"attitude_sim, angular_velocity subscribed":<44} {one["cpu_percent"]:>12.4g} '
             f'{"":>12} {"":>12}  {"% of a core":<14} RSS {one["rss_mb"]:.1f} MB, '
             f'real-time factor {one["real_time_factor"]:.4f}']
    for s in r['sizes']:
        label = f'fleet_sim N={s["N"]} (80 Hz, all observed)'
        lines.append(
            f'{label:<44} {s["cpu_percent"]:>12.4g} '
            f'{"":>12} {"":>12}  {"% of a core":<14} real-time factor '
            f'{s["real_time_factor"]:.4f}, RSS {s["rss_mb"]:.1f} MB, observer took '
            f'{s["observer_received_per_s"]:.0f} of {s["expected_per_s"]:.0f} msg/s, ready in '
            f'{s["ready_s"]:.1f} s')
    if 'fast_dds_defaults' in r:
        s = r['fast_dds_defaults']
        label = f'fleet_sim N={s["N"]}, Fast DDS defaults'
        lines.append(
            f'{label:<44} {s["cpu_percent"]:>12.4g} '
            f'{"":>12} {"":>12}  {"% of a core":<14} real-time factor '
            f'{s["real_time_factor"]:.4f}, RSS {s["rss_mb"]:.1f} MB (without '
            f'config/fleet_sim.fastdds.xml)')
    return lines
