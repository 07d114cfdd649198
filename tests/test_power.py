"""The power of the pre-registered tests (clipdecay.analysis.power): against the null, known sample
sizes, the normal limit, hand-computed values and, for Fisher's test, scipy's test table by table."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from clipdecay.analysis.power import (
    fisher_power,
    one_sample_power,
    seeds_needed,
    smallest_detectable,
    welch_power,
)


def test_every_power_is_alpha_at_no_effect() -> None:
    # a test's power at no effect is its level: the noncentral t with noncentrality 0 is the central t
    assert float(welch_power(0.0, 3.0, 5.0, 12, 7, 0.01)) == pytest.approx(0.01, rel=1e-9)
    assert float(one_sample_power(0.0, 2.0, 9, 0.05)) == pytest.approx(0.05, rel=1e-9)
    # Fisher's test is discrete and conditional: at equal rates it rejects at most alpha of the time
    assert 0.0 < fisher_power(0.2, 0.2, 40, 40, 0.05) <= 0.05


def test_seeds_needed_for_a_medium_effect_are_the_textbook_sizes() -> None:
    # Cohen's d = 0.5 at one-sided alpha 0.05 and power 0.8: 27 for the one-sample t-test and 51 per
    # group for two equal-variance groups (the sizes of Cohen 1988's tables and of G*Power); with equal
    # standard deviations and sizes Welch's degrees of freedom are Student's 2n - 2
    assert seeds_needed(lambda n: float(one_sample_power(0.5, 1.0, n, 0.05)), 0.8) == 27
    assert seeds_needed(lambda n: float(welch_power(0.5, 1.0, 1.0, n, n, 0.05)), 0.8) == 51
    assert float(one_sample_power(0.5, 1.0, 26, 0.05)) < 0.8 <= float(one_sample_power(0.5, 1.0, 27, 0.05))


def test_welch_power_tends_to_the_normal_power_at_large_n() -> None:
    # at n = 5000 per arm the t distribution is within O(1/df) ~ 1e-4 of the normal, so the two powers
    # agree to 1e-3: se = sqrt(2 / 5000) = 0.02, noncentrality 2.5, power = Phi(2.5 - z_0.95)
    normal = scipy.stats.norm.cdf(0.05 / 0.02 - scipy.stats.norm.ppf(0.95))
    assert float(welch_power(0.05, 1.0, 1.0, 5000, 5000, 0.05)) == pytest.approx(normal, abs=1e-3)
    assert normal == pytest.approx(0.8037, abs=1e-4)


def test_welch_power_uses_the_welch_satterthwaite_degrees_of_freedom() -> None:
    sd_x, sd_y, n_x, n_y, alpha, difference = 4.0, 1.0, 5, 20, 0.05, 3.0
    vx, vy = sd_x**2 / n_x, sd_y**2 / n_y
    df = (vx + vy) ** 2 / (vx**2 / (n_x - 1) + vy**2 / (n_y - 1))
    by_hand = scipy.stats.nct.sf(scipy.stats.t.ppf(1 - alpha, df), df, difference / math.sqrt(vx + vy))
    assert float(welch_power(difference, sd_x, sd_y, n_x, n_y, alpha)) == pytest.approx(by_hand, rel=1e-12)
    # 3.25**2 / (3.2**2 / 4 + 0.05**2 / 19) = 4.126, far from Student's 23: the pooled test's power differs
    assert df == pytest.approx(4.126, abs=1e-3)
    student = scipy.stats.nct.sf(scipy.stats.t.ppf(1 - alpha, 23), 23, difference / math.sqrt(vx + vy))
    assert abs(student - by_hand) > 0.05


@pytest.mark.parametrize(
    ("rate_x", "rate_y", "n_x", "n_y", "alpha"),
    [(0.1, 0.5, 8, 7, 0.05), (0.0, 0.3, 10, 10, 0.01), (0.2, 0.2, 6, 9, 0.1), (0.05, 0.6, 12, 5, 0.05 / 30)],
)
def test_fisher_power_sums_the_tables_scipy_rejects(
    rate_x: float, rate_y: float, n_x: int, n_y: int, alpha: float
) -> None:
    by_table = sum(
        scipy.stats.binom.pmf(a, n_x, rate_x) * scipy.stats.binom.pmf(b, n_y, rate_y)
        for a in range(n_x + 1)
        for b in range(n_y + 1)
        if scipy.stats.fisher_exact([[a, n_x - a], [b, n_y - b]], alternative="less").pvalue <= alpha
    )
    assert fisher_power(rate_x, rate_y, n_x, n_y, alpha) == pytest.approx(by_table, rel=1e-12)


def test_fisher_power_by_hand() -> None:
    # arm x never fails, arm y fails with rate 0.5, 3 runs each: at alpha 0.06 the test rejects only
    # 0 of 3 against 3 of 3 (p = 1 / C(6, 3) = 0.05), which happens with probability 0.5^3; the next
    # table, 0 of 3 against 2 of 3, has p = C(4, 3) / C(6, 3) = 0.2
    assert fisher_power(0.0, 0.5, 3, 3, 0.06) == pytest.approx(0.125, rel=1e-12)
    assert fisher_power(0.0, 0.5, 3, 3, 0.049) == 0.0


def test_no_spread_is_seen_at_any_effect_on_the_tested_side() -> None:
    assert float(welch_power(0.1, 0.0, 0.0, 3, 3, 0.05)) == 1.0
    assert float(welch_power(0.0, 0.0, 0.0, 3, 3, 0.05)) == 0.0
    assert float(one_sample_power(-0.1, 0.0, 3, 0.05)) == 0.0
    assert fisher_power(0.0, 0.0, 10, 10, 0.05) == 0.0


def test_smallest_detectable_inverts_the_power() -> None:
    def power_at(d: float) -> float:
        return float(welch_power(d, 2.0, 3.0, 40, 40, 0.05 / 30))

    detectable = smallest_detectable(power_at, 0.8, upper=100.0)
    assert power_at(detectable) == pytest.approx(0.8, abs=1e-8)
    assert power_at(0.99 * detectable) < 0.8
    assert math.isnan(smallest_detectable(power_at, 0.8, upper=0.5 * detectable))


def test_seeds_needed_is_the_smallest_size_and_none_beyond_the_cap() -> None:
    def power_at_n(n: int) -> float:
        return float(welch_power(1.0, 2.0, 3.0, n, n, 0.05))

    needed = seeds_needed(power_at_n, 0.8)
    assert power_at_n(needed) >= 0.8 > power_at_n(needed - 1)
    linear = next(n for n in np.arange(2, 1000) if power_at_n(int(n)) >= 0.8)
    assert needed == linear
    assert seeds_needed(power_at_n, 0.8, cap=needed - 1) is None
    # an effect on the other side never reaches the power
    assert seeds_needed(lambda n: float(welch_power(-1.0, 2.0, 3.0, n, n, 0.05)), 0.8) is None
