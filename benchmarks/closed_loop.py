"""
The closed-loop benchmark of ``make bench``: the lockstep loop against its DDS floor.

* ``closed_loop_lockstep_steps_per_s``: the installed attitude_sim (lockstep,
  lockstep_handshake) and the installed attitude_controller, two processes on
  a ROS domain of the run's own, the controller's torque the only input. Steps
  per second from attitude_sim's own step count in its ``/diagnostics`` (about
  once a second), so no observer takes part in the loop.
* ``vector3_bounce_round_trips_per_s``, the floor: two bare rclpy processes
  (one node, one subscription, one publisher each, spun by ``rclpy.spin``)
  bouncing one Vector3Stamped back and forth with the same QoS, counted by the
  first one. Both start the way the loop does (the first message once the
  writers have matched), so there is exactly one message in flight.
* The ratio of the two (``report['ratios']['lockstep closed loop / bounce
  floor']``, the key of a target in ``bench.TARGETS``): the loop costs a
  simulator step, a control update and the imu publish per round trip on top
  of DDS. Target >= 0.8.

The loop and the floor run alternately, ``repeats`` times each, so load on
the machine falls on both alike; each figure is the median over its windows.
``bench.py`` calls :func:`run`, :func:`figures` and :func:`table_lines`.
"""

import math
import os
import re
import time

from diagnostic_msgs.msg import DiagnosticArray
from quad_attitude_sim.ros.testing import installed_config, NodeProcess, Probe

from .common import machine_load, program, stats, table_row

__all__ = ['FLOOR_KEY', 'FULL', 'RATE_KEY', 'RATIO_KEY', 'SMOKE', 'figures',
           'run', 'table_lines']

FULL = {'repeats': 2, 'warmup_s': 1.5, 'windows': 5}
SMOKE = {'repeats': 1, 'warmup_s': 0.5, 'windows': 2}
RATE_KEY = 'closed_loop_lockstep_steps_per_s'
FLOOR_KEY = 'vector3_bounce_round_trips_per_s'
# The ratio's key is the one bench.TARGETS evaluates (the lockstep target).
RATIO_KEY = 'lockstep closed loop / bounce floor'
START_TIMEOUT_S = 30.0
REPORT_PERIOD_S = 1.0


def _rates(marks):
    """Return the rate of each window between consecutive (wall ns, count) marks."""
    return [(c1 - c0) / ((t1 - t0) / 1e9) for (t0, c0), (t1, c1) in zip(marks, marks[1:])
            if t1 > t0]


def _wait(predicate, timeout_s, what, processes, spin=None):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline or any(not p.alive() for p in processes):
            logs = '\n'.join(p.output()[-2000:] for p in processes)
            raise RuntimeError(f'closed-loop benchmark: no {what} within {timeout_s} s:\n{logs}')
        if spin is None:
            time.sleep(0.05)
        else:
            spin()


def diagnostics_rates(probe, marks, processes, windows, start_timeout_s, what):
    """
    Return the rates of windows[1] report windows after windows[0] s of warm-up.

    marks: the (arrival ns, count) list the probe's diagnostics callback appends to; the
    probe is spun until a nonzero count arrives (within start_timeout_s, else
    RuntimeError naming what and the processes' output), through the warm-up, and until
    the windows are in.
    """
    warmup_s, count = windows

    def spin():
        probe.executor.spin_once(timeout_sec=0.05)
    _wait(lambda: len(marks) >= 2 and marks[-1][1] > 0, start_timeout_s, what, processes, spin)
    deadline = time.monotonic() + warmup_s
    while time.monotonic() < deadline:
        spin()
    first = len(marks)
    _wait(lambda: len(marks) >= first + count + 1, START_TIMEOUT_S + count * 2,
          'diagnostics', processes, spin)
    return _rates(marks[first:first + count + 1])


def bench_lockstep(domain, warmup_s, windows, index=0):
    """Return steps per second of the lockstep pair, from attitude_sim's diagnostics."""
    namespace = f'/bench_cl_{os.getpid()}_{index}'
    marks = []                       # (arrival ns, steps)
    name = f'{namespace}/attitude_sim: simulation'

    def on_diagnostics(msg):
        for status in msg.status:
            if status.name == name:
                steps = next(int(kv.value) for kv in status.values if kv.key == 'steps')
                marks.append((time.monotonic_ns(), steps))

    probe = Probe(domain=domain, name='bench_closed_loop_probe', record=False, inputs=False)
    probe.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    sim = NodeProcess('--params-file', installed_config(), '-p', 'lockstep:=true', '-p',
                      'lockstep_handshake:=true', namespace=namespace, domain=domain)
    controller = NodeProcess('--params-file', installed_config('attitude_controller.yaml'),
                             name='attitude_controller', namespace=namespace, domain=domain)
    try:
        processes = (sim, controller)

        return diagnostics_rates(probe, marks, processes, (warmup_s, windows),
                                 START_TIMEOUT_S, 'steps in attitude_sim diagnostics')
    finally:
        controller.stop()
        sim.stop()
        probe.close()


def bench_bounce(domain, warmup_s, windows, imu=False):
    """
    Return round trips per second of two bare rclpy processes bouncing a Vector3Stamped.

    imu: bounce a sensor_msgs/Imu out and a Vector3Stamped back instead (the campaign
    nodes' floor: an IMU in, a torque out).
    """
    extra = ('--imu',) if imu else ()

    def start(role):
        return NodeProcess(command=program('bounce', role, *extra, '--report-period',
                                           repr(REPORT_PERIOD_S)), domain=domain)
    pong = start('pong')
    ping = start('ping')
    try:
        def marks():
            return [(int(t), int(c)) for t, c in
                    re.findall(r'^count (\d+) (\d+)$', ping.output(), re.MULTILINE)]
        _wait(lambda: any(c > 0 for _, c in marks()), START_TIMEOUT_S, 'round trips',
              (ping, pong))
        time.sleep(warmup_s)
        first = len(marks())
        _wait(lambda: len(marks()) >= first + windows + 1, START_TIMEOUT_S + windows * 2,
              'count reports', (ping, pong))
        return _rates(marks()[first:first + windows + 1])
    finally:
        ping.stop()
        pong.stop()


def run(domain, config):
    """Run the loop and the floor alternately; return the raw results (median etc.)."""
    loop, floor = [], []
    for i in range(config['repeats']):
        floor += bench_bounce(domain, config['warmup_s'], config['windows'])
        loop += bench_lockstep(domain, config['warmup_s'], config['windows'], i)
    return {'lockstep_steps_per_s': stats(loop), 'bounce_round_trips_per_s': stats(floor),
            'windows': config['windows'], 'repeats': config['repeats'],
            'load_at_end': machine_load()}


def figures(raw, out, floors, ratios):
    """
    Put the closed-loop rate into out, the floor into floors and the ratio into ratios.

    Returns what it put into ratios (empty when the benchmark did not run).
    """
    if 'closed_loop' not in raw:
        return {}
    r = raw['closed_loop']
    rate = r['lockstep_steps_per_s']['median']
    floor = r['bounce_round_trips_per_s']['median']
    out[RATE_KEY] = rate
    floors[FLOOR_KEY] = floor
    added = {RATIO_KEY: rate / floor if floor > 0 else math.nan}
    ratios.update(added)
    return added


def table_lines(raw):
    """Return the table lines of the closed-loop benchmark (row formats one figure)."""
    if 'closed_loop' not in raw:
        return []
    r = raw['closed_loop']
    ratio = r['lockstep_steps_per_s']['median'] / r['bounce_round_trips_per_s']['median']
    return [table_row('closed loop lockstep (sim + controller)', r['lockstep_steps_per_s'],
                      'steps/s', f'{ratio:.3f} x the bounce floor'),
            table_row('vector3 bounce, 2 bare rclpy processes', r['bounce_round_trips_per_s'],
                      'round trips/s', f'floor; {r["repeats"]} x {r["windows"]} windows each')]
