"""The compiled closed loop against the offline loop of Simulator and AttitudeController, bits."""

import math

import numpy as np
import pytest
from quad_attitude_sim.campaign import config, offline as replay, runs
from quad_attitude_sim.control import metrics
from quad_attitude_sim.control import params as control_params
from quad_attitude_sim.control.closed_loop import run_closed_loop
from quad_attitude_sim.sim import params

FIGURES = metrics.FIELDS + ('diverged', 'clamped', 'passed')

# Every model the campaign samples, on for some runs and off for others within one block:
# the full tensor (products zero half the time), the lag (off a third of the time), the
# gyro (noise, walk and bias each off for some runs), initial rates, setpoints, gains.
MODELS = {
    'campaign': {'runs': 12, 'duration': 1.5, 'seed': 11, 'block': 12},
    'inertia': {'scale': {'uniform': [0.7, 1.3]}, 'jx': {'uniform': [0.0017, 0.0023]},
                'jy': {'uniform': [0.0017, 0.0023]}, 'ratio': {'uniform': [0.8, 0.95]},
                'products': [{'uniform': [-3e-5, 3e-5], 'zero': 0.5}, 0.0,
                             {'uniform': [-1e-5, 1e-5]}]},
    'actuator_time_constant': {'uniform': [0.00625, 0.04], 'zero': 0.35},
    'gyro': {'noise_density': {'uniform': [0.0, 2e-3], 'zero': 0.3},
             'bias_random_walk': {'uniform': [0.0, 1e-3], 'zero': 0.5},
             'bias': [{'uniform': [-0.02, 0.02], 'zero': 0.5}, 0.0, 0.01]},
    'initial_angular_velocity': [{'uniform': [-2.0, 2.0]}, {'uniform': [-2.0, 2.0]}, 0.3],
    'setpoint': {'time': {'uniform': [0.0, 0.8]}, 'roll': {'uniform': [-1.0, 1.0]},
                 'pitch': {'uniform': [-0.7, 0.7]}, 'yaw': {'uniform': [-2.0, 2.0]}},
    'gains': {'rate_gain': [{'uniform': [0.03, 0.1]}, {'uniform': [0.03, 0.1]}, 0.14],
              'attitude_gain': [{'uniform': [4.0, 14.0]}, 10.0, {'uniform': [2.0, 8.0]}],
              'rate_integral_gain': [{'uniform': [0.0, 0.5]}, 0.28, 0.56],
              'rate_derivative_gain': [{'uniform': [0.0, 5e-4]}, 2e-4, 4e-4]},
    'pass': {'settling_time': 1.0},
}
DISTURBANCES = {
    'zero': {'profile': 'zero'},
    'constant': {'profile': 'constant', 'torque': [{'uniform': [-0.02, 0.02]}, 0.01, 0.0]},
    'step': {'profile': 'step', 'torque': [0.0, {'uniform': [-0.05, 0.05]}, 0.01],
             'time': {'uniform': [0.0, 1.5]}},
    'gust': {'profile': 'gust', 'torque': [{'uniform': [-0.1, 0.1]}, 0.05, 0.0],
             'start': {'uniform': [0.2, 1.2]}, 'duration': {'uniform': [0.01, 0.3]}},
    'turbulence': {'profile': 'turbulence', 'sigma': [{'uniform': [0.0, 0.03]}, 0.01, 0.0],
                   'correlation_time': [{'uniform': [0.02, 0.5]}, 0.2, 0.2]},
    # A turbulence sampled more often than the loop steps, and less often.
    'turbulence fast': {'profile': 'turbulence', 'sigma': [0.01, 0.02, 0.01],
                        'correlation_time': [0.1, 0.3, 0.2], 'sample_time': 0.004},
    'turbulence slow': {'profile': 'turbulence', 'sigma': [0.01, 0.02, 0.01],
                        'correlation_time': [0.1, 0.3, 0.2], 'sample_time': 0.03},
}


def same(a, b):
    a, b = float(a), float(b)
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b) or (
        math.isnan(a) and math.isnan(b))


def check_block(document, names=FIGURES):
    """Evaluate block 0 in the kernel and replay each run offline; every figure equal."""
    c = config.parse(document)
    out = runs.evaluate(c, 0)
    for j in range(len(out['index'])):
        row = {k: v[j] for k, v in out.items()}
        _, figures = replay.replay(c, row)
        for name in names:
            assert same(figures[name], row[name]), (j, name, figures[name], row[name])
    return c, out


@pytest.mark.parametrize('kind', sorted(DISTURBANCES))
def test_every_run_of_a_block_is_bit_for_bit_its_offline_closed_loop(kind):
    c, out = check_block(dict(MODELS, disturbance=DISTURBANCES[kind]))
    # The block held every model combination the kernel compiles separately.
    tensor = out['inertia_products.xy'] != 0.0
    lagged = out['actuator_time_constant'] > 0.0
    assert {(bool(t), bool(g)) for t, g in zip(tensor, lagged)} == {
        (False, False), (False, True), (True, False), (True, True)}


def test_gyro_on_published_steps_only_and_a_step_after_the_run():
    # publish_decimation 3: the gyro samples every third step; the step of some runs comes
    # after the run's end (their step figures are NaN).
    document = dict(MODELS, vehicle={'publish_decimation': 3},
                    disturbance=DISTURBANCES['gust'],
                    setpoint={'time': {'uniform': [0.5, 2.5]}, 'roll': 0.4})
    c, out = check_block(document)
    assert np.isnan(out['rise_time'][out['setpoint.time'] >= c.duration]).all()


def test_a_diverging_plant_is_held_and_a_clamped_one_is_flagged():
    # A constant torque of 1e308 N m makes the state overflow at the first step (the
    # plant holds its initial state, the gyro keeps reading it); a gust of 1 N m drives
    # the rates into the 30 rad/s clamp.
    for torque, flag in ((1e308, 'diverged'), (1.0, 'clamped')):
        document = dict(MODELS, disturbance={'profile': 'constant', 'torque': [torque, 0.0,
                                                                               0.0]})
        _, out = check_block(document)
        assert out[flag].all()
        assert not out['passed'].any()


def test_the_kernel_runs_the_offline_loop_of_the_studies_vehicle():
    # The plain loop: the closed-loop study's vehicle and controller (no sampling), one
    # 30 degree roll step; the run's figures from the offline arrays.
    document = {'campaign': {'runs': 1, 'duration': 2.0},
                'setpoint': {'time': 0.5, 'roll': math.radians(30.0)}}
    c, out = check_block(document)
    run = run_closed_loop(params.defaults(), control_params.controller_defaults(), c.steps,
                          attitude_setpoint=replay.inputs(c, {k: v[0] for k, v in
                                                              out.items()}).setpoint)
    roll = np.array([math.atan2(2.0 * (q[3] * q[0] + q[1] * q[2]),
                                1.0 - 2.0 * (q[0] ** 2 + q[1] ** 2)) for q in run.orientation])
    # The 10-90 % rise of the roll angle, as the closed-loop study measures it, agrees with
    # the campaign's (measured on the sine of the half angle) to a sample.
    t = run.time
    low = t[np.argmax(roll >= 0.1 * math.radians(30.0))]
    high = t[np.argmax(roll >= 0.9 * math.radians(30.0))]
    assert abs(out['rise_time'][0] - (high - low)) <= 2.0 * c.vehicle.step_size
