"""
The fleet lockstep benchmark of ``make bench``: N controller nodes against one pair.

* ``fleet lockstep vehicle-steps/s``: the installed fleet_sim in lockstep with
  ``vehicles`` vehicles (8) and one installed attitude_controller per vehicle (each a
  process, ``-r __ns:=/<vehicle>``), on a ROS domain of the run's own; vehicle-steps
  per second are the fleet's step count in its ``/diagnostics`` times the vehicles.
* ``lockstep pair steps/s``: the installed attitude_sim (lockstep, handshake) and one
  attitude_controller, measured the same way (:func:`.closed_loop.bench_lockstep`).
* The ratio ``fleet lockstep vehicle-steps / lockstep pair steps``: target >= 1.5 with
  8 vehicles (the full run; the smoke run has 2).

The two run alternately, ``repeats`` times each, so load on the machine falls on both
alike; each figure is the median over its windows. ``bench.py`` calls :func:`run` and
:func:`table_lines`.
"""

import os
import time

from diagnostic_msgs.msg import DiagnosticArray
from quad_attitude_sim.ros.testing import installed_config, NodeProcess, Probe

from .closed_loop import bench_lockstep, diagnostics_rates, START_TIMEOUT_S
from .common import machine_load, stats, table_row

__all__ = ['CONFIG', 'RATIO_KEY', 'run', 'table_lines', 'TARGETS']

CONFIG = {'full': {'repeats': 2, 'warmup_s': 2.0, 'windows': 5, 'vehicles': 8},
          'smoke': {'repeats': 1, 'warmup_s': 0.5, 'windows': 2, 'vehicles': 2}}
RATIO_KEY = 'fleet lockstep vehicle-steps / lockstep pair steps'
TARGETS = ((RATIO_KEY, '>=', 1.5,
            '>= 1.5 x one attitude_sim + attitude_controller pair (8 vehicles a fleet)'),)


def bench_fleet(domain, vehicles, warmup_s, windows, index=0):
    """Return vehicle-steps per second of fleet_sim in lockstep with a controller each."""
    namespace = f'/bench_fl_{os.getpid()}_{index}'
    names = [f'uav{i}' for i in range(vehicles)]
    marks = []
    status_name = f'{namespace}/fleet_sim: fleet'

    def on_diagnostics(msg):
        for status in msg.status:
            if status.name == status_name:
                steps = next(int(kv.value) for kv in status.values if kv.key == 'steps')
                marks.append((time.monotonic_ns(), steps * vehicles))

    probe = Probe(domain=domain, name='bench_fleet_lockstep_probe', record=False,
                  inputs=False)
    probe.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    fleet = NodeProcess('-p', 'vehicles:=[' + ','.join(names) + ']', '-p', 'lockstep:=true',
                        name='fleet_sim', namespace=namespace, domain=domain)
    controllers = [NodeProcess('--params-file', installed_config('attitude_controller.yaml'),
                               name='attitude_controller', namespace=f'{namespace}/{n}',
                               domain=domain) for n in names]
    try:
        processes = (fleet, *controllers)

        return diagnostics_rates(probe, marks, processes, (warmup_s, windows),
                                 START_TIMEOUT_S * 2, 'steps in fleet_sim diagnostics')
    finally:
        for p in controllers:
            p.stop()
        fleet.stop()
        probe.close()


def run(domain, mode):
    """Run the fleet and the pair alternately; return the raw results with the ratio."""
    config = CONFIG[mode]
    fleet, pair = [], []
    for i in range(config['repeats']):
        pair += bench_lockstep(domain, config['warmup_s'], config['windows'], 100 + i)
        fleet += bench_fleet(domain, config['vehicles'], config['warmup_s'],
                             config['windows'], i)
    fleet_stats, pair_stats = stats(fleet), stats(pair)
    ratio = fleet_stats['median'] / pair_stats['median'] if pair_stats['median'] else 0.0
    return {'fleet_vehicle_steps_per_s': fleet_stats, 'pair_steps_per_s': pair_stats,
            'vehicles': config['vehicles'], 'windows': config['windows'],
            'repeats': config['repeats'], 'ratios': {RATIO_KEY: ratio},
            'load_at_end': machine_load()}


def table_lines(r):
    """Return the table lines of the fleet lockstep benchmark."""
    ratio = r['ratios'][RATIO_KEY]
    return [table_row(f'fleet lockstep, {r["vehicles"]} vehicles + controllers',
                      r['fleet_vehicle_steps_per_s'], 'vehicle-steps/s',
                      f'{ratio:.3f} x the lockstep pair'),
            table_row('lockstep pair (attitude_sim + controller)', r['pair_steps_per_s'],
                      'steps/s', f'{r["repeats"]} x {r["windows"]} windows each')]
