"""The estimator in the campaign kernel: its section, its field map, its rows, bit for bit."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from quad_attitude_sim.campaign import config, controllers, estimation, offline, runner, runs
from quad_attitude_sim.control import batch, estimation_kernel, estimator
from quad_attitude_sim.control import params as control_params
from quad_attitude_sim.control.closed_loop import run_closed_loop
from quad_attitude_sim.physics import quaternion
from quad_attitude_sim.sim import sensors
from quad_attitude_sim.sim.params import ParameterError
from test_controllers import numpy_cascade_within_1e_9
from test_kernel import check_block, DISTURBANCES, MODELS, same
import yaml

ROOT = os.path.join(os.path.dirname(__file__), '..', '..', '..')
EPS = np.finfo(float).eps

# Every estimator model on for some runs and off for others within one block: the
# accelerometer's noise, walk and bias, the magnetometer's noise and bias (each zero in
# some runs, so that some runs' sensors read their truths), sampled gains and declinations
# (the estimator's own, off the field's), the field's inclination and strength.
ESTIMATOR = {
    'gain': {'uniform': [0.3, 6.0]},
    'bias_gain': {'uniform': [0.0, 0.2], 'zero': 0.25},
    'declination': {'uniform': [-0.3, 0.3]},
    'accelerometer': {'noise_density': {'uniform': [0.0, 0.02], 'zero': 0.3},
                      'bias_random_walk': {'uniform': [0.0, 0.02], 'zero': 0.5},
                      'bias': [{'uniform': [-0.2, 0.2], 'zero': 0.5}, 0.0, 0.05]},
    'magnetometer': {'noise_density': {'uniform': [0.0, 4e-7], 'zero': 0.3},
                     'bias': [{'uniform': [-2e-6, 2e-6], 'zero': 0.5}, 0.0, 0.0]},
    'magnetic_field': {'declination': {'uniform': [-3.0, 3.0]},
                       'inclination': {'uniform': [-1.4, 1.4]},
                       'strength': {'uniform': [2.5e-5, 6.5e-5]}},
}


def with_estimator(runs_, section=ESTIMATOR, **changes):
    document = dict(MODELS, estimator=section, **changes)
    document['campaign'] = dict(MODELS['campaign'], runs=runs_, block=runs_)
    return document


def test_every_run_with_the_estimator_is_bit_for_bit_its_offline_closed_loop():
    # 24 runs over the four model combinations of the kernel, a gust, every sensor model.
    c, out = check_block(with_estimator(24, disturbance=DISTURBANCES['gust']))
    assert c.estimator is not None
    tensor = out['inertia_products.xy'] != 0.0
    lagged = out['actuator_time_constant'] > 0.0
    assert {(bool(t), bool(g)) for t, g in zip(tensor, lagged)} == {
        (False, False), (False, True), (True, False), (True, True)}
    for name in ('accelerometer_noise_density', 'accelerometer_bias.x',
                 'magnetometer_noise_density', 'magnetometer_bias.x'):
        assert (out[name] == 0.0).any() and (out[name] != 0.0).any(), name
    # The runner prepared what the block ran: nothing is left to compile.
    assert runner.prepare_kernels(c) == 0


def test_estimator_variants_decimation_no_magnetometer_and_a_restarted_time_base():
    # Without products and lag (one signature): use_mag false, the initial orientation,
    # publish_decimation 3 (the readings before the first published step are the truth,
    # then held), and a max_update_interval below the step for some runs (no propagation).
    base = dict(MODELS, inertia={'jx': 0.002, 'jy': 0.002, 'ratio': 0.9},
                actuator_time_constant=0.0, vehicle={'publish_decimation': 3})
    for section in (
            dict(ESTIMATOR, use_mag=False),
            dict(ESTIMATOR, initialize_from_sample=False,
                 initial_orientation=[0.05, -0.02, 0.3, 0.95],
                 max_update_interval={'choice': [0.5, 0.01]})):
        document = dict(base, estimator=section)
        document['campaign'] = dict(MODELS['campaign'], runs=8, block=8)
        c, out = check_block(document)
    assert set(out['estimator.max_update_interval']) == {0.5, 0.01}


def test_the_estimator_rows_are_attitude_estimator_updates():
    # The passes, interpreted, on a few bodies against the estimator's own update: the
    # same bits for random readings, with and without the magnetometer and propagation.
    rng = np.random.default_rng(5)
    n, h = 4, 0.0125
    e = estimation_kernel.example(n)
    e.gains[0], e.gains[1] = [0.5, 2.0, 8.0, 1.0], [0.0, 0.02, 0.5, 0.1]
    declination = np.array([0.0, 0.06, -1.2, 2.5])
    e.heading[:] = 0.5 * math.pi - declination
    e.use_mag[:] = [True, False, True, True]
    e.propagate[:] = [True, True, True, False]
    filters = []
    for j in range(n):
        p = control_params.validate_estimator({
            'gain': float(e.gains[0, j]), 'bias_gain': float(e.gains[1, j]),
            'declination': float(declination[j]), 'use_mag': bool(e.use_mag[j]),
            'max_update_interval': 0.5 if e.propagate[j] else 0.01})
        filters.append(estimator.AttitudeEstimator(p))
    for k in range(50):
        rate = rng.normal(0.0, 1.0, (3, n))
        e.force[:] = rng.normal(0.0, 3.0, (3, n)) + [[0.0], [0.0], [9.8]]
        e.field_body[:] = rng.normal(0.0, 3e-5, (3, n))
        if k == 0:
            for j in range(n):
                mag = tuple(e.field_body[:, j]) if e.use_mag[j] else None
                e.q[:, j] = estimation_kernel.first_estimate(
                    filters[j].params, float(e.heading[j]), tuple(e.force[:, j]), mag)
        estimation_kernel.filter_chunk(e, rate, k == 0, h, 0, n)
        for j, f in enumerate(filters):
            q, r = f.update(round(k * h * 1e9), tuple(rate[:, j]), tuple(e.force[:, j]),
                            tuple(e.field_body[:, j]) if f.params.use_mag else None)
            assert all(same(a, b) for a, b in zip(q, e.attitude[:, j])), (k, j)
            assert all(same(a, b) for a, b in zip(r, e.rates[:, j])), (k, j)


def test_the_field_map_is_the_magnetometers_convention():
    # The defaults give attitude_sim's default field back, to the rounding of the map.
    field = estimation.field_enu(*estimation.FIELD_DEFAULTS.values())
    strength = estimation.FIELD_DEFAULTS['strength']
    assert np.allclose(field, sensors.MAGNETIC_FIELD, rtol=0.0, atol=8 * EPS * strength)
    assert estimation.FIELD_DEFAULTS['declination'] == control_params.DEFAULT_DECLINATION
    # For any declination D, inclination I and attitude, the magnetometer's reading of the
    # mapped field, turned back to the world frame, points at pi/2 - D from east (the
    # estimator's heading) and I below the horizontal; the estimator's first sample
    # recovers the attitude's yaw from it.
    rng = np.random.default_rng(2)
    for _ in range(200):
        d, i = rng.uniform(-math.pi, math.pi), rng.uniform(-1.4, 1.4)
        q = quaternion.from_euler(*rng.uniform([-0.6, -0.6, -math.pi], [0.6, 0.6, math.pi]))
        world = tuple(float(v) for v in estimation.field_enu(d, i, 5e-5))
        body = sensors.Magnetometer(field=world).truth(q)
        hx, hy, hz = quaternion.rotate(q, body)
        # A handful of roundings on unit-sized values: well within 100 ulp of an angle.
        tolerance = 100 * EPS * math.pi
        assert abs(estimator._wrap(math.atan2(hy, hx) - (0.5 * math.pi - d))) < tolerance
        assert abs(math.atan2(-hz, math.hypot(hx, hy)) - i) < tolerance
        accel = sensors.specific_force(q, None, None, None, 9.80665)
        start = estimator.initial_attitude(accel, body, 0.5 * math.pi - d)
        error = quaternion.multiply(quaternion.conjugate(start), q)
        assert math.hypot(*error[:3]) < tolerance / (math.cos(i) * 0.8)


def test_the_sensor_defaults_are_the_adis16448_files():
    with open(os.path.join(ROOT, 'config', 'imu_adis16448.yaml')) as f:
        values = yaml.safe_load(f)['/**/attitude_sim']['ros__parameters']
    c = config.parse({'estimator': {}})
    for name, key in (('accelerometer_noise_density', 'accelerometer_noise_density'),
                      ('accelerometer_bias_random_walk', 'accelerometer_bias_random_walk'),
                      ('magnetometer_noise_density', 'magnetometer_noise_density')):
        assert c.sampled[name].values == (values[key],), name
    d = control_params.estimator_defaults()
    assert c.estimator == d
    assert c.sampled['estimator.gain'].values == (d.gain,)
    # The estimator's declination follows each run's field unless given.
    cols = runs.columns(c, 0)
    assert (cols['estimator.declination'] == cols['magnetic_field.declination']).all()
    assert np.allclose(np.array([cols[f'magnetic_field.{a}'][0] for a in 'xyz']),
                       sensors.MAGNETIC_FIELD, rtol=0.0, atol=8 * EPS * 5e-5)


def test_no_estimator_section_changes_nothing():
    c = config.parse(MODELS)
    assert c.estimator is None
    cols = runs.columns(c, 0)
    assert not [k for k in cols if k.startswith(('estimator', 'accelerometer', 'magnet'))]
    assert batch.signatures()[0][1][-1] is None
    assert isinstance(batch.signatures(estimator=True)[0][1][-1],
                      estimation_kernel.Estimation)


@pytest.mark.parametrize('section, key', [
    ({'gain': -1.0}, 'estimator.gain'),
    ({'gain': {'uniform': [-0.5, 2.0]}}, 'estimator.gain'),
    ({'declination': {'uniform': [0.0, 4.0]}}, 'estimator.declination'),
    ({'max_update_interval': 0.0}, 'estimator.max_update_interval'),
    ({'world_frame': 'ned'}, 'estimator.world_frame'),
    ({'use_mag': 'yes'}, 'estimator.use_mag'),
    ({'initial_orientation': [0.0, 0.0, 0.0, 0.0]}, 'estimator.initial_orientation'),
    ({'frame_id': 'imu'}, 'estimator.frame_id'),
    ({'accelerometer': {'noise_density': {'uniform': [-1.0, 1.0]}}},
     'estimator.accelerometer.noise_density'),
    ({'accelerometer': {'bias': [0.0, 0.0]}}, 'estimator.accelerometer.bias'),
    ({'magnetometer': {'bias_random_walk': 1.0}}, 'estimator.magnetometer.bias_random_walk'),
    ({'magnetic_field': {'inclination': 2.0}}, 'estimator.magnetic_field.inclination'),
    ({'magnetic_field': {'strength': {'uniform': [0.0, 1e-4]}}},
     'estimator.magnetic_field.strength'),
    ({'magnetic_field': {'declination': {'uniform': [-4.0, 0.0]}}},
     'estimator.magnetic_field.declination'),
])
def test_bad_estimator_sections_are_refused_naming_the_key(section, key):
    with pytest.raises(ParameterError) as caught:
        config.parse({'estimator': section})
    assert caught.value.name == key, str(caught.value)


def test_the_cascade_as_a_compiled_law_flies_on_the_estimate_bit_for_bit():
    # The fused kernel runs the same filter before its law: the reference cascade as a
    # compiled law gives the reference kernel's table with the estimator, every bit.
    document = with_estimator(24, disturbance=DISTURBANCES['gust'])
    reference = runs.evaluate(config.parse(document), 0)
    law = config.parse(dict(document, controller={
        'kind': 'compiled', 'target': 'examples.compiled_cascade:law'}))
    controllers.check(law)
    mine = controllers.evaluate_block(law, 0)
    for name in runs.FIGURES:
        assert all(same(a, b) for a, b in zip(reference[name], mine[name])), name
    # A run of the law replays alone, with its estimator.
    row = controllers.replay(law, controllers.identity(law), 5)
    assert all(same(row[name], mine[name][5]) for name in runs.FIGURES)


def test_the_numpy_cascade_flies_on_the_estimate_as_the_kernel_within_1e_9():
    # The python path runs the kernel's estimator passes between its plant steps, and the
    # cascade gets the estimate: the reference kernel's table within the numpy cascade's
    # own 1e-9 (test_controllers: numpy's sqrt and arctan2 an ulp or so off per sample).
    document = with_estimator(24, disturbance=DISTURBANCES['gust'])
    numpy_cascade_within_1e_9(document)


def test_a_replayed_row_is_run_closed_loop_with_its_estimator(tmp_path):
    # The row's inputs are the offline loop's: its sensors, its field and its estimator.
    c = config.parse(with_estimator(3))
    cols = runs.columns(c, 0)
    row = {k: v[1] for k, v in cols.items()}
    inputs = offline.inputs(c, row)
    assert inputs.estimator.gain == row['estimator.gain']
    assert inputs.estimator.declination == row['estimator.declination']
    assert list(inputs.sim.magnetic_field) == [row[f'magnetic_field.{a}'] for a in 'xyz']
    assert inputs.sim.accelerometer_bias[0] == row['accelerometer_bias.x']
    run = run_closed_loop(inputs.sim, inputs.controller, 4,
                          attitude_setpoint=inputs.setpoint, estimator=inputs.estimator)
    assert not np.array_equal(run.seen_orientation, run.orientation)
    # The controller flew on the estimate: without it the same run goes otherwise.
    truth = run_closed_loop(inputs.sim, inputs.controller, 4, attitude_setpoint=inputs.setpoint)
    assert not np.array_equal(run.torque_cmd, truth.torque_cmd)
    # The nodes' files carry the same estimator, in lockstep.
    paths = offline.write_params(c, row, str(tmp_path))
    with open(tmp_path / 'attitude_estimator.yaml') as f:
        written = yaml.safe_load(f)['/**/attitude_estimator']['ros__parameters']
    assert str(tmp_path / 'attitude_estimator.yaml') in paths
    assert written['lockstep'] is True and written['gain'] == row['estimator.gain']
    with open(tmp_path / 'attitude_sim.yaml') as f:
        sim = yaml.safe_load(f)['/**/attitude_sim']['ros__parameters']
    assert sim['magnetic_field'] == [row[f'magnetic_field.{a}'] for a in 'xyz']


def test_study_campaign_with_the_estimator_replays_a_run_bit_for_bit(tmp_path):
    # Over the command line: the runner prepares the estimator's kernel, runs two blocks,
    # and campaign-replay finds the row again offline (run_closed_loop with the estimator).
    document = {'campaign': {'runs': 8, 'duration': 0.6, 'seed': 4, 'block': 4},
                'gyro': {'noise_density': 3.4e-4, 'bias_random_walk': 3.9e-5},
                'setpoint': {'time': 0.1, 'roll': {'uniform': [-0.5, 0.5]}},
                'estimator': {'gain': {'uniform': [1.0, 4.0]},
                              'magnetic_field': {'declination': {'uniform': [-0.5, 0.5]}}}}
    path = tmp_path / 'c.yaml'
    path.write_text(yaml.safe_dump(document))
    root = os.path.abspath(ROOT)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [root] + os.environ.get('PYTHONPATH', '').split(os.pathsep)))
    study = [sys.executable, '-m', 'quad_attitude_sim.cli.study']
    out = str(tmp_path / 'out')
    done = subprocess.run(study + ['campaign', '--config', str(path), '--out', out,
                                   '--workers', '1', '--quiet', '--no-figures'],
                          cwd=root, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    for index in ('5', '2'):
        replay = subprocess.run(study + ['campaign-replay', '--out', out, '--index', index],
                                cwd=root, env=env, capture_output=True, text=True,
                                timeout=600)
        assert replay.returncode == 0, replay.stderr
        assert 'equals the campaign row bit for bit: yes' in replay.stdout
