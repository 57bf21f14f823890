"""
Campaigns through ROS 2 controller nodes over real DDS: the compiled campaign's table.

attitude_controller (installed, once per vehicle) and its node class (N instances in
one process) fly the same campaign on 1 and 2 workers; every figure of every run is the
compiled campaign's bit for bit, except saturation_time, which is fleet_sim's own
saturation flag over DDS and is checked against that flag in the offline replay. The
fault tests fly purpose-built misbehaving nodes (test/ros/nodes/bad_controller.py) and
check each run's failure reason, that the other runs complete, and that no process
outlives the campaign.
"""

import dataclasses
import math
import os
import subprocess
import sys
import time
from types import SimpleNamespace

from harness import executable
import numpy as np
import psutil
import pytest
from quad_attitude_sim import campaign
from quad_attitude_sim.campaign import runner
from quad_attitude_sim.cli import study
from quad_attitude_sim.control import metrics, params as control_params
from quad_attitude_sim.control.closed_loop import run_closed_loop
from quad_attitude_sim.sim.params import ParameterError
import yaml

BAD = os.path.join(os.path.dirname(__file__), 'nodes', 'bad_controller.py')
ESTIMATOR_LOOP = os.path.join(os.path.dirname(__file__), 'nodes', 'estimator_loop.py')
NODE_CLASS = 'quad_attitude_sim.ros.attitude_controller:AttitudeControllerNode'
# The controller's limit above the vehicle's: fleet_sim's saturation flag acts.
DOCUMENT = {
    'campaign': {'runs': 16, 'duration': 1.0, 'seed': 7, 'block': 8},
    'vehicle': {'max_torque': [0.1, 0.1, 0.1]},
    'controller': {'max_torque': [0.15, 0.15, 0.15]},
    'inertia': {'scale': {'uniform': [0.8, 1.2]}, 'ratio': {'uniform': [0.9, 0.97]},
                'products': [{'uniform': [-2.0e-5, 2.0e-5]}, 0.0, 0.0]},
    'actuator_time_constant': {'uniform': [0.00625, 0.03]},
    # Sampled per run: fleet_sim takes each vehicle's gyro figures.
    'gyro': {'noise_density': {'uniform': [0.5e-4, 2.0e-4]},
             'bias_random_walk': {'uniform': [1.0e-5, 5.0e-5]},
             'bias': [{'uniform': [-0.003, 0.003]}, -0.001, 0.0]},
    'initial_angular_velocity': [{'uniform': [-0.5, 0.5]}, {'uniform': [-0.5, 0.5]}, 0.0],
    'disturbance': {'profile': 'gust', 'torque': [{'uniform': [-0.03, 0.03]}, 0.0, 0.0],
                    'start': {'uniform': [0.1, 0.3]}, 'duration': 0.1},
    'setpoint': {'time': 0.3, 'roll': {'uniform': [-0.8, 0.8]},
                 'pitch': {'uniform': [-0.6, 0.6]}},
    'gains': {'attitude_gain': [{'uniform': [8.0, 12.0]}, 10.0, 5.0]},
    'pass': {'rise_time': 0.5, 'overshoot': 25.0, 'final_error': 0.05},
}


def node_document(kind, target, **campaign_keys):
    document = dict(DOCUMENT, campaign=dict(DOCUMENT['campaign'], **campaign_keys))
    return dict(document, controller=dict(DOCUMENT['controller'], kind=kind, target=target))


@pytest.fixture(scope='module')
def compiled(tmp_path_factory):
    out = tmp_path_factory.mktemp('compiled')
    done = campaign.run(campaign.parse(DOCUMENT), str(out), figures=False)
    return runner.read(done['results'])


@pytest.fixture(scope='module')
def two_workers():
    """Give a client of a local cluster of 2 worker processes, shared by the module."""
    from distributed import Client
    with runner.local_cluster(2) as cluster, Client(cluster) as client:
        yield client


def sim_saturation_time(config, row):
    """Return saturation_time as fleet_sim's flag counts it, from the offline replay."""
    return offline_figures(config, row, None)['saturation_time']


@pytest.mark.parametrize('kind, workers', [('node', 1), ('node', 2), ('node_class', 1),
                                           ('node_class', 2)])
def test_a_node_campaign_is_the_compiled_campaign_bit_for_bit(tmp_path, request, compiled,
                                                              kind, workers):
    target = (f'{executable("attitude_controller")}' if kind == 'node' else NODE_CLASS)
    document = node_document(kind, target, fleet=8)
    config = campaign.parse(document)
    client = request.getfixturevalue('two_workers') if workers == 2 else None
    done = campaign.run(config, str(tmp_path / 'out'), client=client, figures=False)
    table = runner.read(done['results'])
    assert table.num_rows == compiled.num_rows == 16
    assert set(compiled.column_names) <= set(table.column_names)
    for name in compiled.column_names:
        if name != 'saturation_time':
            assert table.column(name).equals(compiled.column(name)), name
    assert table.column('failure').to_pylist() == [''] * 16
    assert not any(table.column('controller_failed').to_pylist())
    # Over DDS saturation_time is fleet_sim's own flag (the command cut to the vehicle's
    # max_torque), not the controller's cut to its own larger limit.
    rows = table.to_pylist()
    seen = [row['saturation_time'] for row in rows]
    assert seen == [sim_saturation_time(config, row) for row in rows]
    assert any(s > 0.0 for s in seen) and seen != compiled.column('saturation_time').to_pylist()


def test_the_replay_of_a_node_campaign_flies_the_run_again_through_its_node(tmp_path):
    document = node_document('node', executable('attitude_controller'), runs=2, block=2)
    path = tmp_path / 'nodes.yaml'
    path.write_text(yaml.safe_dump(document))
    out = tmp_path / 'out'
    assert study.main(['campaign', '--config', str(path), '--out', str(out), '--workers', '1',
                       '--quiet', '--no-figures']) == 0
    assert study.main(['campaign-replay', '--out', str(out), '--index', '1']) == 0


def alive(pids):
    """Return the processes of pids that run (not ended, not a zombie)."""
    out = []
    for pid in list(pids):
        try:
            if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                out.append(pid)
        except psutil.NoSuchProcess:
            pass
    return out


def test_misbehaving_nodes_fail_their_runs_with_their_reasons_and_nothing_outlives_them(
        tmp_path):
    pids = tmp_path / 'pids'
    pids.mkdir()
    command = f'{sys.executable} {BAD} {pids}'
    document = node_document('node', command, runs=6, block=6, lockstep_timeout=3.0)
    done = campaign.run(campaign.parse(document), str(tmp_path / 'out'), figures=False)
    table = runner.read(done['results'])
    assert table.column('failure').to_pylist() == [
        '', 'controller_timeout', 'controller_conflict', 'controller_wrong_stamp',
        'controller_failed', 'controller_crashed']
    assert table.column('controller_failed').to_pylist() == [False] + [True] * 5
    # The run of the node that behaved has its figures; a failed run none, and fails.
    margins = table.column('margin').to_pylist()
    assert margins[1:] == [-np.inf] * 5 and not any(table.column('passed').to_pylist()[1:])
    assert table.column('final_error')[0].is_valid
    assert not any(v.is_valid for v in table.column('final_error')[1:])
    started = [int(name) for name in os.listdir(pids)]
    assert len(started) == 6 and alive(started) == []
    summary = (tmp_path / 'out' / 'summary.txt').read_text()
    assert 'controller_failed 5' in summary
    # Each of the worst runs printed (all of margin -inf) with its reason, if it has one.
    reasons = table.column('failure').to_pylist()
    worst = summary[summary.index('worst runs'):summary.index('sensitivity of failure')]
    lines = worst.splitlines()[1:]
    assert len(lines) == 5
    for line in lines:
        reason = reasons[int(line.split(':', 1)[0])]
        assert line.endswith(f', failure {reason}') if reason else 'failure' not in line
    assert sum('failure controller_' in line for line in lines) >= 4


def test_a_command_that_does_not_start_fails_its_runs_and_the_campaign_goes_on(tmp_path):
    document = node_document('node', str(tmp_path / 'no_such_controller'), runs=3, block=3)
    done = campaign.run(campaign.parse(document), str(tmp_path / 'out'), figures=False)
    table = runner.read(done['results'])
    assert table.column('failure').to_pylist() == ['controller_not_started'] * 3
    assert table.column('margin').to_pylist() == [-np.inf] * 3


def test_a_node_class_that_does_not_import_is_refused_before_any_run(tmp_path):
    with pytest.raises(ParameterError, match='controller.target'):
        campaign.run(campaign.parse(node_document('node_class', 'no_such_module:Node')),
                     str(tmp_path / 'out'))
    assert not (tmp_path / 'out').exists()


def test_a_fleet_above_100_with_a_command_is_refused_naming_the_key():
    with pytest.raises(ParameterError, match='campaign.fleet'):
        campaign.parse(node_document('node', 'attitude_controller', fleet=101))
    assert campaign.parse(node_document('node_class', NODE_CLASS, fleet=101)).fleet == 101
    with pytest.raises(ParameterError, match='campaign.fleet'):
        campaign.parse(dict(DOCUMENT, campaign=dict(DOCUMENT['campaign'], fleet=8)))


# What later configurations parse and fleet_sim's lockstep does not fly: (where, added).
UNFLOWN = [('vehicle.actuation', {'vehicle': {'actuation': 'motors'}}),
           ('vehicle.preset', {'vehicle': {'preset': 'x250'}}),
           ('rotors', {'rotors': {'thrust_coefficient': 1.0e-5}}),
           ('estimator', {'estimator': {'kind': 'complementary'}}),
           ('faults.gyro_stuck_axes', {'faults': {'gyro_stuck_axes': [0]}}),
           ('controller.output', {'controller': {'output': 'motors'}})]


@pytest.mark.parametrize('key, added', UNFLOWN, ids=[key for key, _ in UNFLOWN])
def test_a_section_or_key_nodes_do_not_fly_is_refused_before_any_fleet(tmp_path, key, added):
    config = campaign.parse(node_document('node', 'attitude_controller'))
    document = dict(config.source)
    for section, values in added.items():
        document[section] = dict(document.get(section, {}), **values)
    # The document as a configuration with that section parses it (this branch refuses it).
    config = dataclasses.replace(config, source=document)
    with pytest.raises(ParameterError, match=key.replace('.', r'\.')) as error:
        campaign.run(config, str(tmp_path / 'out'))
    assert 'campaign through nodes' in str(error.value)
    assert not (tmp_path / 'out').exists()


def test_a_neutral_actuation_is_flown():
    config = campaign.parse(node_document('node', 'attitude_controller'))
    document = dict(config.source, vehicle=dict(config.source['vehicle'], actuation='torque'),
                    faults={'motor_efficiency': 1.0})
    campaign.controllers.check(dataclasses.replace(config, source=document))


def test_the_nodes_of_a_campaign_process_that_is_killed_mid_fleet_end_with_it(tmp_path):
    pids = tmp_path / 'pids'
    pids.mkdir()
    document = node_document('node', f'{sys.executable} {BAD} {pids} silent', runs=2,
                             block=2, lockstep_timeout=600.0)
    path = tmp_path / 'silent.yaml'
    path.write_text(yaml.safe_dump(document))
    flying = subprocess.Popen([sys.executable, '-m', 'quad_attitude_sim.cli.study',
                               'campaign', '--config', str(path), '--out',
                               str(tmp_path / 'out'), '--workers', '1', '--quiet',
                               '--no-figures'], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        # The silent nodes hold the fleet at state 0: they run until someone ends them.
        assert wait_until(lambda: len(alive(int(n) for n in os.listdir(pids))) == 2, 60)
        params = [a for n in os.listdir(pids) for a in psutil.Process(int(n)).cmdline()
                  if a.endswith('.yaml')]
    finally:
        flying.kill()
        flying.wait()
    started = [int(n) for n in os.listdir(pids)]
    assert wait_until(lambda: alive(started) == [], 30), alive(started)
    # The fleet's folder (its params files and logs) goes with them.
    assert len(params) == 2
    assert wait_until(lambda: not any(os.path.exists(p) for p in params), 30)


def wait_until(condition, timeout_s):
    """Poll condition until it holds (True) or timeout_s wall-clock s pass (False)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


def offline_figures(config, row, estimator):
    """Return a run's figures from its offline loop with the estimator (sim saturation)."""
    given = campaign.inputs(config, row)
    run = run_closed_loop(given.sim, given.controller, given.steps,
                          attitude_setpoint=given.setpoint, disturbance=given.disturbance,
                          estimator=estimator)
    cut = np.any(run.applied_torque != run.torque_cmd, axis=1)
    step_time = float(row['setpoint.time'])
    target = campaign.runs.target_of(row['setpoint.roll'], row['setpoint.pitch'],
                                     row['setpoint.yaw'])
    _, angle, _, _, _ = metrics.levels(target, config.settling_band)
    running = metrics.of_run(SimpleNamespace(
        time_ns=run.time_ns, attitude_setpoint=run.attitude_setpoint,
        orientation=run.orientation, saturated=cut[:, None]), step_time, target,
        config.settling_band, config.transient)
    figures = metrics.finish(running, given.steps, given.sim.step_ns, step_time, angle)
    return dict(figures, diverged=bool(run.diverged[-1]), clamped=bool(run.clamped.any()))


def test_with_attitude_estimator_in_the_loop_each_run_is_its_offline_run_bit_for_bit(
        tmp_path):
    # The command: attitude_estimator (lockstep) and attitude_controller on its estimate.
    command = f'{sys.executable} {ESTIMATOR_LOOP}'
    config = campaign.parse(node_document('node', command, runs=8, block=8))
    done = campaign.run(config, str(tmp_path / 'out'), figures=False)
    rows = runner.read(done['results']).to_pylist()
    estimator = control_params.estimator_defaults().with_changes(lockstep=True)
    assert [row['failure'] for row in rows] == [''] * 8
    for row in rows:
        expected = offline_figures(config, row, estimator)
        for name, value in expected.items():
            seen = row[name]
            assert seen == value or (seen is None and math.isnan(value)), (row['index'], name)
    # The estimate is not the truth: the runs differ from the compiled campaign's.
    compiled = campaign.parse(DOCUMENT)
    plain = [offline_figures(compiled, row, None)['final_error'] for row in rows]
    assert plain != [row['final_error'] for row in rows]
