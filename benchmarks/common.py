"""
What the benchmarks share: the workload, statistics, timing, the machine, stamps.

* The workload: the study's body (``STUDY_J``, kg m^2), its initial rate
  (``OMEGA0``, rad/s), a small held torque (``TORQUE``, N m) and the default step
  (``STEP_NS`` ns, ``H`` s).
* :func:`stats`, :func:`percentiles`, :func:`interleaved` (variants timed
  round-robin, so that load on the machine falls on every variant alike),
  :func:`over_rounds` (repeated measurements as one), :func:`ratio_of`,
  :data:`RELATIONS` (a target's relation), :func:`table_row`.
* :func:`machine`, :func:`machine_load`: what the figures were measured on.
* Processes and probes: :func:`probe_node`, :func:`program` (a child program of
  ``benchmarks/programs/``), :func:`unique_namespace`.
* Counting steps from stamps: :func:`stamp_ns_of_raw`, :func:`steps_between`.
"""

import contextlib
import math
import operator
import os
import platform
import struct
import sys
import time

from geometry_msgs.msg import Vector3Stamped
import numpy as np
import psutil
from quad_attitude_sim.ros.domain import claim_domain
from quad_attitude_sim.ros.testing import Probe
from quad_attitude_sim.sim import params
from rclpy.serialization import deserialize_message

STUDY_J = (0.002, 0.002, 0.004)
OMEGA0 = (1.0, -2.0, 0.5)
# Small enough that a long trajectory stays bounded (about 1 rad/s gained per 20 s).
TORQUE = (1e-4, -1e-4, 5e-5)
DEFAULTS = params.defaults()
STEP_NS = DEFAULTS.step_ns
H = STEP_NS / 1e9

RELATIONS = {'<=': operator.le, '>=': operator.ge, '<': operator.lt}
# The child programs that benchmarks run as processes.
PROGRAMS = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'programs')


# Statistics and timing ----------------------------------------------------------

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


def interleaved(variants, repeats, warmup=1):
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


def over_rounds(rounds, keys):
    """
    Return the figures of repeated rounds of one measurement as one: the stats over rounds.

    For each of keys, the stats of the rounds' figures (a figure is a number, or the
    median of a stats dict); other entries are the first round's, ``load_at_end`` the
    last round's, and ``rounds`` keeps every round.
    """
    out = dict(rounds[0])
    for key in keys:
        out[key] = stats([r[key]['median'] if isinstance(r[key], dict) else r[key]
                          for r in rounds])
    if 'load_at_end' in rounds[-1]:
        out['load_at_end'] = rounds[-1]['load_at_end']
    out['rounds'] = rounds
    return out


def ratio_of(value, floor):
    """Return value / floor, or NaN for a floor too small to measure (CPU ticks are 10 ms)."""
    return value / floor if floor > 0 else math.nan


def table_row(name, s, unit, note=''):
    """Return one printed line: name, the median, min and max of stats s, unit and a note."""
    return (f'{name:<44} {s["median"]:>12.4g} {s["min"]:>12.4g} {s["max"]:>12.4g}  '
            f'{unit:<14} {note}')


# The machine ------------------------------------------------------------------------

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


def machine_load():
    """Return the 1-minute load average and the CPU percent of all cores since the last call."""
    return {'loadavg_1min': os.getloadavg()[0], 'cpu_percent_all_cores': psutil.cpu_percent()}


# Processes and probes ----------------------------------------------------------------

def probe_node(domain, namespace):
    """Return a bare probe node in a private context on domain: no publisher, no subscription."""
    return Probe(namespace=namespace, domain=domain, name='bench_probe', record=False,
                 inputs=False)


def program_path(name):
    """Return the path of the child program benchmarks/programs/<name>.py."""
    return os.path.join(PROGRAMS, f'{name}.py')


def program(name, *args):
    """Return the command line that runs child program name with args, then --ros-args."""
    return [sys.executable, program_path(name), *args, '--ros-args']


def unique_namespace(name):
    """Return a namespace of this process's own for a benchmark called name."""
    return f'/bench_{os.getpid()}_{name}'


# Stamps --------------------------------------------------------------------------------

def stamp_ns_of_raw(data):
    """Return header.stamp in ns of a serialized stamped message (CDR, little-endian)."""
    if data[1] == 1:    # encapsulation CDR_LE: int32 sec and uint32 nanosec follow it
        sec, nanosec = struct.unpack_from('<iI', data, 4)
    else:
        stamp = deserialize_message(data, Vector3Stamped).header.stamp
        sec, nanosec = stamp.sec, stamp.nanosec
    return sec * 1_000_000_000 + nanosec


def steps_between(arrivals, start_ns, end_ns):
    """
    Count steps between two wall instants from the last stamp received before each.

    arrivals: (arrival ns, stamp ns) pairs in arrival order; a step is STEP_NS of
    stamp. Returns (steps, messages received in (start_ns, end_ns]).
    """
    before = [s for t, s in arrivals if t <= start_ns]
    until = [s for t, s in arrivals if t <= end_ns]
    if not before or not until:
        return math.nan, 0
    received = sum(1 for t, _ in arrivals if start_ns < t <= end_ns)
    return (until[-1] - before[-1]) / STEP_NS, received


@contextlib.contextmanager
def ros_domain(domain=None):
    """
    Yield the ROS_DOMAIN_ID a benchmark runs on: domain, or a free one claimed until exit.

    Discovery is kept on this host (the probe's own participant sees nothing from the
    network, as the nodes it starts).
    """
    lock = None
    if domain is None:
        domain, lock = claim_domain()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    try:
        yield domain
    finally:
        if lock is not None:
            lock.close()
