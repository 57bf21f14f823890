"""Torque profiles: values at chosen times, validation, and use as torque(t) in the core."""

import math

import numpy as np
import pytest

from quad_attitude_sim.physics import integrate
from quad_attitude_sim.sim import profiles
from quad_attitude_sim.sim.params import ParameterError

EPS = np.finfo(float).eps
J = (0.002, 0.002, 0.004)


def make(**description):
    return profiles.from_dict(description)


def rounding(amplitude, argument):
    # sin is accurate to an ulp or so; the argument 2 pi f t + phase is rounded a few
    # times, each by at most eps |argument|, and |d sin / d argument| <= 1.
    return amplitude * (4 * EPS * abs(argument) + 2 * EPS)


def test_zero_and_constant():
    zero = make(profile='zero')
    constant = make(profile='constant', torque=[0.01, -0.02, 0.03])
    for t in (0.0, 0.3, 1e6, -2.0):
        assert zero(t) == (0.0, 0.0, 0.0)
        assert constant(t) == (0.01, -0.02, 0.03)


def test_sinusoid_defaults_are_the_studys_phase_shifted_excitation():
    s = make(profile='sinusoid')
    assert s.values == {'amplitude': (0.05, 0.05, 0.05), 'frequency': (1.0, 1.0, 1.0),
                        'phase': (0.0, 2 * math.pi / 3, 4 * math.pi / 3)}
    # A quarter period in, sin(pi/2 + phase) = cos(phase): 1, -1/2, -1/2.
    for t, expected in ((0.0, (0.0, math.sqrt(3) / 2, -math.sqrt(3) / 2)),
                        (0.25, (1.0, -0.5, -0.5)),
                        (0.5, (0.0, -math.sqrt(3) / 2, math.sqrt(3) / 2)),
                        (3.75, (-1.0, 0.5, 0.5))):
        for got, want, phase in zip(s(t), expected, s.values['phase']):
            argument = 2 * math.pi * t + phase
            assert abs(got - 0.05 * want) <= rounding(0.05, argument) + 0.05 * EPS


def test_sinusoid_per_axis_amplitude_frequency_and_phase():
    s = make(profile='sinusoid', amplitude=[0.1, 0.0, 0.02], frequency=[2.0, 5.0, 0.5],
             phase=[math.pi / 2, 0.0, -math.pi / 2])
    t = 0.3
    for i, (a, f, p) in enumerate(zip((0.1, 0.0, 0.02), (2.0, 5.0, 0.5),
                                      (math.pi / 2, 0.0, -math.pi / 2))):
        assert s(t)[i] == a * math.sin(2 * math.pi * f * t + p)
    assert s(t)[1] == 0.0


def test_step_switches_on_at_its_time():
    s = make(profile='step', torque=[0.0, 0.0, -0.05], time=1.5)
    assert s(1.5 - 1e-9) == (0.0, 0.0, 0.0)
    assert s(np.nextafter(1.5, 0.0)) == (0.0, 0.0, 0.0)
    assert s(1.5) == (0.0, 0.0, -0.05)
    assert s(100.0) == (0.0, 0.0, -0.05)


def test_gust_defaults_and_half_open_window():
    g = make(profile='gust')
    assert g.values == {'torque': (0.0, 0.1, 0.0), 'start': 0.5, 'end': 0.6}
    on, off = (0.0, 0.1, 0.0), (0.0, 0.0, 0.0)
    assert g(np.nextafter(0.5, 0.0)) == off
    assert g(0.5) == on
    assert g(0.55) == on
    assert g(np.nextafter(0.6, 0.0)) == on
    assert g(0.6) == off
    assert g(2.0) == off


def test_gust_gives_rk4_exactly_its_impulse_on_a_grid_through_its_edges():
    # From rest with torque on y alone nothing couples (omega_x = omega_z = 0 keep the
    # cross terms zero), so omega_y(end) is RK4's quadrature of tau_y / J_y: a sum of
    # 200 steps, exact up to rounding of each addition. The half-open window gives the
    # impulse tau (end - start) / J_y = 5 rad/s; a closed one would give 5 (1 + h / 0.3).
    g = make(profile='gust')
    n, h = 200, 0.01
    _, omega = integrate.simulate((0.0, 0.0, 0.0), J, g, h, n)
    assert abs(omega[-1][1] - 5.0) <= n * 4 * EPS * 5.0
    assert omega[-1][0] == 0.0 and omega[-1][2] == 0.0


def test_sample_equals_calls_and_profiles_round_trip():
    s = make(profile='sinusoid', amplitude=[0.01, 0.02, 0.03])
    times = np.linspace(0.0, 2.0, 41)
    assert np.array_equal(s.sample(times), np.array([s(t) for t in times]))
    assert s.sample(times).shape == (41, 3)
    for p in (s, make(profile='gust', start=1.0, end=1.2), make(profile='zero')):
        assert profiles.from_dict(p.as_dict()) == p


def test_yaml_block_describes_the_same_profile():
    block = """
    profile: gust
    torque: [0.0, 0.0, 0.05]   # N m
    start: 1.0
    end: 1.25
    """
    assert profiles.from_yaml(block) == make(profile='gust', torque=[0.0, 0.0, 0.05],
                                             start=1.0, end=1.25)


def test_constant_profile_in_simulate_equals_the_zero_order_hold_bit_for_bit():
    tau = (0.1, -0.1, 0.05)
    _, held = integrate.simulate((1.0, -2.0, 0.5), J, tau, 0.01, 100)
    _, timed = integrate.simulate((1.0, -2.0, 0.5), J, make(profile='constant', torque=tau),
                                  0.01, 100)
    assert np.array_equal(held, timed)


def test_profile_drives_a_batch_as_it_drives_single_bodies():
    s = make(profile='sinusoid')
    omega0 = np.array([[0.0, 0.0, 0.5], [1.0, -2.0, 0.5], [3.0, 0.0, -1.0]])
    _, batch = integrate.simulate(omega0, J, s, 0.01, 150)
    for i, w0 in enumerate(omega0):
        _, single = integrate.simulate(w0, J, s, 0.01, 150)
        assert np.array_equal(batch[:, i], single)


@pytest.mark.parametrize('description, name, words', [
    ({'profile': 'ramp'}, 'profile', ['unknown profile', 'sinusoid', 'gust']),
    ({}, 'profile', ['unknown profile']),
    ({'profile': 'constant', 'amplitude': [1.0, 1.0, 1.0]}, 'amplitude',
     ["not a value of profile 'constant'", 'torque']),
    ({'profile': 'constant', 'torque': [0.1, 0.2]}, 'torque', ['exactly 3 elements']),
    ({'profile': 'constant', 'torque': 0.1}, 'torque', ['list of 3 numbers', 'N m']),
    ({'profile': 'constant', 'torque': [0.1, 'a', 0.0]}, 'torque', ['list of 3 numbers']),
    ({'profile': 'constant', 'torque': [0.1, math.nan, 0.0]}, 'torque', ['finite']),
    ({'profile': 'sinusoid', 'amplitude': [-0.1, 0.1, 0.1]}, 'amplitude', ['>= 0', 'N m']),
    ({'profile': 'sinusoid', 'frequency': [1.0, math.inf, 1.0]}, 'frequency', ['Hz']),
    ({'profile': 'step', 'time': 'soon'}, 'time', ['must be a number', '(s)']),
    ({'profile': 'step', 'time': True}, 'time', ['must be a number']),
    ({'profile': 'gust', 'start': 0.6, 'end': 0.5}, 'end', ['> start']),
    ({'profile': 'gust', 'start': 0.5, 'end': 0.5}, 'end', ['> start']),
])
def test_bad_description_names_key_value_and_rule(description, name, words):
    with pytest.raises(ParameterError) as raised:
        profiles.from_dict(description, prefix='torque_cmd.')
    error = raised.value
    assert error.name == 'torque_cmd.' + name
    message = str(error)
    assert f"'torque_cmd.{name}'" in message
    assert all(w in message for w in words), message


def test_bad_yaml_is_a_parameter_error():
    with pytest.raises(ParameterError, match='not valid YAML'):
        profiles.from_yaml('profile: [gust')
    with pytest.raises(ParameterError, match='mapping'):
        profiles.from_yaml('- gust')


def test_describe_states_values_and_units():
    assert make(profile='sinusoid').describe() == (
        'sinusoid A = 0.05 N m, f = 1 Hz, phases 0, 2pi/3, 4pi/3')
    assert make(profile='gust').describe() == 'gust [0, 0.1, 0] N m on 0.5 <= t < 0.6 s'
    assert make(profile='step', torque=[0.1, 0, 0], time=2).describe() == (
        'step to [0.1, 0, 0] N m at t = 2 s')


# Attitude setpoint profiles ----------------------------------------------------------

def test_attitude_steps_hold_each_attitude_from_its_time_on_and_are_level_before():
    from quad_attitude_sim.physics import quaternion
    r30 = math.radians(30.0)
    p = make(profile='attitude_steps', times=[0.5, 2.0], roll=[r30, 0.0], pitch=[0.0, -r30],
             yaw=[0.0, 1.0])
    assert p.width == 4 and p.kind in profiles.ATTITUDE_KINDS
    assert p(0.0) == p(0.4999) == (0.0, 0.0, 0.0, 1.0)
    assert p(0.5) == p(1.99) == (math.sin(r30 / 2), 0.0, 0.0, math.cos(r30 / 2))
    assert p(2.0) == p(1e6) == quaternion.from_euler(0.0, -r30, 1.0)
    # The Euler angles come back out of the quaternions.
    assert quaternion.to_euler(p(3.0)) == pytest.approx((0.0, -r30, 1.0), abs=4 * EPS)
    assert p.sample([0.0, 1.0, 3.0]).shape == (3, 4)
    assert p.step_times() == (0.5, 2.0)
    assert p.describe() == ('attitude steps (roll, pitch, yaw in degrees) at 0.5 s to '
                            '(30, 0, 0), at 2 s to (0, -30, 57.3)')
    assert profiles.from_dict(p.as_dict()) == p


@pytest.mark.parametrize('description, name, words', [
    ({'profile': 'attitude_steps', 'times': [0.0, 1.0], 'roll': [0.1]}, 'roll',
     ['one value per entry of times (2)']),
    ({'profile': 'attitude_steps', 'times': [1.0, 1.0], 'roll': [0.0, 0.0],
      'pitch': [0.0, 0.0], 'yaw': [0.0, 0.0]}, 'times', ['strictly increase']),
    ({'profile': 'attitude_steps', 'times': []}, 'times', ['one or more numbers', '(s)']),
    ({'profile': 'attitude_steps', 'yaw': [math.inf]}, 'yaw', ['finite', 'rad']),
    ({'profile': 'attitude_steps', 'pitch': 0.1}, 'pitch', ['list of one or more']),
])
def test_bad_attitude_steps_name_key_value_and_rule(description, name, words):
    with pytest.raises(ParameterError) as raised:
        profiles.from_dict(description, prefix='attitude_setpoint.')
    assert raised.value.name == 'attitude_setpoint.' + name
    assert all(w in str(raised.value) for w in words), str(raised.value)


def test_a_topic_takes_only_its_own_kinds():
    with pytest.raises(ParameterError, match='unknown profile; known: zero'):
        profiles.from_dict({'profile': 'attitude_steps'}, kinds=profiles.TORQUE_KINDS)
    with pytest.raises(ParameterError, match='known: attitude_steps'):
        profiles.from_dict({'profile': 'gust'}, kinds=profiles.ATTITUDE_KINDS)


def turbulence(**values):
    return make(profile='turbulence', **values)


def autocorrelation(x, lag):
    d = x - x.mean()
    return float(np.dot(d[:-lag], d[lag:]) / np.dot(d, d))


@pytest.mark.parametrize('sample_time', [0.005, 0.025])
def test_turbulence_has_its_stationary_sigma_and_correlation_at_any_sample_time(sample_time):
    # The exact discretisation gives every sample the law N(0, sigma^2) and correlation
    # exp(-lag / tau_c) at every lag, whatever sample_time is. Over a record of length L the
    # sample standard deviation of an OU process spreads by sqrt(tau_c / (2 L)) (relative,
    # one sigma) and the lag-k autocorrelation by Bartlett's formula for an AR(1) process,
    # at most 0.0055 here (tau_c = 0.2 s, k = 40 samples of 0.005 s). L = 4000 s = 20,000
    # tau_c makes 5 % at least 10 and 0.05 at least 9 standard deviations: a correct
    # process fails with probability below 1e-15.
    sigma, tau_c = (0.01, 0.02, 0.005), (0.05, 0.1, 0.2)
    p = turbulence(sigma=list(sigma), correlation_time=list(tau_c), sample_time=sample_time,
                   seed=12)
    n = round(4000.0 / sample_time)
    x = p.sample(np.arange(n) * sample_time)
    for axis in range(3):
        assert x[:, axis].std() == pytest.approx(sigma[axis], rel=0.05)
        lag = round(tau_c[axis] / sample_time)
        assert abs(autocorrelation(x[:, axis], lag) - math.exp(-1.0)) <= 0.05


def test_turbulence_is_a_function_of_time_reproducible_by_seed():
    times = np.linspace(0.0, 200.0, 4001)
    a = turbulence(seed=1).sample(times)
    assert np.array_equal(turbulence(seed=1).sample(times), a)
    assert np.all(turbulence(seed=2).sample(times) != a)
    # Asked backwards, or twice, or at the stage times in between: the same path.
    p = turbulence(seed=1)
    assert np.array_equal(p.sample(times[::-1])[::-1], a)
    assert np.array_equal(p.sample(times), a)
    # Held over each sample_time: k * 0.01 s computed with rounding still lands on sample k.
    assert p(0.01 * 3) == p(0.035) == p(0.0399999) != p(0.04)
    assert p(-1.0) == p(0.0)


def test_turbulence_drives_a_batch_as_it_drives_single_bodies():
    p = turbulence(sigma=[0.02, 0.02, 0.02], seed=4)
    omega0 = np.array([[0.0, 0.0, 0.5], [1.0, -2.0, 0.5]])
    _, batch = integrate.simulate(omega0, J, p, 0.01, 300)
    for i, w0 in enumerate(omega0):
        _, single = integrate.simulate(w0, J, p, 0.01, 300)
        assert np.array_equal(batch[:, i], single)


@pytest.mark.parametrize('values, name, words', [
    ({'sigma': [-0.1, 0.0, 0.0]}, 'sigma', ['>= 0', 'N m']),
    ({'correlation_time': [0.0, 1.0, 1.0]}, 'correlation_time', ['> 0', '(s)']),
    ({'sample_time': 0.0}, 'sample_time', ['> 0']),
    ({'sample_time': math.inf}, 'sample_time', ['finite']),
    ({'seed': -1}, 'seed', ['integer >= 0']),
    ({'seed': 1.5}, 'seed', ['integer >= 0']),
    ({'seed': True}, 'seed', ['integer >= 0']),
])
def test_bad_turbulence_values_name_key_value_and_rule(values, name, words):
    with pytest.raises(ParameterError) as raised:
        profiles.from_dict({'profile': 'turbulence', **values}, prefix='disturbance.')
    assert raised.value.name == 'disturbance.' + name
    assert all(w in str(raised.value) for w in words), str(raised.value)


def test_turbulence_round_trips_and_describes_itself():
    p = turbulence(sigma=[0.01, 0.02, 0.03], seed=5)
    assert profiles.from_dict(p.as_dict()) == p
    assert p.describe() == ('turbulence sigma = [0.01, 0.02, 0.03] N m, correlation time '
                            '0.2 s, sampled every 0.01 s, seed 5')


def test_turbulence_bank_is_n_profiles_bit_for_bit():
    # Path i of the bank, advanced once per sample, is the profile with seed i at
    # k * sample_time; a path restarted midway starts its own profile again.
    values = {'sigma': [0.01, 0.02, 0.005], 'correlation_time': [0.2, 0.1, 0.5]}
    h, seeds = 0.0125, [3, 99, 2**63 - 1, 0]
    bank = profiles.TurbulenceBank(4, values['sigma'], values['correlation_time'], h, block=8)
    bank.reset(np.arange(4), seeds)

    def profile(seed):
        return profiles.from_dict({'profile': 'turbulence', 'sample_time': h, 'seed': seed,
                                   **values})

    paths, started = [profile(s) for s in seeds], [0] * 4
    for k in range(120):
        if k == 50:
            bank.reset([2], [5])
            paths[2], started[2] = profile(5), 50
        for i in range(4):
            assert tuple(bank.torque[:, i]) == paths[i]((k - started[i]) * h), (k, i)
        bank.advance(np.arange(4))
