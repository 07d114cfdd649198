"""clipdecay.analysis.stats: bootstrap intervals, normalization, IQM and probability of improvement on tiny inputs;
the one-sided tests on hand-computed values and against scipy, Wilson's interval and Holm's correction."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from clipdecay.analysis import stats
from clipdecay.analysis.stats import fisher_test, holm_adjust, one_sample_test, welch_test, wilson_interval

Z = scipy.stats.norm.ppf(0.975)


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        ([3.0], (math.nan, math.nan)),  # one seed: no interval
        ([500.0, 500.0, 500.0], (500.0, 500.0)),  # all equal: a point
        ([1.0, 2.0], (1.0, 2.0)),  # resampled means 1, 1.5, 2 with mass 1/4, 1/2, 1/4
    ],
)
def test_bootstrap_mean_ci_on_tiny_inputs(values, expected) -> None:
    np.testing.assert_allclose(stats.bootstrap_mean_ci(values), expected, equal_nan=True)


def test_bootstrap_mean_ci_is_seeded_and_brackets_the_mean() -> None:
    values = [1.0, 2.0, 3.0, 4.0, 10.0]
    low, high = stats.bootstrap_mean_ci(values, seed=3)
    assert (low, high) == stats.bootstrap_mean_ci(values, seed=3)
    assert min(values) <= low < np.mean(values) < high <= max(values)
    assert stats.bootstrap_mean_ci(values, seed=4) != (low, high)


def test_bootstrap_difference_ci_on_tiny_inputs() -> None:
    assert stats.bootstrap_difference_ci([11.0, 11.0], [1.0, 1.0]) == (10.0, 10.0)
    low, high = stats.bootstrap_difference_ci([1.0, 2.0], [0.0, 1.0])  # differences -1..2
    assert -1.0 <= low < 1.0 < high <= 2.0
    assert all(math.isnan(v) for v in stats.bootstrap_difference_ci([1.0], [0.0, 1.0]))


def test_minmax_normalize_spans_each_task_and_ties_to_one_half() -> None:
    scores = {"constant": np.array([[0.0, 500.0], [10.0, 500.0]]), "linear": np.array([[20.0, 500.0], [5.0, 500.0]])}
    normalized, bounds = stats.minmax_normalize(scores, ["A", "B"])
    np.testing.assert_allclose(normalized["constant"], [[0.0, 0.5], [0.5, 0.5]])
    np.testing.assert_allclose(normalized["linear"], [[1.0, 0.5], [0.25, 0.5]])
    assert bounds.to_dict("list") == {"env_id": ["A", "B"], "low": [0.0, 500.0], "high": [20.0, 500.0]}


def test_interquartile_mean_of_one_to_eight_is_the_mean_of_three_to_six() -> None:
    assert stats.interquartile_mean(np.arange(1.0, 9.0)) == 4.5  # a quarter (2 values) cut off each end
    assert stats.interquartile_mean(np.array([[1.0, 100.0], [2.0, 3.0]])) == 2.5  # all runs and tasks pooled
    assert stats.interquartile_mean(np.array([5.0, 1.0, 9.0])) == 5.0  # 0.75 values per end: none cut


def test_probability_of_improvement_counts_a_tie_one_half() -> None:
    # X = {1, 2}, Y = {1, 0}: of the 4 pairs, (1, 1) ties and the other 3 are won by X
    assert stats.probability_of_improvement(np.array([[1.0], [2.0]]), np.array([[1.0], [0.0]])) == 3.5 / 4
    # averaged over tasks: X wins every pair on the first task and none on the second
    x, y = np.array([[5.0, 0.0], [6.0, 1.0]]), np.array([[1.0, 7.0], [2.0, 8.0]])
    assert stats.probability_of_improvement(x, y) == 0.5
    assert stats.probability_of_improvement(y, x) == 0.5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_probability_of_improvement_is_mann_whitney_u_over_nm_and_iqm_is_scipys_trim_mean(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x = rng.integers(0, 4, size=(5, 3)).astype(float)  # small integers: many ties
    y = rng.integers(0, 4, size=(4, 3)).astype(float)
    per_task = [scipy.stats.mannwhitneyu(x[:, task], y[:, task]).statistic / (5 * 4) for task in range(3)]
    assert stats.probability_of_improvement(x, y) == pytest.approx(np.mean(per_task))
    assert stats.probability_of_improvement(x, x) == pytest.approx(0.5)
    assert stats.interquartile_mean(x) == pytest.approx(scipy.stats.trim_mean(x.ravel(), 0.25))


def test_stratified_resamples_draw_runs_within_each_task() -> None:
    scores = np.array([[0.0, 10.0], [1.0, 11.0], [2.0, 12.0]])
    (draws,) = stats.stratified_resamples([scores], np.random.RandomState(0), reps=50)
    assert draws.shape == (50, 3, 2)
    assert set(draws[:, :, 0].ravel()) == {0.0, 1.0, 2.0} and set(draws[:, :, 1].ravel()) == {10.0, 11.0, 12.0}
    assert any(len(set(draw[:, 0])) < 3 for draw in draws)  # with replacement
    assert any((draw[:, 1] - draw[:, 0] != 10.0).any() for draw in draws)  # each task's runs drawn apart


def test_stratified_resamples_follow_one_draw_per_sample_per_resample() -> None:
    """The stream of rliable's bootstrap: per resample, ``choice(runs, (runs, tasks))`` for each sample in turn."""
    x, y = np.arange(12.0).reshape(4, 3), np.arange(100.0, 106.0).reshape(2, 3)
    rng = np.random.RandomState(3)
    expected_x, expected_y = [], []
    for _ in range(20):
        expected_x.append(x[rng.choice(4, (4, 3), replace=True), np.arange(3)])
        expected_y.append(y[rng.choice(2, (2, 3), replace=True), np.arange(3)])
    got_x, got_y = stats.stratified_resamples([x, y], np.random.RandomState(3), reps=20)
    np.testing.assert_array_equal(got_x, np.stack(expected_x))
    np.testing.assert_array_equal(got_y, np.stack(expected_y))


def _mean_per_resample(stacked: np.ndarray) -> np.ndarray:
    return stacked.mean(axis=(-2, -1))


def test_stratified_bootstrap_ci_on_tiny_inputs() -> None:
    rng = np.random.RandomState(0)
    # two runs 0 and 1: resampled means 0, 0.5, 1 with mass 1/4, 1/2, 1/4, so the 95% interval is [0, 1]
    assert stats.stratified_bootstrap_ci([np.array([[0.0], [1.0]])], _mean_per_resample, rng) == (0.0, 1.0)
    # X always beats Y, whichever runs are drawn: a point interval at 1
    x, y = np.array([[5.0], [6.0]]), np.array([[1.0], [2.0], [3.0]])
    assert stats.stratified_bootstrap_ci([x, y], stats.probability_of_improvement, rng, reps=200) == (1.0, 1.0)


def test_interval_estimates_are_seeded_and_give_the_point_estimate() -> None:
    sets = {"a": (np.arange(8.0).reshape(4, 2),), "b": (np.array([[0.0, 3.0], [1.0, 9.0], [4.0, 4.0]]),)}
    first = stats.interval_estimates(sets, stats.interquartile_mean, reps=300, seed=5)
    assert first == stats.interval_estimates(sets, stats.interquartile_mean, reps=300, seed=5)
    assert first != stats.interval_estimates(sets, stats.interquartile_mean, reps=300, seed=6)
    assert list(first) == ["a", "b"] and first["a"][0] == 3.5  # IQM of 0..7: the mean of 2..5
    for estimate, low, high in first.values():
        assert low <= estimate <= high


# --- One-sided tests ------------------------------------------------------------------------------


def test_wilson_interval_by_hand() -> None:
    # k = 0, n = 10: centre = half-width = (z^2 / 2) / (n + z^2) = 0.138767, so [0, 0.277533]
    assert wilson_interval(0, 10) == pytest.approx((0.0, (Z**2) / (10 + Z**2)), abs=1e-12)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.277533), abs=1e-6)
    # k = 5, n = 10: 0.5 -+ z / (n + z^2) * sqrt(n / 4 + z^2 / 4) = 0.5 -+ 0.263406
    half = Z / (10 + Z**2) * math.sqrt(10 / 4 + Z**2 / 4)
    assert wilson_interval(5, 10) == pytest.approx((0.5 - half, 0.5 + half), abs=1e-12)
    assert wilson_interval(5, 10) == pytest.approx((0.236594, 0.763406), abs=1e-6)
    with pytest.raises(ValueError, match="k = 3, n = 0; expected 0 <= k <= n and n >= 1"):
        wilson_interval(3, 0)


def test_holm_by_hand() -> None:
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1: 0.02, 0.03, 0.06, 0.04 -> running maximum 0.06
    assert holm_adjust([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02], abs=1e-15)
    assert holm_adjust([0.5, 0.6]).tolist() == [1.0, 1.0]  # capped at 1
    adjusted = holm_adjust(np.random.default_rng(3).uniform(size=30))
    raw = np.random.default_rng(3).uniform(size=30)
    order = np.argsort(raw)
    assert np.all(np.diff(adjusted[order]) >= 0) and np.all(adjusted >= raw) and np.all(adjusted <= 1)
    with pytest.raises(ValueError, match="expected a list of numbers in"):
        holm_adjust([0.1, float("nan")])


def test_welch_test_by_hand_and_against_scipy() -> None:
    x, y = [1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 1.0, 1.0]
    # means 2.5 and 0.5, variances 5/3 and 1/3: se = sqrt(5/12 + 1/12) = sqrt(1/2), Welch-Satterthwaite
    # df = 0.5^2 / ((5/12)^2 / 3 + (1/12)^2 / 3) = 4.1538
    se, df = math.sqrt(0.5), 0.25 / ((5 / 12) ** 2 / 3 + (1 / 12) ** 2 / 3)
    result = welch_test(x, y, "greater")
    assert result.estimate == pytest.approx(2.0)
    assert result.p == pytest.approx(scipy.stats.t.sf(2.0 / se, df), rel=1e-10)
    assert (result.ci_low, result.ci_high) == pytest.approx(
        (2.0 - scipy.stats.t.ppf(0.975, df) * se, 2.0 + scipy.stats.t.ppf(0.975, df) * se), rel=1e-10
    )
    assert welch_test(x, y, "less").p == pytest.approx(1 - result.p, rel=1e-10)
    assert welch_test(x, y, "greater").p == scipy.stats.ttest_ind(x, y, equal_var=False, alternative="greater").pvalue
    with pytest.raises(ValueError, match="direction is 'above'; expected one of greater, less"):
        welch_test(x, y, "above")


def test_one_sample_test_by_hand() -> None:
    x = [490.0, 496.0, 500.0, 498.0]  # mean 496, sd sqrt(56/3)
    se = math.sqrt(56 / 3) / 2
    result = one_sample_test(x, 500.0, "less")
    assert result.estimate == pytest.approx(-4.0)
    assert result.p == pytest.approx(scipy.stats.t.cdf(-4.0 / se, 3), rel=1e-10)
    half = scipy.stats.t.ppf(0.975, 3) * se
    assert (result.ci_low, result.ci_high) == pytest.approx((-4.0 - half, -4.0 + half), rel=1e-10)


def test_a_sample_with_no_spread_follows_the_prereg_rule() -> None:
    assert one_sample_test([500.0] * 5, 500.0, "less").p == 1.0  # the mean equals the value
    assert one_sample_test([499.0] * 5, 500.0, "less").p == 0.0  # strictly on the tested side
    assert one_sample_test([501.0] * 5, 500.0, "less").p == 1.0  # on the other side
    flat = one_sample_test([500.0] * 5, 500.0, "less")
    assert (flat.estimate, flat.ci_low, flat.ci_high) == (0.0, 0.0, 0.0)
    assert welch_test([2.0, 2.0], [1.0, 1.0], "greater").p == 0.0
    assert welch_test([1.0, 1.0], [1.0, 1.0], "greater").p == 1.0


def test_fisher_test_by_hand() -> None:
    # 0 of 10 failed against 5 of 10: P(no failure among the first arm's 10 of 20 runs with 5 failures)
    # = C(15, 10) / C(20, 10) = 3003 / 184756
    result = fisher_test(0, 10, 5, 10, "less")
    assert result.p == pytest.approx(3003 / 184756, rel=1e-10)
    assert result.estimate == pytest.approx(-0.5)
    # Newcombe's hybrid interval from the Wilson intervals [0, 0.277533] and [0.236594, 0.763406]
    (lx, ux), (ly, uy) = wilson_interval(0, 10), wilson_interval(5, 10)
    assert result.ci_low == pytest.approx(-0.5 - math.hypot(0.0 - lx, uy - 0.5), rel=1e-12)
    assert result.ci_high == pytest.approx(-0.5 + math.hypot(ux - 0.0, 0.5 - ly), rel=1e-12)
    assert (result.ci_low, result.ci_high) == pytest.approx((-0.763406, -0.117367), abs=1e-6)
    assert fisher_test(0, 10, 5, 10, "greater").p == pytest.approx(1.0)
