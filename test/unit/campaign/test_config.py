"""A campaign's configuration: refused before any run, naming the key; rigid bodies only."""

import math

import numpy as np
import pytest
from quad_attitude_sim.campaign import config, runs
from quad_attitude_sim.sim import params
from quad_attitude_sim.sim.params import ParameterError


def refused(document, key):
    with pytest.raises(ParameterError) as error:
        config.parse(document)
    assert error.value.name == key, str(error.value)
    assert f"'{key}'" in str(error.value)
    return str(error.value)


@pytest.mark.parametrize('document, key', [
    ({'inertia': {'jx': {'uniform': [-0.001, 0.002]}}}, 'inertia.jx'),
    ({'inertia': {'scale': 0.0}}, 'inertia.scale'),
    ({'inertia': {'ratio': {'uniform': [0.9, 1.1]}}}, 'inertia.ratio'),
    ({'actuator_time_constant': {'uniform': [0.0, 0.03]}}, 'actuator_time_constant'),
    ({'actuator_time_constant': 0.001}, 'actuator_time_constant'),
    ({'actuator_time_constant': -0.01}, 'actuator_time_constant'),
    ({'faults': {'motor_efficiency': 1.5}}, 'faults.motor_efficiency'),
    ({'faults': {'motor_efficiency': -0.1}}, 'faults.motor_efficiency'),
    ({'gyro': {'noise_density': {'uniform': [-1e-3, 1e-3]}}}, 'gyro.noise_density'),
    ({'disturbance': {'profile': 'gust', 'duration': {'uniform': [0.0, 0.1]}}},
     'disturbance.duration'),
    ({'disturbance': {'profile': 'turbulence', 'correlation_time': [0.0, 0.2, 0.2]}},
     'disturbance.correlation_time.x'),
    ({'disturbance': {'profile': 'sinusoid'}}, 'disturbance.profile'),
    ({'gains': {'rate_gain': [{'uniform': [-0.1, 0.1]}, 0.07, 0.14]}}, 'rate_gain.x'),
    ({'gains': {'rate_gain': [0.07, 0.14]}}, 'rate_gain'),
    ({'campaign': {'runs': 0}}, 'campaign.runs'),
    ({'campaign': {'duration': -4.0}}, 'campaign.duration'),
    ({'setpoint': {'roll': {'uniform': [1.0, 0.0]}}}, 'setpoint.roll.uniform'),
    ({'setpoint': {'roll': {'loguniform': [0.0, 1.0]}}}, 'setpoint.roll.loguniform'),
    ({'setpoint': {'roll': {'normal': [0.0, 1.0]}}}, 'setpoint.roll.normal'),
    ({'setpoint': {'roll': {'uniform': [0.0, 1.0], 'zero': 2.0}}}, 'setpoint.roll.zero'),
    ({'vehicle': {'max_torque': [0.1, -0.1, 0.1]}}, 'vehicle.max_torque'),
    ({'vehicle': {'inertia': [0.002, 0.002, 0.004]}}, 'vehicle.inertia'),
    ({'controller': {'rate_gain': [0.07, 0.07, 0.14]}}, 'controller.rate_gain'),
    ({'pass': {'settling': 1.0}}, 'pass.settling'),
    ({'gyroscope': {}}, 'gyroscope'),
    ({'gyro': {'noise': 1e-4}}, 'gyro.noise'),
])
def test_a_bad_range_or_an_unknown_key_is_refused_naming_the_key(document, key):
    refused(document, key)


def test_a_motor_fault_without_the_rotors_is_refused_and_none_is_neutral():
    text = refused({'faults': {'motor_efficiency': 0.5, 'time': 1.0}},
                   'faults.motor_efficiency')
    assert 'vehicle.actuation motors' in text
    assert config.parse({'faults': {'motor_efficiency': 1.0, 'time': 1.0}}).motor_efficiency == 1.0


def test_a_ratio_that_can_draw_a_body_that_is_not_rigid_is_refused():
    # J_x and J_y may differ by 2:1, so J_z = ratio (J_x + J_y) needs ratio >= 1/3.
    ranges = {'jx': {'uniform': [0.001, 0.002]}, 'jy': {'uniform': [0.001, 0.002]}}
    text = refused({'inertia': dict(ranges, ratio={'uniform': [0.3, 1.0]})}, 'inertia.ratio')
    assert 'not rigid' in text
    config.parse({'inertia': dict(ranges, ratio={'uniform': [1.0 / 3.0 + 1e-9, 1.0]})})


def test_products_are_refused_on_a_flat_plate_and_bounded_below_it():
    # The seed's body is a flat plate (ratio 1): any product of inertia makes it non-rigid.
    refused({'inertia': {'products': [1e-6, 0.0, 0.0]}}, 'inertia.products')
    # With ratio <= 0.9 the diagonal's slack is 0.1 (J_x + J_y) = 4e-4 kg m^2: products up
    # to 4e-4 / (3 sqrt(2)) are allowed, a little more is not.
    bound = 4e-4 / (3.0 * math.sqrt(2.0))
    ratio = {'uniform': [0.5, 0.9]}
    config.parse({'inertia': {'ratio': ratio, 'products': [0.99 * bound, 0.0, 0.0]}})
    refused({'inertia': {'ratio': ratio, 'products': [1.01 * bound, 0.0, 0.0]}},
            'inertia.products')


def test_every_body_an_accepted_configuration_draws_is_a_rigid_body():
    # The extreme accepted set-up: J_x, J_y 2:1 apart, ratio down to the bound, products
    # at the Weyl bound of the smallest slack. Every draw passes sim.params' rules
    # (positive definite, principal moments on the right side of the triangle inequality).
    slack = (1.0 - 0.95) * (0.001 + 0.001)
    bound = 0.999 * slack / (3.0 * math.sqrt(3.0 * 2.0))
    c = config.parse({
        'campaign': {'runs': 600, 'block': 600},
        'inertia': {'scale': {'uniform': [0.1, 10.0]}, 'jx': {'uniform': [0.001, 0.002]},
                    'jy': {'uniform': [0.001, 0.002]}, 'ratio': {'uniform': [0.6, 0.95]},
                    'products': [{'uniform': [-bound, bound]}] * 3}})
    cols = runs.columns(c, 0)
    for j in range(len(cols['index'])):
        p = params.validate({
            'inertia': [cols[f'inertia.{a}'][j] for a in 'xyz'],
            'inertia_products': [cols[f'inertia_products.{a}'][j] for a in ('xy', 'xz', 'yz')]})
        moments = np.linalg.eigvalsh(np.array(p.inertia_model.matrix()))
        assert moments[0] + moments[1] >= moments[2] * (1.0 - 1e-12)


def test_a_lag_is_zero_or_at_least_half_a_step_and_the_draws_follow_the_distribution():
    c = config.parse({'campaign': {'runs': 4000, 'block': 4000},
                      'actuator_time_constant': {'uniform': [0.00625, 0.03], 'zero': 0.25}})
    lag = runs.columns(c, 0)['actuator_time_constant']
    off = lag == 0.0
    assert np.all(off | ((lag >= 0.5 * c.vehicle.step_size) & (lag <= 0.03)))
    # P(off) = 0.25: 4000 draws put the fraction within 4 binomial standard deviations.
    assert abs(off.mean() - 0.25) <= 4.0 * math.sqrt(0.25 * 0.75 / 4000)


def test_run_parameters_depend_on_the_seed_the_block_size_and_the_index_alone():
    document = {'campaign': {'runs': 100, 'block': 25, 'seed': 5},
                'inertia': {'scale': {'uniform': [0.8, 1.2]}}}
    c = config.parse(document)
    first = runs.columns(c, 2)
    again = runs.columns(config.parse(document), 2)
    assert all(np.array_equal(first[k], again[k]) for k in first)
    assert first['index'].tolist() == list(range(50, 75))
    other = runs.columns(config.parse(dict(document, campaign={'runs': 100, 'block': 25,
                                                               'seed': 6})), 2)
    assert not np.array_equal(first['inertia_scale'], other['inertia_scale'])
    # The seeds the nodes take: integers in [0, 2^63), distinct between runs.
    seeds = np.concatenate([runs.columns(c, b)['noise_seed'] for b in range(4)])
    assert seeds.dtype == np.int64 and seeds.min() >= 0 and len(set(seeds.tolist())) == 100
