"""
One campaign run again, from its row: offline (bit for bit) or as the nodes' parameter files.

A results row holds everything a run is: its sampled parameters and the integer seeds
of the gyro and the turbulence. :func:`inputs` turns a row back into the inputs of
:func:`..control.closed_loop.run_closed_loop` (the Simulator and AttitudeController
loop, the offline twin of the lockstep DDS loop); :func:`replay` runs it and returns
the run with its figures, equal to the row's bit for bit. :func:`write_params` writes
the row as ``--params-file`` YAML for attitude_sim, attitude_controller and scenario,
so the same run can be watched over ROS (``docs/campaigns.md``).
"""

import os
from typing import NamedTuple

import numpy as np

from . import estimation, motors
from .config import AXES, PRODUCT_AXES
from .runs import margin, passed, target_of
from ..control import metrics
from ..control.closed_loop import run_closed_loop
from ..sim import profiles

__all__ = ['Inputs', 'inputs', 'replay', 'write_params']


class Inputs(NamedTuple):
    """What run_closed_loop takes for one campaign run."""

    sim: object          # SimParams
    controller: object   # ControllerParams
    steps: int
    setpoint: object     # attitude_steps Profile
    disturbance: object  # torque Profile, or None for none
    faults: object = None  # FaultSchedule with the rotors or sensor faults, else None
    estimator: object = None  # EstimatorParams, or None: the controller reads the truth


def _vector(row, name, names=AXES):
    return [float(row[f'{name}.{a}']) for a in names]


def _disturbance(config, row):
    kind = config.disturbance
    if kind == 'zero':
        return None
    values = {'profile': kind}
    if kind in ('constant', 'step', 'gust'):
        values['torque'] = _vector(row, 'disturbance.torque')
    if kind == 'step':
        values['time'] = float(row['disturbance.time'])
    if kind == 'gust':
        values['start'] = float(row['disturbance.start'])
        values['end'] = float(row['disturbance.end'])
    if kind == 'turbulence':
        values.update(sigma=_vector(row, 'disturbance.sigma'),
                      correlation_time=_vector(row, 'disturbance.correlation_time'),
                      sample_time=config.sample_time, seed=int(row['disturbance.seed']))
    return profiles.from_dict(values)


def inputs(config, row):
    """Return the :class:`Inputs` of a run from its row (a mapping of column -> value)."""
    sim = config.vehicle.with_changes(
        inertia=_vector(row, 'inertia'),
        inertia_products=_vector(row, 'inertia_products', PRODUCT_AXES),
        actuator_time_constant=float(row['actuator_time_constant']),
        gyro_noise_density=float(row['gyro_noise_density']),
        gyro_bias_random_walk=float(row['gyro_bias_random_walk']),
        gyro_bias=_vector(row, 'gyro_bias'), noise_seed=int(row['noise_seed']),
        initial_angular_velocity=_vector(row, 'initial_angular_velocity'),
        **(motors.sim_changes(config, row) if config.motors else {}),
        **estimation.sim_changes(config, row))
    controller = config.controller.with_changes(**{
        key: _vector(row, key) for key in ('attitude_gain', 'rate_gain', 'rate_integral_gain',
                                           'rate_derivative_gain')})
    setpoint = profiles.from_dict({
        'profile': 'attitude_steps', 'times': [float(row['setpoint.time'])],
        'roll': [float(row['setpoint.roll'])], 'pitch': [float(row['setpoint.pitch'])],
        'yaw': [float(row['setpoint.yaw'])]})
    return Inputs(sim, controller, config.steps, setpoint, _disturbance(config, row),
                  motors.schedule(config, row) if motors.sensor_faults(config) else None,
                  estimation.estimator_of(config, row))


def replay(config, row):
    """
    Run a row's closed loop offline; return (ClosedLoopRun, its figures).

    The figures: metrics.FIELDS (floats, NaN when not reached), diverged, clamped and
    passed (booleans) and margin (a float), as the row holds them.
    """
    run_inputs = inputs(config, row)
    run = run_closed_loop(run_inputs.sim, run_inputs.controller, run_inputs.steps,
                          attitude_setpoint=run_inputs.setpoint,
                          disturbance=run_inputs.disturbance, faults=run_inputs.faults,
                          estimator=run_inputs.estimator)
    step_time = float(row['setpoint.time'])
    target = target_of(float(row['setpoint.roll']), float(row['setpoint.pitch']),
                       float(row['setpoint.yaw']))
    _, angle, _, _, _ = metrics.levels(target, config.settling_band)
    running = metrics.of_run(run, step_time, target, config.settling_band, config.transient)
    figures = {k: float(v) for k, v in metrics.finish(running, run_inputs.steps,
                                                      run_inputs.sim.step_ns, step_time,
                                                      angle).items()}
    figures['diverged'] = bool(run.diverged[-1])
    figures['clamped'] = bool(run.clamped.any())
    one = {k: np.array([v]) for k, v in figures.items()}
    figures['passed'] = bool(passed(config, one)[0])
    figures['margin'] = float(margin(config, one)[0])
    return run, figures


def _yaml_block(node, values):
    import yaml
    return yaml.safe_dump({f'/**/{node}': {'ros__parameters': values}}, sort_keys=False)


def write_params(config, row, directory):
    """
    Write the run as parameter files for the three nodes; return their paths.

    attitude_sim.yaml (the vehicle, lockstep with the handshake, so the DDS loop steps
    as the offline one), attitude_controller.yaml (the gains) and scenario.yaml (the
    setpoint step and the disturbance profile, with the run's turbulence seed, and with
    the rotors the run's fault schedule, which the scenario sets on attitude_sim); and
    attitude_sim_profiles.yaml, the same two profiles as attitude_sim's own (a second
    ``--params-file`` of attitude_sim, in place of the scenario node, with the
    controller's ``setpoint_stamped``: the exact inputs of the offline run); with the
    estimator, attitude_estimator.yaml (the run's, in lockstep).
    """
    run_inputs = inputs(config, row)
    os.makedirs(directory, exist_ok=True)
    sim = run_inputs.sim.with_changes(lockstep=True, lockstep_handshake=True,
                                      publish_clock=True, command_timeout=0.0)
    scenario = {'rate': 1.0 / sim.step_size, 'duration': config.duration,
                'wait_for_subscribers': 1}
    for topic, profile in (('attitude_setpoint', run_inputs.setpoint),
                           ('disturbance', run_inputs.disturbance)):
        if profile is None:
            scenario[topic] = {'profile': 'off'}
            continue
        scenario[topic] = profile.as_dict()
    scenario['torque_cmd'] = {'profile': 'off'}
    if run_inputs.faults is not None:
        scenario['faults'] = run_inputs.faults.as_dict()
    files = {'attitude_sim': sim.as_dict(), 'attitude_controller': run_inputs.controller.as_dict(),
             'scenario': scenario,
             'attitude_sim_profiles': {topic: scenario[topic]
                                       for topic in ('attitude_setpoint', 'disturbance')}}
    if run_inputs.estimator is not None:
        files['attitude_estimator'] = run_inputs.estimator.with_changes(lockstep=True).as_dict()
    paths = []
    for name, values in files.items():
        node = 'attitude_sim' if name == 'attitude_sim_profiles' else name
        path = os.path.join(directory, f'{name}.yaml')
        with open(path, 'w') as f:
            f.write(f'# campaign run {int(row["index"])}: {name}\n')
            f.write(_yaml_block(node, values))
        paths.append(path)
    return paths
