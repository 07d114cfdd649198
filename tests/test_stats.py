"""clipdecay.analysis.stats: bootstrap intervals, normalization, IQM and probability of improvement on tiny inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clipdecay.analysis import stats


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


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_aggregates_equal_rliables(seed: int) -> None:
    from rliable import metrics as rly_metrics

    rng = np.random.default_rng(seed)
    x = rng.integers(0, 4, size=(5, 3)).astype(float)  # small integers: many ties
    y = rng.integers(0, 4, size=(4, 3)).astype(float)
    assert stats.probability_of_improvement(x, y) == pytest.approx(rly_metrics.probability_of_improvement(x, y))
    assert stats.probability_of_improvement(x, x) == pytest.approx(0.5)
    assert stats.interquartile_mean(x) == pytest.approx(rly_metrics.aggregate_iqm(x))
