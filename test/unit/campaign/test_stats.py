"""The campaign's statistics against closed forms, exact binomial sums and known models."""

import math

import numpy as np
import pytest
from quad_attitude_sim.campaign import stats


def binomial_at_least(k, n, p):
    return math.fsum(math.comb(n, j) * p ** j * (1.0 - p) ** (n - j) for j in range(k, n + 1))


def test_no_failure_in_a_million_runs_bounds_the_failure_rate_below_3_7e_6():
    lower, upper = stats.clopper_pearson(10 ** 6, 10 ** 6)
    assert upper == 1.0
    # The closed form: 1 - lower = 1 - (alpha / 2)^(1 / n).
    assert 1.0 - lower == pytest.approx(1.0 - 0.025 ** 1e-6, rel=1e-9)
    assert 1.0 - lower <= 3.7e-6
    assert stats.clopper_pearson(0, 10 ** 6)[1] == pytest.approx(3.6888726e-6, rel=1e-7)


@pytest.mark.parametrize('k, n', [(1, 7), (3, 10), (50, 100), (99, 100), (17, 250)])
def test_the_bounds_are_where_the_exact_binomial_tails_are_alpha_over_2(k, n):
    lower, upper = stats.clopper_pearson(k, n)
    assert binomial_at_least(k, n, lower) == pytest.approx(0.025, abs=1e-12)
    assert 1.0 - binomial_at_least(k + 1, n, upper) == pytest.approx(0.025, abs=1e-12)
    assert lower < k / n < upper


def test_the_incomplete_beta_is_the_binomial_tail_and_its_closed_forms():
    # I_p(k, n - k + 1) = P(X >= k) for X ~ Binomial(n, p); I_x(1, b) = 1 - (1 - x)^b.
    for k, n, p in ((2, 9, 0.3), (40, 60, 0.7), (1, 1000, 1e-4)):
        assert stats.incomplete_beta(p, k, n - k + 1) == pytest.approx(
            binomial_at_least(k, n, p), rel=1e-11)
    assert stats.incomplete_beta(0.2, 1.0, 5.0) == pytest.approx(1.0 - 0.8 ** 5, rel=1e-13)
    # Large arguments (a campaign of a million runs with failures) still converge.
    lower, upper = stats.clopper_pearson(5, 10 ** 6)
    assert lower < 5e-6 < upper < 1.2e-5


def test_deciles_give_the_failure_rate_of_each_tenth_of_a_parameter():
    x = np.arange(1000.0)
    failed = x >= 900.0                        # only the top decile fails
    edges, rates, counts = stats.deciles(x, failed)
    assert len(rates) == 10 and counts.sum() == 1000
    assert rates[:9].max() == 0.0 and rates[9] == 1.0
    # An atom (a lag off in 40 % of runs) merges its deciles into one bin.
    lag = np.where(x < 400.0, 0.0, x)
    edges, rates, counts = stats.deciles(lag, failed)
    assert counts[0] == 400 and len(rates) == 7


def test_logistic_regression_recovers_known_standardised_coefficients():
    # failure ~ Bernoulli(sigmoid(-2 + 1.5 z1 + 0 z2)), z standardised: with 40000 runs
    # the coefficients' standard errors are about 0.03; 5 of them is the tolerance.
    rng = np.random.default_rng(4)
    n = 40_000
    raw = np.column_stack([3.0 + 2.0 * rng.standard_normal(n), rng.uniform(-1.0, 5.0, n)])
    means, scales = raw.mean(axis=0), raw.std(axis=0)
    z = (raw - means) / scales
    failed = rng.random(n) < 1.0 / (1.0 + np.exp(-(-2.0 + 1.5 * z[:, 0])))

    def batches():
        for start in range(0, n, 7000):
            yield raw[start:start + 7000], failed[start:start + 7000]
    coefficients = stats.logistic(batches, ['a', 'b'], means, scales)
    assert coefficients['a'] == pytest.approx(1.5, abs=0.15)
    assert coefficients['b'] == pytest.approx(0.0, abs=0.15)
    nothing = stats.logistic(lambda: [(raw, np.zeros(n, bool))], ['a', 'b'], means, scales)
    assert all(math.isnan(v) for v in nothing.values())
