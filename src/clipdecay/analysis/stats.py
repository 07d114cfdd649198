"""Statistical primitives over arrays of scores (``docs/analysis.md``, "Statistics").

* Over the seeds of one cell: a 95% percentile bootstrap interval of the mean
  (``scipy.stats.bootstrap``, 10,000 resamples, seeded), and of a difference of two means.
* Over runs x tasks score arrays: min-max normalization per task, the interquartile mean, the
  probability of improvement, and rliable's stratified bootstrap interval (2,000 resamples, seeded).
* Over a learning curve's seeds: a bootstrap band of the mean at every grid point.

The report-shaped tables built from these are in ``comparisons``. Every bootstrap is seeded
(``seed``), so a report is the same each time it is built from the same runs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
import scipy.stats
from rliable import library as rly

CONFIDENCE = 0.95
BOOTSTRAP_REPS = 10_000
AGGREGATE_REPS = 2_000
DEFAULT_SEED = 0
TIED_TASK_SCORE = 0.5  # the normalized score of every run of a task where all runs scored the same


def bootstrap_mean_ci(
    values: Sequence[float],
    confidence: float = CONFIDENCE,
    reps: int = BOOTSTRAP_REPS,
    seed: int = DEFAULT_SEED,
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of the mean; (nan, nan) for fewer than 2 values.

    :param values: one value per seed.
    :param confidence: coverage of the interval (0.95).
    :param reps: bootstrap resamples.
    :param seed: seed of the resampling generator.
    """
    sample = np.asarray(values, dtype=float)
    if sample.size < 2:
        return (float("nan"), float("nan"))
    result = scipy.stats.bootstrap(
        (sample,),
        np.mean,
        confidence_level=confidence,
        n_resamples=reps,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return (float(result.confidence_interval.low), float(result.confidence_interval.high))


def bootstrap_difference_ci(
    sample: Sequence[float],
    reference: Sequence[float],
    confidence: float = CONFIDENCE,
    reps: int = BOOTSTRAP_REPS,
    seed: int = DEFAULT_SEED,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``mean(sample) - mean(reference)``, the two resampled
    independently; (nan, nan) when either has fewer than 2 values.

    :param sample: one value per seed of the compared group.
    :param reference: one value per seed of the reference group.
    :param confidence: coverage of the interval.
    :param reps: bootstrap resamples.
    :param seed: seed of the resampling generator.
    """
    a, b = np.asarray(sample, dtype=float), np.asarray(reference, dtype=float)
    if a.size < 2 or b.size < 2:
        return (float("nan"), float("nan"))
    result = scipy.stats.bootstrap(
        (a, b),
        _difference_of_means,
        confidence_level=confidence,
        n_resamples=reps,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return (float(result.confidence_interval.low), float(result.confidence_interval.high))


def _difference_of_means(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(a, axis=axis) - np.mean(b, axis=axis)


def intervals_overlap(first: tuple[float, float], second: tuple[float, float]) -> bool:
    """Whether two closed intervals share a point.

    :param first: (low, high).
    :param second: (low, high).
    """
    return first[0] <= second[1] and second[0] <= first[1]


def minmax_normalize(scores: dict[str, np.ndarray], tasks: Sequence[str]) -> tuple[dict[str, np.ndarray], pd.DataFrame]:
    """Min-max normalize each task's column by the lowest and highest score of any run of any
    schedule on it, so every task spans [0, 1]. A task where every run scored the same is set to
    ``TIED_TASK_SCORE`` for all runs (it carries no ranking information).

    :param scores: arrays (runs, tasks) by schedule, as from ``score_matrices``.
    :param tasks: the task of each column.
    :returns: normalized arrays, and the bounds used (``env_id, low, high``).
    """
    stacked = np.concatenate(list(scores.values()), axis=0)
    low, high = stacked.min(axis=0), stacked.max(axis=0)
    span = high - low
    normalized = {
        schedule: np.where(span > 0, (values - low) / np.where(span > 0, span, 1.0), TIED_TASK_SCORE)
        for schedule, values in scores.items()
    }
    bounds = pd.DataFrame({"env_id": list(tasks), "low": low, "high": high})
    return normalized, bounds


def seeded_interval_estimates(score_dict: dict, func, reps: int, confidence: float, seed: int) -> tuple[dict, dict]:
    """rliable's ``get_interval_estimates`` with numpy's global generator seeded (rliable draws its
    resampling indices from it) and restored afterwards."""
    state = np.random.get_state()
    try:
        np.random.seed(seed)
        return rly.get_interval_estimates(score_dict, func, reps=reps, confidence_interval_size=confidence)
    finally:
        np.random.set_state(state)


def probability_of_improvement(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """P(X > Y) averaged over tasks: rliable's ``metrics.probability_of_improvement`` (the
    Mann-Whitney U statistic over ``nx * ny``, ties counted one half) in one numpy expression.

    rliable's version calls scipy's ``mannwhitneyu`` once per task; under a 2,000-resample bootstrap
    that costs minutes for the paper's six tasks, this costs a second. The two agree exactly
    (``tests/test_analysis.py``).

    :param scores_x: shape (runs of X, tasks).
    :param scores_y: shape (runs of Y, tasks), the same tasks.
    """
    differences = scores_x[:, None, :] - scores_y[None, :, :]
    per_task = ((differences > 0) + 0.5 * (differences == 0)).mean(axis=(0, 1))
    return float(per_task.mean())


def interquartile_mean(scores: np.ndarray) -> float:
    """The IQM over all runs and tasks: rliable's ``metrics.aggregate_iqm`` (scipy's
    ``trim_mean(scores, 0.25, axis=None)``) without scipy's per-call overhead; equal to it.

    :param scores: shape (runs, tasks).
    """
    ordered = np.sort(np.asarray(scores, dtype=float), axis=None)
    cut = int(0.25 * ordered.size)
    return float(ordered[cut : ordered.size - cut].mean())


def improvement_intervals(
    pairs: Mapping[tuple[str, str], tuple[np.ndarray, np.ndarray]],
    reps: int = AGGREGATE_REPS,
    confidence: float = CONFIDENCE,
    seed: int = DEFAULT_SEED,
) -> dict[tuple[str, str], tuple[float, float, float]]:
    """P(X > Y) per pair with rliable's stratified independent bootstrap interval (each array's
    runs resampled within each task, independently of the other's; percentile method).

    :param pairs: per (X, Y) the score arrays of X and of Y, shape (runs, tasks), the same tasks;
        the run counts may differ.
    :param reps: bootstrap resamples.
    :param confidence: coverage of the intervals.
    :param seed: seed of numpy's global generator for the bootstrap (restored afterwards).
    :returns: per pair (estimate, ci_low, ci_high), in the order of ``pairs``.
    """
    if not pairs:
        return {}
    points, intervals = seeded_interval_estimates(dict(pairs), probability_of_improvement, reps, confidence, seed)
    return {
        pair: (float(points[pair]), float(np.ravel(intervals[pair])[0]), float(np.ravel(intervals[pair])[1]))
        for pair in pairs
    }


def columnwise_mean_ci(
    matrix: np.ndarray,
    confidence: float = CONFIDENCE,
    reps: int = AGGREGATE_REPS,
    seed: int = DEFAULT_SEED,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over rows and a percentile bootstrap interval of it, for every column at once (a
    learning curve across seeds on a common grid). The interval is NaN for fewer than 2 rows.

    :param matrix: shape (seeds, grid points), no NaN.
    :param confidence: coverage of the intervals.
    :param reps: bootstrap resamples.
    :param seed: seed of the resampling generator.
    """
    values = np.asarray(matrix, dtype=float)
    mean = values.mean(axis=0)
    if values.shape[0] < 2:
        return mean, np.full_like(mean, np.nan), np.full_like(mean, np.nan)
    result = scipy.stats.bootstrap(
        (values,),
        np.mean,
        axis=0,
        confidence_level=confidence,
        n_resamples=reps,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return mean, np.asarray(result.confidence_interval.low), np.asarray(result.confidence_interval.high)
