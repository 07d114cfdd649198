"""Statistical primitives over arrays of scores (``docs/analysis.md``, "Statistics").

* Over the seeds of one cell: a 95% percentile bootstrap interval of the mean
  (``scipy.stats.bootstrap``, 10,000 resamples, seeded), and of a difference of two means.
* Over runs x tasks score arrays: min-max normalization per task, the interquartile mean, the
  probability of improvement, and their stratified bootstrap intervals (runs resampled within each
  task, 2,000 resamples, seeded), as rliable (Agarwal et al. 2021) defines them.
* Over a learning curve's seeds: a bootstrap band of the mean at every grid point.
* One-sided tests with their two-sided 95% intervals (the pre-registration's, ``docs/preregistration.md``):
  Welch's t-test, the one-sample t-test, Fisher's exact test on failure counts with Newcombe's interval
  of the difference of rates, a proportion's Wilson interval, and Holm's step-down adjusted p-values.

The report-shaped tables built from these are in ``comparisons``. Every bootstrap is seeded
(``seed``), so a report is the same each time it is built from the same runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.stats

CONFIDENCE = 0.95
BOOTSTRAP_REPS = 10_000
AGGREGATE_REPS = 2_000
DEFAULT_SEED = 0
TIED_TASK_SCORE = 0.5  # the normalized score of every run of a task where all runs scored the same
DIRECTIONS = ("greater", "less")  # the sides a one-sided test looks at (scipy's ``alternative``)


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


def interquartile_mean(scores: np.ndarray) -> float | np.ndarray:
    """The interquartile mean over all runs and tasks: the mean of the middle 50% of the scores
    (``scipy.stats.trim_mean`` with 0.25 cut off each end, rounded down to whole values).

    :param scores: shape (runs, tasks); or (resamples, runs, tasks) for one IQM per resample.
    :returns: a float for one score array, an array of one value per resample otherwise.
    """
    values = np.asarray(scores, dtype=float)
    if values.ndim <= 2:
        return float(scipy.stats.trim_mean(values, 0.25, axis=None))
    return scipy.stats.trim_mean(values.reshape(*values.shape[:-2], -1), 0.25, axis=-1)


def probability_of_improvement(scores_x: np.ndarray, scores_y: np.ndarray) -> float | np.ndarray:
    """P(X > Y) averaged over tasks: per task the Mann-Whitney U statistic of X against Y over
    ``n_x * n_y`` (the share of run pairs that X wins, a tie counting one half), then the mean
    over tasks (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice").

    Counted over every pair of runs in one numpy expression, which also takes a batch of bootstrap
    resamples at once; it equals ``scipy.stats.mannwhitneyu``'s U over ``n_x * n_y``
    (``tests/test_stats.py``).

    :param scores_x: shape (runs of X, tasks); or (resamples, runs of X, tasks).
    :param scores_y: shape (runs of Y, tasks), the same tasks; or (resamples, runs of Y, tasks).
    :returns: a float for one pair of arrays, an array of one value per resample otherwise.
    """
    x, y = np.asarray(scores_x, dtype=float), np.asarray(scores_y, dtype=float)
    differences = x[..., :, None, :] - y[..., None, :, :]
    per_task = ((differences > 0) + 0.5 * (differences == 0)).mean(axis=(-3, -2))
    improvement = per_task.mean(axis=-1)
    return float(improvement) if improvement.ndim == 0 else improvement


def stratified_resamples(
    samples: Sequence[np.ndarray], rng: np.random.RandomState, reps: int = AGGREGATE_REPS
) -> list[np.ndarray]:
    """``reps`` stratified bootstrap resamples of each (runs, tasks) score array: within each task
    (column), as many runs as it has, drawn with replacement; the tasks themselves are kept; each
    sample drawn independently of the others.

    The run indices are drawn resample after resample and, within one, sample after sample: the
    stream of rliable's ``StratifiedIndependentBootstrap`` (one ``rng.choice(runs, (runs, tasks))``
    per sample per resample), drawn by one ``randint`` call.

    :param samples: score arrays of shape (runs, tasks), the same tasks; the run counts may differ.
    :param rng: the generator of the run indices (``numpy.random.RandomState``).
    :param reps: resamples.
    :returns: per sample, its resamples stacked: shape (reps, runs, tasks).
    """
    arrays = [np.asarray(sample, dtype=float) for sample in samples]
    bounds = np.concatenate([np.full(array.size, array.shape[0]) for array in arrays])
    indices = rng.randint(0, np.broadcast_to(bounds, (reps, bounds.size)))
    resamples, start = [], 0
    for array in arrays:
        runs = indices[:, start : start + array.size].reshape(reps, *array.shape)
        resamples.append(array[runs, np.arange(array.shape[1])])
        start += array.size
    return resamples


def stratified_bootstrap_ci(
    samples: Sequence[np.ndarray],
    statistic: Callable[..., np.ndarray],
    rng: np.random.RandomState,
    reps: int = AGGREGATE_REPS,
    confidence: float = CONFIDENCE,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic(*samples)`` over ``reps`` stratified resamples
    (``stratified_resamples``).

    :param samples: score arrays of shape (runs, tasks), the same tasks; the run counts may differ.
    :param statistic: maps the arrays, each stacked over the resamples (resamples, runs, tasks), to
        one value per resample (``interquartile_mean``, ``probability_of_improvement``).
    :param rng: the generator of the resampling.
    :param reps: bootstrap resamples.
    :param confidence: coverage of the interval.
    """
    estimates = statistic(*stratified_resamples(samples, rng, reps))
    alpha = (1.0 - confidence) / 2
    low, high = np.percentile(estimates, [100 * alpha, 100 * (1.0 - alpha)])
    return float(low), float(high)


def interval_estimates(
    score_sets: Mapping[Hashable, Sequence[np.ndarray]],
    statistic: Callable[..., float | np.ndarray],
    reps: int = AGGREGATE_REPS,
    confidence: float = CONFIDENCE,
    seed: int = DEFAULT_SEED,
) -> dict[Hashable, tuple[float, float, float]]:
    """Point estimate and stratified bootstrap interval of ``statistic`` for each set of score arrays.

    One generator, seeded with ``seed``, draws the resamples of every set in the order of
    ``score_sets``, so the same inputs give the same intervals.

    :param score_sets: per key, the arrays ``statistic`` takes (one for the IQM, X and Y for P(X > Y)).
    :param statistic: maps the arrays of one set to one number, and a stack of resamples of them to
        one number per resample (``stratified_bootstrap_ci``).
    :param reps: bootstrap resamples per set.
    :param confidence: coverage of the intervals.
    :param seed: seed of the resampling generator.
    :returns: per key (estimate, ci_low, ci_high), in the order of ``score_sets``.
    """
    rng = np.random.RandomState(seed)
    estimates = {}
    for key, samples in score_sets.items():
        low, high = stratified_bootstrap_ci(samples, statistic, rng, reps, confidence)
        estimates[key] = (float(statistic(*samples)), low, high)
    return estimates


def improvement_intervals(
    pairs: Mapping[tuple[str, str], tuple[np.ndarray, np.ndarray]],
    reps: int = AGGREGATE_REPS,
    confidence: float = CONFIDENCE,
    seed: int = DEFAULT_SEED,
) -> dict[tuple[str, str], tuple[float, float, float]]:
    """P(X > Y) per pair with its stratified bootstrap interval (each array's runs resampled within
    each task, independently of the other's; percentile method): ``interval_estimates`` of
    ``probability_of_improvement``.

    :param pairs: per (X, Y) the score arrays of X and of Y, shape (runs, tasks), the same tasks;
        the run counts may differ.
    :param reps: bootstrap resamples.
    :param confidence: coverage of the intervals.
    :param seed: seed of the resampling generator.
    :returns: per pair (estimate, ci_low, ci_high), in the order of ``pairs``.
    """
    return interval_estimates(pairs, probability_of_improvement, reps, confidence, seed)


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


# --- One-sided tests ------------------------------------------------------------------------------


@dataclass(frozen=True)
class OneSidedResult:
    """A one-sided test's outcome.

    :param estimate: the effect (a difference of means or of failure rates, or a mean minus the tested value).
    :param ci_low: the lower end of its two-sided 95% interval.
    :param ci_high: the upper end.
    :param p: the one-sided p-value.
    """

    estimate: float
    ci_low: float
    ci_high: float
    p: float


def _check_direction(direction: str) -> None:
    if direction not in DIRECTIONS:
        raise ValueError(f"direction is {direction!r}; expected one of {', '.join(DIRECTIONS)}")


def _no_spread_p(estimate: float, direction: str) -> float:
    """The prereg's rule for a sample with no spread: p = 0 strictly on the tested side, else 1."""
    on_tested_side = estimate > 0 if direction == "greater" else estimate < 0
    return 0.0 if on_tested_side else 1.0


def welch_test(
    x: Sequence[float], y: Sequence[float], direction: str, confidence: float = CONFIDENCE
) -> OneSidedResult:
    """Welch's one-sided t-test of ``mean(x) - mean(y)`` (``scipy.stats.ttest_ind``, ``equal_var=False``).

    The estimate is the difference of means with its two-sided Welch interval (Welch-Satterthwaite
    degrees of freedom). When neither arm has any spread, the prereg's one-sample rule is applied to the
    difference: p = 1 when it is 0 or on the other side, 0 when strictly on the tested side.

    :param x: the tested schedule's readings, one per seed (at least 2).
    :param y: the comparison's readings (at least 2).
    :param direction: ``greater`` (x above y) or ``less``.
    :param confidence: coverage of the interval.
    """
    _check_direction(direction)
    a, b = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    estimate = float(a.mean() - b.mean())
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return OneSidedResult(estimate, estimate, estimate, _no_spread_p(estimate, direction))
    interval = scipy.stats.ttest_ind(a, b, equal_var=False).confidence_interval(confidence)
    p = scipy.stats.ttest_ind(a, b, equal_var=False, alternative=direction).pvalue
    return OneSidedResult(estimate, float(interval.low), float(interval.high), float(p))


def one_sample_test(x: Sequence[float], value: float, direction: str, confidence: float = CONFIDENCE) -> OneSidedResult:
    """The one-sided one-sample t-test of ``mean(x)`` against ``value`` (``scipy.stats.ttest_1samp``).

    The estimate is ``mean(x) - value`` with its two-sided t interval. A sample with no spread gives
    p = 1 when its mean equals the value or lies on the other side, 0 when strictly on the tested side
    (the prereg's rule), and an interval of one point.

    :param x: the readings, one per seed (at least 2).
    :param value: the value tested against.
    :param direction: ``greater`` (mean above the value) or ``less``.
    :param confidence: coverage of the interval.
    """
    _check_direction(direction)
    sample = np.asarray(x, dtype=float)
    estimate = float(sample.mean() - value)
    if np.ptp(sample) == 0:
        return OneSidedResult(estimate, estimate, estimate, _no_spread_p(estimate, direction))
    interval = scipy.stats.ttest_1samp(sample, value).confidence_interval(confidence)
    p = scipy.stats.ttest_1samp(sample, value, alternative=direction).pvalue
    return OneSidedResult(estimate, float(interval.low - value), float(interval.high - value), float(p))


def wilson_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval of a proportion ``k / n`` (``scipy.stats.binomtest``, no continuity correction).

    :param k: successes (here: failed runs).
    :param n: trials (runs), at least 1.
    :param confidence: coverage of the interval.
    """
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"wilson_interval: k = {k}, n = {n}; expected 0 <= k <= n and n >= 1")
    interval = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(interval.low), float(interval.high))


def fisher_test(
    failed_x: int, n_x: int, failed_y: int, n_y: int, direction: str, confidence: float = CONFIDENCE
) -> OneSidedResult:
    """Fisher's one-sided exact test of failure rate x against rate y (``scipy.stats.fisher_exact``).

    The table is ``[[failed_x, n_x - failed_x], [failed_y, n_y - failed_y]]``; ``less`` looks for x
    failing less often. The estimate is ``failed_x / n_x - failed_y / n_y``, its interval Newcombe's
    hybrid score interval, built from the two rates' Wilson intervals (Newcombe 1998, method 10).

    :param failed_x: failed runs of the tested schedule.
    :param n_x: its runs.
    :param failed_y: failed runs of the comparison.
    :param n_y: its runs.
    :param direction: ``greater`` (x fails more often) or ``less``.
    :param confidence: coverage of the interval.
    """
    _check_direction(direction)
    (low_x, high_x), (low_y, high_y) = (
        wilson_interval(failed_x, n_x, confidence),
        wilson_interval(failed_y, n_y, confidence),
    )
    rate_x, rate_y = failed_x / n_x, failed_y / n_y
    estimate = rate_x - rate_y
    low = estimate - math.hypot(rate_x - low_x, high_y - rate_y)
    high = estimate + math.hypot(high_x - rate_x, rate_y - low_y)
    table = [[failed_x, n_x - failed_x], [failed_y, n_y - failed_y]]
    p = scipy.stats.fisher_exact(table, alternative=direction).pvalue
    return OneSidedResult(float(estimate), float(low), float(high), float(p))


def holm_adjust(p: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjusted p-values, capped at 1: the i-th smallest of m p-values becomes
    ``max over j <= i of (m - j + 1) p_(j)``.

    :param p: raw p-values of the whole family, each in [0, 1].
    """
    raw = np.asarray(p, dtype=float)
    if raw.ndim != 1 or np.any(~np.isfinite(raw)) or np.any((raw < 0) | (raw > 1)):
        raise ValueError(f"holm_adjust: p is {raw.tolist()}; expected a list of numbers in [0, 1]")
    order = np.argsort(raw, kind="stable")
    steps = raw[order] * (raw.size - np.arange(raw.size))
    adjusted = np.empty_like(raw)
    adjusted[order] = np.minimum(np.maximum.accumulate(steps), 1.0)
    return adjusted
