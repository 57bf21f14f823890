"""The rotors and the faults in the campaign kernel against the offline loop, bit for bit."""

import os

import numpy as np
import pytest
from quad_attitude_sim import campaign
from quad_attitude_sim.campaign import config, motors, offline, runner, runs
from quad_attitude_sim.cli import study
from quad_attitude_sim.control import metrics
from quad_attitude_sim.ros import scenario
from quad_attitude_sim.sim.params import ParameterError
from test_kernel import check_block as kernel_check_block, same

FIGURES = metrics.FIELDS + ('diverged', 'clamped', 'passed', 'margin')
SHIPPED = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'config',
                       'campaign_motors.yaml')

# Every sampled value of the rotors and every fault, on for some runs and off for others
# within one block of the Crazyflie: the full tensor half the time, the gyro, the rotors'
# coefficients, lags, inertia and speed range, a motor's efficiency down to a lost motor
# on any rotor at any time, stuck axes, dropouts (off for a third of the runs), a gust.
CRAZYFLIE = {
    'campaign': {'runs': 48, 'duration': 1.2, 'seed': 5, 'block': 48},
    'vehicle': {'actuation': 'motors', 'preset': 'crazyflie'},
    'inertia': {'scale': {'uniform': [0.8, 1.2]}, 'ratio': {'uniform': [0.8, 0.88]},
                'products': [{'uniform': [-2e-7, 2e-7], 'zero': 0.5}, 0.0, 1e-7]},
    'gyro': {'noise_density': {'uniform': [0.0, 2e-3], 'zero': 0.3},
             'bias_random_walk': {'uniform': [0.0, 1e-3], 'zero': 0.5},
             'bias': [{'uniform': [-0.02, 0.02], 'zero': 0.5}, 0.0, 0.01]},
    'initial_angular_velocity': [{'uniform': [-1.0, 1.0]}, 0.0, 0.2],
    'setpoint': {'time': {'uniform': [0.0, 0.4]}, 'roll': {'uniform': [-0.6, 0.6]},
                 'pitch': {'uniform': [-0.4, 0.4]}, 'yaw': {'uniform': [-1.0, 1.0]}},
    'gains': {'rate_gain': [{'uniform': [1.5e-4, 2.5e-4]}, 2e-4, 3.5e-4],
              'attitude_gain': [{'uniform': [2.5, 4.5]}, 3.5, 3.5]},
    'rotors': {'thrust_coefficient': {'uniform': [2.0e-8, 2.6e-8]},
               'drag_coefficient': {'uniform': [6e-10, 9e-10]},
               'arm_length': {'uniform': [0.04, 0.05]},
               'time_constant_up': {'uniform': [0.03, 0.09]},
               'time_constant_down': {'uniform': [0.03, 0.09]},
               'inertia': {'uniform': [0.0, 1e-8], 'zero': 0.5},
               'min_speed': {'uniform': [0.0, 300.0]}, 'max_speed': {'uniform': [1800.0, 2600.0]}},
    'faults': {'motor_efficiency': {'uniform': [0.0, 1.0]}, 'motor': {'choice': [1, 2, 3, 4]},
               'time': {'uniform': [0.0, 1.5]},
               'gyro_stuck_axes': {'choice': ['', 'x', 'yz', 'xyz']},
               'gyro_stuck_time': {'uniform': [0.0, 1.0]},
               'imu_dropout': {'uniform': [0.001, 0.2], 'zero': 0.35},
               'imu_dropout_time': {'uniform': [0.0, 1.0]}},
    'disturbance': {'profile': 'gust', 'torque': [{'uniform': [-2e-3, 2e-3]}, 1e-3, 0.0],
                    'start': {'uniform': [0.2, 0.8]}, 'duration': {'uniform': [0.01, 0.2]}},
    'pass': {'peak_error': 0.3},
}


def check_block(document):
    """test_kernel.check_block over the figures with the rotors' margin."""
    return kernel_check_block(document, FIGURES)


def test_every_run_with_rotors_and_faults_is_bit_for_bit_its_offline_closed_loop():
    c, out = check_block(CRAZYFLIE)
    # The block held what the kernel treats apart: both inertia models, every fault on
    # for some runs (a motor fault before the run's end, stuck axes, a dropout).
    assert set(out['inertia_products.xy'] != 0.0) == {False, True}
    assert (out['faults.time'] < c.duration).any() and (out['faults.time'] > c.duration).any()
    assert set(out['faults.gyro_stuck_axes']) == {0.0, 1.0, 6.0, 7.0}
    assert (out['faults.imu_dropout'] == 0.0).any() and (out['faults.imu_dropout'] > 0.0).any()
    # The faults act: some runs fail, and some pass.
    assert 0 < out['passed'].sum() < len(out['passed'])


def test_a_dropout_holds_the_command_and_a_stuck_gyro_holds_its_reading():
    # One run of each fault alone, replayed offline: the dropped samples and the held
    # reading are where the schedule puts them, and the kernel agrees to the bit.
    document = dict(CRAZYFLIE, campaign={'runs': 2, 'duration': 0.6, 'seed': 1, 'block': 2},
                    faults={'imu_dropout': 0.05, 'imu_dropout_time': 0.2,
                            'gyro_stuck_axes': 'y', 'gyro_stuck_time': 0.3})
    c, out = check_block(document)
    run, _ = offline.replay(c, {k: v[0] for k, v in out.items()})
    dropped = np.flatnonzero(run.imu_dropped)
    h = c.vehicle.step_size
    assert dropped[0] == round(0.2 / h) + 1 and len(dropped) == round(0.05 / h)
    held = run.torque_cmd[dropped[0]:dropped[-1] + 1]
    assert (held == run.torque_cmd[dropped[0] - 1]).all()
    stuck = run.measured_angular_velocity[round(0.3 / h):, 1]
    assert (stuck == stuck[0]).all()


@pytest.mark.parametrize('preset', ['seed', 'frame_450', 'racing_250'])
def test_every_preset_flies_the_kernel_as_its_offline_loop(preset):
    document = {'campaign': {'runs': 8, 'duration': 1.0, 'seed': 2, 'block': 8},
                'vehicle': {'actuation': 'motors', 'preset': preset},
                'inertia': {'scale': {'uniform': [0.8, 1.2]}},
                'rotors': {'thrust_coefficient': {'uniform': [0.9, 1.1]},
                           'time_constant_up': {'uniform': [0.02, 0.04]}},
                'faults': {'motor_efficiency': {'uniform': [0.3, 1.0]},
                           'motor': {'choice': [1, 3]}, 'time': {'uniform': [0.0, 1.0]},
                           'imu_dropout': 0.03, 'imu_dropout_time': {'uniform': [0.0, 1.0]}},
                'setpoint': {'time': 0.3, 'roll': {'uniform': [-0.5, 0.5]}}}
    # Each preset's own k_f, about the sampled factor.
    nominal = config.parse({'vehicle': document['vehicle']}).vehicle.thrust_coefficient
    document['rotors']['thrust_coefficient'] = {'uniform': [0.9 * nominal, 1.1 * nominal]}
    check_block(document)


def test_a_diverging_and_a_clamped_rotor_plant_are_held_and_flagged():
    for torque, flag in ((1e308, 'diverged'), (1.0, 'clamped')):
        document = dict(CRAZYFLIE, campaign={'runs': 6, 'duration': 0.3, 'block': 6},
                        disturbance={'profile': 'constant', 'torque': [torque, 0.0, 0.0]})
        _, out = check_block(document)
        assert out[flag].all()


def test_the_shipped_rotor_campaign_loads_and_its_first_runs_replay_exactly():
    c = campaign.load(SHIPPED)
    assert c.motors and c.controller.output == 'motors' and c.vehicle.rotor_geometry == 'quad_x'
    cols = runs.columns(c, 0)
    few = {name: values[:16] for name, values in cols.items()}
    out = runs.evaluate_columns(c, few)
    for j in range(16):
        row = {k: v[j] for k, v in out.items()}
        _, figures = campaign.replay(c, row)
        for name in FIGURES:
            assert same(figures[name], row[name]), (j, name)


def test_the_runner_precompiles_the_rotor_kernel_and_runs_the_campaign(tmp_path):
    from quad_attitude_sim.control import batch
    c = config.parse(dict(CRAZYFLIE, campaign={'runs': 10, 'duration': 0.2, 'block': 4}))
    runner.prepare_kernels(c)
    ready = set(batch.closed_loop_rows.overloads)
    done = runner.run(c, str(tmp_path / 'out'))
    # The blocks ran on the signature compiled before them: none compiled on the way.
    assert set(batch.closed_loop_rows.overloads) == ready
    table = runner.read(done['results'])
    again = runs.evaluate(c, 1)
    assert table.num_rows == 10
    for name in FIGURES:
        got = table.column(name).to_numpy(zero_copy_only=False)[4:8]
        assert all(same(a, b) for a, b in zip(got, again[name])), name


def test_a_preset_sets_the_vehicle_the_rotors_and_the_controller():
    c = config.parse({'vehicle': {'actuation': 'motors', 'preset': 'crazyflie'}})
    sim, control = motors.read_preset('crazyflie')
    assert c.vehicle.step_size == sim['step_size']
    assert c.vehicle.thrust_coefficient == sim['thrust_coefficient']
    assert c.sampled['rotors.time_constant_up'].values == (sim['rotor_time_constant_up'],)
    assert c.sampled['inertia_jx'].values == (sim['inertia'][0],)
    z = c.sampled['inertia_ratio'].values[0] * (sim['inertia'][0] + sim['inertia'][1])
    assert z == pytest.approx(sim['inertia'][2], rel=1e-15)
    assert list(c.controller.rate_gain) == control['rate_gain']
    assert c.sampled['rate_gain.z'].values == (control['rate_gain'][2],)
    assert c.controller.hover_thrust == control['hover_thrust']
    # A key of the configuration wins over the preset's.
    c = config.parse({'vehicle': {'actuation': 'motors', 'preset': 'crazyflie',
                                  'step_size': 0.004}})
    assert c.vehicle.step_size == 0.004


@pytest.mark.parametrize('change, key', [
    ({'actuator_time_constant': 0.02}, 'actuator_time_constant'),
    ({'actuator_time_constant': {'uniform': [0.0, 0.02], 'zero': 0.5}},
     'actuator_time_constant'),
    ({'rotors': {'time_constant_up': {'uniform': [0.0005, 0.05]}}}, 'rotors.time_constant_up'),
    ({'rotors': {'drag_coefficient': {'uniform': [0.0, 1e-9]}}}, 'rotors.drag_coefficient'),
    ({'rotors': {'min_speed': {'uniform': [0.0, 2000.0]}, 'max_speed': 1900.0}},
     'rotors.min_speed'),
    ({'rotors': {'spin': 1.0}}, 'rotors.spin'),
    ({'faults': {'motor_efficiency': {'uniform': [0.5, 1.2]}}}, 'faults.motor_efficiency'),
    ({'faults': {'motor': 5}}, 'faults.motor'),
    ({'faults': {'motor': {'uniform': [1, 4]}}}, 'faults.motor'),
    ({'faults': {'gyro_stuck_axes': 'w'}}, 'faults.gyro_stuck_axes'),
    ({'faults': {'imu_dropout': -0.1}}, 'faults.imu_dropout'),
    ({'controller': {'kind': 'compiled', 'target': 'examples.geometric_law:law'}},
     'controller.kind'),
    ({'controller': {'kind': 'policy', 'target': 'policy.onnx'}}, 'controller.kind'),
    ({'controller': {'kind': 'python', 'target': 'examples.numpy_cascade:NumpyCascade',
                     'output': 'torque'}}, 'controller.output'),
    ({'controller': {'output': 'torque'}}, 'controller.output'),
    ({'vehicle': {'actuation': 'motors', 'preset': 'no_such_vehicle'}}, 'vehicle.preset'),
])
def test_a_rotor_configuration_that_cannot_fly_is_refused_naming_its_key(change, key):
    document = {'vehicle': {'actuation': 'motors', 'preset': 'crazyflie'}, **change}
    with pytest.raises(ParameterError) as caught:
        config.parse(document)
    assert caught.value.name == key, str(caught.value)


@pytest.mark.parametrize('document, key', [
    ({'faults': {'motor_efficiency': 0.5}}, 'faults.motor_efficiency'),
    ({'faults': {'motor': 2}}, 'faults.motor'),
    ({'rotors': {'thrust_coefficient': 1e-6}}, 'rotors'),
    ({'controller': {'output': 'motors'}}, 'controller.output'),
    ({'vehicle': {'actuation': 'motors', 'preset': 'racing_250'},
      'rotors': {'arm_length': 0.1}}, 'rotors.arm_length'),
])
def test_rotor_keys_without_the_rotors_are_refused_naming_the_key(document, key):
    with pytest.raises(ParameterError) as caught:
        config.parse(document)
    assert caught.value.name == key, str(caught.value)


def test_a_torque_campaign_draws_as_before():
    # The rotors' columns join only with actuation motors: the shipped campaign's draws
    # and columns are those of a configuration without them.
    c = campaign.load(os.path.join(os.path.dirname(SHIPPED), 'campaign.yaml'))
    assert not c.motors
    assert not any(name.startswith(('rotors.', 'faults.')) for name in c.sampled)


def test_study_campaign_replay_runs_a_rotor_run_again_bit_for_bit_and_writes_its_faults(
        tmp_path, capsys):
    import yaml
    document = dict(CRAZYFLIE, campaign={'runs': 12, 'duration': 0.8, 'seed': 3, 'block': 6})
    path = tmp_path / 'motors.yaml'
    path.write_text(yaml.safe_dump(document))
    out = tmp_path / 'out'
    assert study.main(['campaign', '--config', str(path), '--out', str(out), '--workers', '1',
                       '--quiet']) == 0
    assert study.main(['campaign-replay', '--out', str(out), '--index', '7', '--params-out',
                       str(tmp_path / 'params')]) == 0
    assert 'bit for bit: yes' in capsys.readouterr().out
    c = config.parse(document)
    row = campaign.row(str(out / 'results.parquet'), 7)
    inputs = campaign.inputs(c, row)
    sim = study.read_node_params(str(tmp_path / 'params' / 'attitude_sim.yaml'))
    scene = scenario.read_params_file(str(tmp_path / 'params' / 'scenario.yaml'))
    assert sim.with_changes(lockstep=False, lockstep_handshake=False, publish_clock=False,
                            command_timeout=inputs.sim.command_timeout) == inputs.sim
    assert scene.faults.as_dict() == inputs.faults.as_dict()


# The rotor campaign without dropouts (a python controller is called for every run at
# every sample; the command of a run whose imu is dropped is held, which the cascade's
# own integral does not see).
PYTHON_ROTORS = dict(CRAZYFLIE, campaign={'runs': 24, 'duration': 0.8, 'seed': 4, 'block': 24},
                     faults={k: v for k, v in CRAZYFLIE['faults'].items()
                             if not k.startswith('imu_dropout')})
USER = 'user_controllers'


def python_rotors(name):
    return dict(PYTHON_ROTORS, controller={'kind': 'python', 'target': f'{USER}:{name}'})


def test_a_python_controller_commands_the_rotors_as_the_cascade_does_bit_for_bit():
    # The cascade and its allocation, interpreted per run in the controller, through the
    # stepped kernel's rotor plant step: the same arithmetic as the compiled kernel's.
    from quad_attitude_sim.campaign import controllers
    reference = runs.evaluate(config.parse(PYTHON_ROTORS), 0)
    c = config.parse(python_rotors('RotorCascade'))
    controllers.check(c)
    out = controllers.evaluate_block(c, 0)
    for name in FIGURES:
        assert all(same(a, b) for a, b in zip(out[name], reference[name])), name
    assert not out['controller_failed'].any()
    # The faults act on the python controller's runs too: some fail, some pass.
    assert (out['faults.time'] < c.duration).any()
    assert 0 < out['passed'].sum() < len(out['passed'])


def test_a_python_rotor_controller_that_gives_nan_fails_that_run_only():
    from quad_attitude_sim.campaign import controllers
    reference = runs.evaluate(config.parse(PYTHON_ROTORS), 0)
    out = controllers.evaluate_block(config.parse(python_rotors('NanRotorCascade')), 0)
    assert list(np.flatnonzero(out['controller_failed'])) == [3]
    assert not out['passed'][3] and out['margin'][3] == -np.inf
    others = np.arange(len(out['index'])) != 3
    for name in FIGURES:
        assert all(same(a, b) for a, b in zip(out[name][others], reference[name][others])), name


def test_a_python_controller_giving_torque_to_the_rotors_is_refused_naming_n_4():
    from quad_attitude_sim.campaign import controllers
    c = config.parse(python_rotors('TorqueForRotors'))
    with pytest.raises(ParameterError) as caught:
        controllers.check(c)
    assert caught.value.name == 'controller.target'
    assert 'shape (2, 3)' in str(caught.value) and 'rotor speeds (2, 4)' in str(caught.value)
