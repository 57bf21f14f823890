"""
The node campaign's benchmark: fleets of controller nodes against one lockstep pair.

* ``node campaign vehicle-steps/s``: ``vehicles`` runs (8) of ``duration`` s of a
  campaign flown as one fleet by :func:`quad_attitude_sim.ros.campaign_fleet.fly`, as a
  node campaign's worker flies it (fleet_sim in lockstep in this process, one installed
  attitude_controller per vehicle); vehicle-steps per second from the fleet's first step
  to its last (its ``stepping``), the nodes' start and end reported apart.
* ``node class campaign vehicle-steps/s``: the same with the class form (the fleet's
  attitude_controller instances in one process, one executor).
* ``lockstep pair steps/s``: the installed attitude_sim (lockstep, handshake) and one
  attitude_controller (:func:`.closed_loop.bench_lockstep`).
* ``imu bounce round trips/s``: two bare rclpy processes bouncing the pair's message
  types, an Imu out and a Vector3Stamped back (``programs/bounce.py --imu``).

Ratios (targets): the command form >= 1.5 x the pair, the class form >= 3 x the pair,
the pair >= 0.8 x the Imu bounce floor. The four run alternately, ``repeats`` times, so
load falls on all alike; each figure is the median. ``python -m benchmarks.campaign_nodes
[--smoke]`` prints them.
"""

import argparse
import os
import sys
import time

from .closed_loop import bench_bounce, bench_lockstep
from .common import machine_load, stats

__all__ = ['CONFIG', 'TARGETS', 'run']

CONFIG = {'full': {'repeats': 2, 'vehicles': 8, 'duration': 6.0, 'warmup_s': 1.5,
                   'windows': 5},
          'smoke': {'repeats': 1, 'vehicles': 2, 'duration': 1.0, 'warmup_s': 0.5,
                    'windows': 2}}
COMMAND_KEY = 'node campaign vehicle-steps / lockstep pair steps'
CLASS_KEY = 'node class campaign vehicle-steps / lockstep pair steps'
PAIR_KEY = 'lockstep pair / imu bounce floor'
TARGETS = ((COMMAND_KEY, '>=', 1.5), (CLASS_KEY, '>=', 3.0), (PAIR_KEY, '>=', 0.8))
NODE_CLASS = 'quad_attitude_sim.ros.attitude_controller:AttitudeControllerNode'


def _config(kind, vehicles, duration):
    from quad_attitude_sim import campaign
    from quad_attitude_sim.ros.testing import executable
    target = executable('attitude_controller') if kind == 'node' else NODE_CLASS
    return campaign.parse({
        'campaign': {'runs': vehicles, 'block': vehicles, 'duration': duration, 'seed': 3,
                     'fleet': vehicles},
        'controller': {'kind': kind, 'target': target},
        'inertia': {'scale': {'uniform': [0.8, 1.2]}},
        'setpoint': {'time': 0.5, 'roll': {'uniform': [-0.6, 0.6]}},
        'disturbance': {'profile': 'gust', 'torque': [{'uniform': [-0.03, 0.03]}, 0.0, 0.0],
                        'start': 0.2, 'duration': 0.1}})


def bench_fleet(kind, vehicles, duration):
    """Return (vehicle-steps per second while stepping, start-up and end s) of one fleet."""
    from quad_attitude_sim.campaign import nodes, runs
    from quad_attitude_sim.ros import campaign_fleet
    config = _config(kind, vehicles, duration)
    cols = runs.columns(config, 0)
    rows = [{name: values[i].item() for name, values in cols.items()}
            for i in range(vehicles)]
    start = time.monotonic()
    done = campaign_fleet.fly(
        (kind, config.target), [nodes.vehicle_name(row['index']) for row in rows],
        nodes.fleet_parameters(config, rows),
        [nodes.controller_parameters(config, row) for row in rows], config.steps,
        config.lockstep_timeout, config.startup_timeout)
    wall = time.monotonic() - start
    if any(done['failure']):
        raise RuntimeError(f'node campaign benchmark: runs failed: {done["failure"]}')
    steps, seconds = done['stepping']
    return vehicles * steps / seconds, wall - seconds


def run(domain, mode='full'):
    """Run the four alternately; return the raw results with the ratios."""
    config = CONFIG[mode]
    pair, floor, command, cls, overhead = [], [], [], [], []
    for i in range(config['repeats']):
        floor += bench_bounce(domain, config['warmup_s'], config['windows'], imu=True)
        pair += bench_lockstep(domain, config['warmup_s'], config['windows'], 200 + i)
        rate, extra = bench_fleet('node', config['vehicles'], config['duration'])
        command.append(rate)
        overhead.append(extra)
        rate, _ = bench_fleet('node_class', config['vehicles'], config['duration'])
        cls.append(rate)
    out = {'node_vehicle_steps_per_s': stats(command),
           'node_class_vehicle_steps_per_s': stats(cls),
           'pair_steps_per_s': stats(pair), 'imu_bounce_round_trips_per_s': stats(floor),
           'node_fleet_start_and_end_s': stats(overhead), 'vehicles': config['vehicles'],
           'load_at_end': machine_load()}
    p = out['pair_steps_per_s']['median']
    out['ratios'] = {COMMAND_KEY: out['node_vehicle_steps_per_s']['median'] / p,
                     CLASS_KEY: out['node_class_vehicle_steps_per_s']['median'] / p,
                     PAIR_KEY: p / out['imu_bounce_round_trips_per_s']['median']}
    return out


def main(argv=None):
    """Print the benchmark's figures and ratios against their targets."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--smoke', action='store_true')
    args = parser.parse_args(argv)
    from quad_attitude_sim.ros.domain import claim_domain
    domain, _lock = claim_domain()
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    out = run(domain, 'smoke' if args.smoke else 'full')
    for key in ('node_vehicle_steps_per_s', 'node_class_vehicle_steps_per_s',
                'pair_steps_per_s', 'imu_bounce_round_trips_per_s',
                'node_fleet_start_and_end_s'):
        s = out[key]
        print(f'{key}: median {s["median"]:.1f} (min {s["min"]:.1f}, max {s["max"]:.1f})')
    for key, op, target in TARGETS:
        value = out['ratios'][key]
        print(f'{key}: {value:.3f} (target {op} {target}: '
              f'{"met" if value >= target else "NOT met"})')
    print(f'load average at the end: {out["load_at_end"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
