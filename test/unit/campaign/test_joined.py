"""The estimator and the rotors with their faults in one campaign kernel, bit for bit."""

import numpy as np
import pytest
from quad_attitude_sim.campaign import config, offline, runner, runs
from quad_attitude_sim.control import batch
from quad_attitude_sim.sim.params import ParameterError
from test_campaign_estimation import ESTIMATOR
from test_controllers import numpy_cascade_within_1e_9
from test_kernel import DISTURBANCES, MODELS
from test_motors import check_block, CRAZYFLIE, same

# The Crazyflie's campaign of test_motors (sampled rotors, a motor-efficiency fault, stuck
# axes, dropouts, both inertia models, the gyro) flown on the estimate of test_campaign_
# estimation's sampled estimator and sensors. The estimator's max_update_interval is
# drawn about the dropouts' lengths (up to 0.2 s): a dropout longer than it restarts the
# estimator's time base when the imu comes back, a shorter one propagates over the gap;
# 0.001 s (below the 2 ms step) never propagates.
JOINED = dict(CRAZYFLIE, campaign={'runs': 32, 'duration': 1.0, 'seed': 9, 'block': 32},
              estimator=dict(ESTIMATOR, max_update_interval={'choice': [0.5, 0.03, 0.001]}))


def test_every_run_on_the_estimate_with_rotors_and_faults_is_its_offline_closed_loop():
    c, out = check_block(JOINED)
    assert c.estimator is not None and c.motors
    # The block held what the kernel treats apart: both inertia models, every fault on
    # for some runs, and dropouts both shorter and longer than the estimator's interval.
    assert set(out['inertia_products.xy'] != 0.0) == {False, True}
    assert (out['faults.time'] < c.duration).any() and (out['faults.motor_efficiency'] < 1).all()
    assert set(out['faults.gyro_stuck_axes']) == {0.0, 1.0, 6.0, 7.0}
    length, interval = out['faults.imu_dropout'], out['estimator.max_update_interval']
    start = out['faults.imu_dropout_time']
    inside = (length > 0.0) & (start + length < c.duration)
    assert (inside & (length > interval)).any() and (inside & (length < interval)).any()
    assert (length == 0.0).any()
    # The controller flew on the estimate: the same runs on the true attitude go otherwise.
    truth = runs.evaluate(config.parse({k: v for k, v in JOINED.items() if k != 'estimator'}),
                          0)
    assert not all(same(a, b) for a, b in zip(truth['peak_error'], out['peak_error']))


def test_a_dropout_leaves_the_estimate_as_it_was_and_the_estimator_resumes_on_its_clock():
    # One run, a dropout of 0.05 s from 0.2 s, stuck y from 0.3 s: replayed offline, the
    # estimate is held over the dropped samples and moves again after them; the kernel
    # agrees to the bit with the estimator's interval above the gap (it propagates over
    # it) and below it (its time base restarts).
    for interval in (0.5, 0.03):
        document = dict(JOINED, campaign={'runs': 2, 'duration': 0.5, 'seed': 1, 'block': 2},
                        faults={'imu_dropout': 0.05, 'imu_dropout_time': 0.2,
                                'gyro_stuck_axes': 'y', 'gyro_stuck_time': 0.3,
                                'motor_efficiency': 0.7, 'time': 0.25},
                        estimator=dict(ESTIMATOR, max_update_interval=interval))
        c, out = check_block(document)
        run, _ = offline.replay(c, {k: v[0] for k, v in out.items()})
        dropped = np.flatnonzero(run.imu_dropped)
        assert len(dropped) == round(0.05 / c.vehicle.step_size)
        seen, held, back = run.seen_orientation, dropped[0] - 1, dropped[-1] + 1
        assert (seen[dropped] == seen[held]).all()
        # Back after 0.05 s: propagated over the gap within the interval; past it the
        # first update only restarts the time base (the estimate as it was), then moves.
        assert (seen[back] == seen[held]).all() == (interval < 0.05)
        assert not (seen[back + 1] == seen[held]).all()


def test_the_joined_campaign_compiles_on_demand_and_its_table_is_the_same_on_1_and_2_workers(
        tmp_path):
    # Its signatures are not among the warmed ones (the ideal plant's four, no pass):
    # the runner compiles them before the blocks, and the blocks compile none.
    assert all(args[4:] == (None, None, None) for _, args in batch.signatures())
    c = config.parse(dict(JOINED, campaign={'runs': 12, 'duration': 0.3, 'seed': 2,
                                            'block': 4}))
    runner.prepare_kernels(c)
    ready = set(batch.closed_loop_rows.overloads)
    tables = [runner.read(runner.run(c, str(tmp_path / f'w{workers}'),
                                     workers=workers)['results']) for workers in (1, 2)]
    assert set(batch.closed_loop_rows.overloads) == ready
    assert tables[0].num_rows == 12 and tables[0].equals(tables[1])
    again = runs.evaluate(c, 2)
    for name in runs.FIGURES:
        got = tables[0].column(name).to_numpy(zero_copy_only=False)[8:12]
        assert all(same(a, b) for a, b in zip(got, again[name])), name


# Stuck gyro axes and imu dropouts on the ideal plant (no rotors): test_kernel's block of
# every model combination (the full tensor, the lag, the gyro) under a gust, each fault on
# for some runs and off for others.
SENSOR_FAULTS = {'gyro_stuck_axes': {'choice': ['', '', 'x', 'yz', 'xyz']},
                 'gyro_stuck_time': {'uniform': [0.0, 1.2]},
                 'imu_dropout': {'uniform': [0.001, 0.3], 'zero': 0.35},
                 'imu_dropout_time': {'uniform': [0.0, 1.2]}}
IDEAL = dict(MODELS, campaign=dict(MODELS['campaign'], runs=24, block=24),
             faults=SENSOR_FAULTS, disturbance=DISTURBANCES['gust'])


def test_sensor_faults_on_the_ideal_plant_are_bit_for_bit_the_offline_loop_with_its_schedule():
    c, out = check_block(IDEAL)
    assert not c.motors
    assert not [k for k in out if k.startswith('rotors.') or k in ('faults.motor',
                                                                   'faults.motor_efficiency')]
    tensor = out['inertia_products.xy'] != 0.0
    lagged = out['actuator_time_constant'] > 0.0
    assert {(bool(t), bool(g)) for t, g in zip(tensor, lagged)} == {
        (False, False), (False, True), (True, False), (True, True)}
    assert set(out['faults.gyro_stuck_axes']) == {0.0, 1.0, 6.0, 7.0}
    length = out['faults.imu_dropout']
    assert (length == 0.0).any() and (length > 0.0).any()
    # The faults act: the same runs without them go otherwise.
    clean = runs.evaluate(config.parse({k: v for k, v in IDEAL.items() if k != 'faults'}), 0)
    assert not all(same(a, b) for a, b in zip(clean['peak_error'], out['peak_error']))
    # A run's replay holds the command through its dropout, and the stuck axis.
    j = int(np.flatnonzero((length > 0.05) & (out['faults.imu_dropout_time'] < 1.0))[0])
    run, _ = offline.replay(c, {k: v[j] for k, v in out.items()})
    dropped = np.flatnonzero(run.imu_dropped)
    assert len(dropped) and (run.torque_cmd[dropped] == run.torque_cmd[dropped[0] - 1]).all()


def test_sensor_faults_on_the_ideal_plant_with_the_estimator_are_the_offline_loop():
    # One model combination (principal axes, no lag), the estimator's interval about the
    # dropouts' lengths.
    document = dict(IDEAL, inertia={'jx': 0.002, 'jy': 0.002, 'ratio': 0.9},
                    actuator_time_constant=0.0,
                    estimator=dict(ESTIMATOR, max_update_interval={'choice': [0.5, 0.05]}))
    c, out = check_block(document)
    assert c.estimator is not None and not c.motors


def test_sensor_fault_configurations_that_cannot_fly_are_refused_naming_the_key():
    # A dropout as long as attitude_sim's command_timeout would let its command expire.
    for document in (dict(IDEAL, faults=dict(SENSOR_FAULTS, imu_dropout={'uniform': [0, 0.6]})),
                     dict(JOINED, faults={'imu_dropout': 0.5})):
        with pytest.raises(ParameterError) as caught:
            config.parse(document)
        assert caught.value.name == 'faults.imu_dropout', str(caught.value)
    with pytest.raises(ParameterError) as caught:
        config.parse(dict(IDEAL, controller={'kind': 'compiled',
                                             'target': 'examples.compiled_cascade:law'}))
    assert caught.value.name == 'controller.kind'
    # Without a sensor fault's key the draws are those of a campaign without faults.
    assert not [name for name in config.parse(MODELS).sampled if name.startswith('faults.')]


def test_a_python_rotor_controller_flies_on_the_estimate_as_the_kernel_bit_for_bit():
    # test_motors' interpreted cascade with its allocation (no dropouts: a python
    # controller is called at every sample) on the estimate, against the reference kernel.
    from quad_attitude_sim.campaign import controllers
    from test_motors import PYTHON_ROTORS, python_rotors
    reference = runs.evaluate(config.parse(dict(PYTHON_ROTORS, estimator=ESTIMATOR)), 0)
    c = config.parse(dict(python_rotors('RotorCascade'), estimator=ESTIMATOR))
    controllers.check(c)
    out = controllers.evaluate_block(c, 0)
    assert not out['controller_failed'].any()
    for name in runs.FIGURES:
        assert all(same(a, b) for a, b in zip(out[name], reference[name])), name


def test_a_numpy_controller_reads_the_stuck_gyro_on_the_ideal_plant_as_the_kernel_within_1e_9():
    # Stuck axes only (a python controller is called at every sample), one model
    # combination: the numpy cascade's table is the reference kernel's within its own
    # 1e-9 (test_controllers: numpy's sqrt and arctan2 an ulp or so off per sample).
    document = dict(IDEAL, inertia={'jx': 0.002, 'jy': 0.002, 'ratio': 0.9},
                    actuator_time_constant=0.0,
                    faults={k: v for k, v in SENSOR_FAULTS.items() if 'dropout' not in k})
    reference = numpy_cascade_within_1e_9(document)
    # The stuck axes act on these runs: without them the table is another.
    clean = runs.evaluate(config.parse({k: v for k, v in document.items() if k != 'faults'}),
                          0)
    assert not all(same(a, b) for a, b in zip(clean['peak_error'], reference['peak_error']))
