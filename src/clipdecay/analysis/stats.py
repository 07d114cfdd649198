"""Statistics across seeds and tasks (``docs/analysis.md``, "Statistics").

* Per task and schedule: mean, sample standard deviation, a 95% percentile bootstrap interval of
  the mean over seeds (``scipy.stats.bootstrap``, 10,000 resamples, seeded), and n.
* Across tasks (rliable, stratified bootstrap over runs within each task, 2,000 resamples, seeded):
  the probability of improvement of each schedule over ``constant``, and the IQM of min-max
  normalized scores.
* Between two groups of runs (suites): the difference of means with a two-sample bootstrap interval.
* Between two schedules on one task (``compare_schedules``, for the verdicts): the same difference
  interval, and rliable's probability of improvement with its bootstrap interval.
* Where single runs (the paper authors') fall among our seeds: ``run_percentiles``.

Every bootstrap is seeded (``seed``), so a report is the same each time it is built from the same runs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.stats
from rliable import library as rly

from clipdecay.analysis.metrics import METRIC_NAMES

CONFIDENCE = 0.95
BOOTSTRAP_REPS = 10_000
AGGREGATE_REPS = 2_000
DEFAULT_SEED = 0
BASELINE = "constant"
TIED_TASK_SCORE = 0.5  # the normalized score of every run of a task where all runs scored the same

SUMMARY_COLUMNS: tuple[str, ...] = ("group", "metric", "env_id", "schedule", "mean", "std", "ci_low", "ci_high", "n")


# The fewest seeds per schedule (per task, for probabilities of improvement across tasks) that any
# verdict here or in ``claims`` is judged on; fewer is "not testable". Two give an interval but not
# a test: with 2 runs against 2 and no difference at all, one pair lies above the other in 1 of the
# 6 equally likely orders, and then every bootstrap resample agrees, so the interval is one point
# (P(X > Y) [1, 1], a difference above 0). Three against three leave that to 1 order in 20.
MIN_SEEDS_FOR_VERDICT = 3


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


def summarize(
    runs_table: pd.DataFrame,
    metrics: Sequence[str] = METRIC_NAMES,
    confidence: float = CONFIDENCE,
    reps: int = BOOTSTRAP_REPS,
    seed: int = DEFAULT_SEED,
) -> pd.DataFrame:
    """Mean, std (ddof 1), bootstrap interval and n over seeds, per group, metric, task and schedule.

    Runs without a reading of a metric (NaN) are not counted in its n; a cell with no reading at
    all is left out.

    :param runs_table: ``metrics.metrics_table`` output.
    :param metrics: which metric columns to summarize.
    :param confidence: coverage of the intervals.
    :param reps: bootstrap resamples per cell.
    :param seed: seed of every cell's bootstrap.
    """
    rows = []
    for (group, env_id, schedule), cell in runs_table.groupby(["group", "env_id", "schedule"], sort=True):
        for name in metrics:
            values = cell[name].dropna().to_numpy(dtype=float)
            if values.size == 0:
                continue
            low, high = bootstrap_mean_ci(values, confidence, reps, seed)
            rows.append(
                {
                    "group": group,
                    "metric": name,
                    "env_id": env_id,
                    "schedule": schedule,
                    "mean": float(values.mean()),
                    "std": float(values.std(ddof=1)) if values.size > 1 else float("nan"),
                    "ci_low": low,
                    "ci_high": high,
                    "n": int(values.size),
                }
            )
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def score_matrices(
    runs_table: pd.DataFrame, metric: str, schedules: Sequence[str]
) -> tuple[dict[str, np.ndarray], list[str], int]:
    """Scores per schedule as rliable wants them: arrays of shape (runs, tasks), the same tasks and
    run count for every schedule.

    Tasks where a schedule has no reading are dropped; every (task, schedule) keeps its first
    ``n`` runs in order of seed, ``n`` the smallest count over them (runs are not paired: rliable
    resamples each schedule's runs independently).

    :param runs_table: the runs of one group (``metrics.metrics_table`` rows).
    :param metric: the metric column.
    :param schedules: the schedules to include.
    :returns: the score arrays by schedule, the task order of their columns, and ``n``.
    """
    available = runs_table.dropna(subset=[metric])
    counts = available.groupby(["env_id", "schedule"]).size()
    tasks = sorted(
        task for task in available["env_id"].unique() if all((task, schedule) in counts.index for schedule in schedules)
    )
    if not tasks:
        return {}, [], 0
    n_runs = int(min(counts[(task, schedule)] for task in tasks for schedule in schedules))
    scores = {}
    for schedule in schedules:
        columns = [
            available[(available["env_id"] == task) & (available["schedule"] == schedule)]
            .sort_values("seed")[metric]
            .to_numpy(dtype=float)[:n_runs]
            for task in tasks
        ]
        scores[schedule] = np.stack(columns, axis=1)
    return scores, tasks, n_runs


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


def _seeded_interval_estimates(score_dict: dict, func, reps: int, confidence: float, seed: int) -> tuple[dict, dict]:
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
    points, intervals = _seeded_interval_estimates(dict(pairs), probability_of_improvement, reps, confidence, seed)
    return {
        pair: (float(points[pair]), float(np.ravel(intervals[pair])[0]), float(np.ravel(intervals[pair])[1]))
        for pair in pairs
    }


BOUND_COLUMNS: tuple[str, ...] = ("group", "metric", "env_id", "low", "high")
AGGREGATE_COLUMNS: tuple[str, ...] = (
    "group",
    "metric",
    "statistic",
    "schedule",
    "versus",
    "estimate",
    "ci_low",
    "ci_high",
    "n_runs_per_task",
    "tasks",
)


def aggregate_estimates(
    runs_table: pd.DataFrame,
    metric: str,
    schedules: Sequence[str],
    baseline: str = BASELINE,
    reps: int = AGGREGATE_REPS,
    confidence: float = CONFIDENCE,
    seed: int = DEFAULT_SEED,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """IQM of min-max normalized scores per schedule, and probability of improvement of each other
    schedule over ``baseline``, across the tasks of one group, with rliable's stratified bootstrap.

    :param runs_table: the runs of one group.
    :param metric: the metric column.
    :param schedules: the schedules compared (``baseline`` among them for improvement estimates).
    :param baseline: the schedule the others are compared against.
    :param reps: bootstrap resamples.
    :param confidence: coverage of the intervals.
    :param seed: seed of numpy's global generator for the bootstrap.
    :returns: rows of ``AGGREGATE_COLUMNS`` (empty when no task has every schedule), and the
        normalization bounds (``env_id, low, high``).
    """
    scores, tasks, n_runs = score_matrices(runs_table, metric, schedules)
    if not tasks:
        return pd.DataFrame(columns=list(AGGREGATE_COLUMNS)), pd.DataFrame(columns=list(BOUND_COLUMNS))
    group = str(runs_table["group"].iloc[0])
    normalized, bounds = minmax_normalize(scores, tasks)
    common = {"group": group, "metric": metric, "n_runs_per_task": n_runs, "tasks": ", ".join(tasks)}
    rows = []
    iqm_points, iqm_intervals = _seeded_interval_estimates(
        normalized, lambda x: np.array([interquartile_mean(x)]), reps, confidence, seed
    )
    for schedule in schedules:
        rows.append(
            {
                **common,
                "statistic": "iqm",
                "schedule": schedule,
                "versus": "",
                "estimate": float(iqm_points[schedule][0]),
                "ci_low": float(iqm_intervals[schedule][0, 0]),
                "ci_high": float(iqm_intervals[schedule][1, 0]),
            }
        )
    if baseline in schedules:
        pairs = {
            (schedule, baseline): (scores[schedule], scores[baseline]) for schedule in schedules if schedule != baseline
        }
        for (schedule, versus), (estimate, low, high) in improvement_intervals(pairs, reps, confidence, seed).items():
            rows.append(
                {
                    **common,
                    "statistic": "probability_of_improvement",
                    "schedule": schedule,
                    "versus": versus,
                    "estimate": estimate,
                    "ci_low": low,
                    "ci_high": high,
                }
            )
    bounds.insert(0, "metric", metric)
    bounds.insert(0, "group", group)
    return pd.DataFrame(rows, columns=list(AGGREGATE_COLUMNS)), bounds


DIFFERENCE_COLUMNS: tuple[str, ...] = (
    "group",
    "reference",
    "metric",
    "env_id",
    "schedule",
    "difference",
    "ci_low",
    "ci_high",
    "n",
    "n_reference",
    "distinguishable",
)


def group_differences(
    runs_table: pd.DataFrame,
    group: str,
    reference: str,
    metrics: Sequence[str] = METRIC_NAMES,
    confidence: float = CONFIDENCE,
    reps: int = BOOTSTRAP_REPS,
    seed: int = DEFAULT_SEED,
) -> pd.DataFrame:
    """Per metric, task and schedule present in both groups: ``mean(group) - mean(reference)``
    with a two-sample bootstrap interval; ``distinguishable`` is True when the interval excludes 0
    (None without an interval).

    :param runs_table: runs of both groups.
    :param group: the compared group (``suite/engine``), e.g. ``paper-modern/sb3``.
    :param reference: the reference group, e.g. ``paper/sb3``.
    :param metrics: metric columns.
    :param confidence: coverage of the intervals.
    :param reps: bootstrap resamples.
    :param seed: seed of every bootstrap.
    """
    rows = []
    ours, theirs = runs_table[runs_table["group"] == group], runs_table[runs_table["group"] == reference]
    for (env_id, schedule), cell in ours.groupby(["env_id", "schedule"], sort=True):
        reference_cell = theirs[(theirs["env_id"] == env_id) & (theirs["schedule"] == schedule)]
        for name in metrics:
            a, b = cell[name].dropna().to_numpy(dtype=float), reference_cell[name].dropna().to_numpy(dtype=float)
            if a.size == 0 or b.size == 0:
                continue
            low, high = bootstrap_difference_ci(a, b, confidence, reps, seed)
            rows.append(
                {
                    "group": group,
                    "reference": reference,
                    "metric": name,
                    "env_id": env_id,
                    "schedule": schedule,
                    "difference": float(a.mean() - b.mean()),
                    "ci_low": low,
                    "ci_high": high,
                    "n": int(a.size),
                    "n_reference": int(b.size),
                    "distinguishable": None if np.isnan(low) else bool(low > 0 or high < 0),
                }
            )
    return pd.DataFrame(rows, columns=list(DIFFERENCE_COLUMNS))


COMPARISON_COLUMNS: tuple[str, ...] = (
    "schedule",
    "versus",
    "difference",
    "ci_low",
    "ci_high",
    "improvement",
    "improvement_low",
    "improvement_high",
    "n",
    "n_versus",
)


def compare_schedules(
    values: Mapping[str, Sequence[float]],
    schedule: str,
    confidence: float = CONFIDENCE,
    reps: int = BOOTSTRAP_REPS,
    aggregate_reps: int = AGGREGATE_REPS,
    seed: int = DEFAULT_SEED,
) -> pd.DataFrame:
    """``schedule`` against each other schedule of one task and metric, seeds of each resampled
    independently (they are independent runs, not pairs).

    Per other schedule: ``difference``, mean(schedule) - mean(other), with its 95% two-sample
    percentile bootstrap interval (``bootstrap_difference_ci``: ``reps`` resamples, seeded); and
    ``improvement``, rliable's probability of improvement P(a seed of schedule beats a seed of the
    other, ties one half) with its stratified bootstrap interval (``improvement_intervals``:
    ``aggregate_reps`` resamples). Intervals are NaN when either side has fewer than 2 seeds.

    :param values: per schedule, its seeds' values of the metric on the task.
    :param schedule: the schedule compared with the others.
    :param confidence: coverage of the intervals.
    :param reps: resamples of the difference interval.
    :param aggregate_reps: resamples of the probability-of-improvement interval.
    :param seed: seed of every bootstrap.
    :returns: rows of ``COMPARISON_COLUMNS`` in the order of ``values``; none when ``schedule`` is
        not among them.
    """
    if schedule not in values:
        return pd.DataFrame(columns=list(COMPARISON_COLUMNS))
    samples = {name: np.asarray(sample, dtype=float).reshape(-1, 1) for name, sample in values.items()}
    ours = samples[schedule]
    rivals = [name for name in samples if name != schedule]
    testable = {(schedule, name): (ours, samples[name]) for name in rivals if min(ours.size, samples[name].size) >= 2}
    intervals = improvement_intervals(testable, aggregate_reps, confidence, seed)
    rows = []
    for name in rivals:
        theirs = samples[name]
        low, high = bootstrap_difference_ci(ours[:, 0], theirs[:, 0], confidence, reps, seed)
        improvement_low, improvement_high = intervals.get((schedule, name), (0.0, np.nan, np.nan))[1:]
        rows.append(
            {
                "schedule": schedule,
                "versus": name,
                "difference": float(ours.mean() - theirs.mean()),
                "ci_low": low,
                "ci_high": high,
                "improvement": probability_of_improvement(ours, theirs),
                "improvement_low": improvement_low,
                "improvement_high": improvement_high,
                "n": int(ours.size),
                "n_versus": int(theirs.size),
            }
        )
    return pd.DataFrame(rows, columns=list(COMPARISON_COLUMNS))


VERSUS_BASELINE_COLUMNS: tuple[str, ...] = ("group", "env_id", "metric", *COMPARISON_COLUMNS, "verdict")


def versus_baseline(
    runs_table: pd.DataFrame,
    baseline: str = BASELINE,
    metrics: Sequence[str] = METRIC_NAMES,
    confidence: float = CONFIDENCE,
    reps: int = BOOTSTRAP_REPS,
    aggregate_reps: int = AGGREGATE_REPS,
    seed: int = DEFAULT_SEED,
) -> pd.DataFrame:
    """Every schedule of a group against ``baseline``, per task and metric: ``compare_schedules`` of
    the pair (mean(schedule) - mean(baseline) with its interval; P(schedule > baseline) with its
    interval). The schedules are the runs' own, whatever they are named.

    ``verdict``: ``better`` when the difference's interval lies above 0, ``worse`` when below,
    ``not distinguishable`` when it contains 0, ``not testable`` with fewer than
    ``MIN_SEEDS_FOR_VERDICT`` seeds on a side.

    :param runs_table: one group's runs (``metrics.metrics_table`` rows).
    :param baseline: the schedule every other is compared with.
    :param metrics: metric columns.
    :param confidence: coverage of the intervals.
    :param reps: resamples of the difference interval.
    :param aggregate_reps: resamples of the probability-of-improvement interval.
    :param seed: seed of every bootstrap.
    :returns: rows of ``VERSUS_BASELINE_COLUMNS``; none when ``baseline`` has no runs.
    """
    rows = []
    for (group, env_id), task_runs in runs_table.groupby(["group", "env_id"], sort=True):
        for name in metrics:
            cell = task_runs.dropna(subset=[name])
            values = {s: cell.loc[cell["schedule"] == s, name].to_numpy(dtype=float) for s in cell["schedule"].unique()}
            if baseline not in values:
                continue
            for schedule in (s for s in values if s != baseline):
                pair = compare_schedules(
                    {schedule: values[schedule], baseline: values[baseline]},
                    schedule,
                    confidence=confidence,
                    reps=reps,
                    aggregate_reps=aggregate_reps,
                    seed=seed,
                )
                for row in pair.to_dict("records"):
                    rows.append({"group": group, "env_id": env_id, "metric": name, **row, "verdict": _verdict(row)})
    return pd.DataFrame(rows, columns=list(VERSUS_BASELINE_COLUMNS))


def _verdict(comparison: Mapping[str, float]) -> str:
    low, high = comparison["ci_low"], comparison["ci_high"]
    if min(comparison["n"], comparison["n_versus"]) < MIN_SEEDS_FOR_VERDICT or np.isnan(low):
        return "not testable"
    return "better" if low > 0 else ("worse" if high < 0 else "not distinguishable")


PERCENTILE_COLUMNS: tuple[str, ...] = (
    "group",
    "env_id",
    "schedule",
    "run",
    "metric",
    "value",
    "n",
    "below",
    "tied",
    "percentile",
    "our_mean",
    "our_min",
    "our_max",
)


def run_percentiles(
    runs_table: pd.DataFrame, others: pd.DataFrame, metrics: Sequence[str] = ("mean_all", "last100")
) -> pd.DataFrame:
    """Where each run of ``others`` (e.g. the paper authors' single runs) falls among our seeds of
    the same task and schedule: per metric, its percentile, the share of our seeds below its value
    with ties counting one half (``scipy.stats.percentileofscore``, ``kind="mean"``), in percent.

    A run of ``others`` with no seed of ours on its task and schedule gets ``n`` 0 and no percentile.

    :param runs_table: our runs of one group (``metrics.metrics_table`` rows).
    :param others: the runs placed among ours (``metrics_table`` rows); ``run`` is their folder name.
    :param metrics: the metric columns.
    :returns: rows of ``PERCENTILE_COLUMNS``, in the order of ``others`` and ``metrics``.
    """
    group = str(runs_table["group"].iloc[0]) if len(runs_table) else ""
    rows = []
    for _, other in others.iterrows():
        cell = runs_table[(runs_table["env_id"] == other["env_id"]) & (runs_table["schedule"] == other["schedule"])]
        for name in metrics:
            ours = cell[name].dropna().to_numpy(dtype=float)
            value = float(other[name])
            found = ours.size > 0 and not np.isnan(value)
            rows.append(
                {
                    "group": group,
                    "env_id": other["env_id"],
                    "schedule": other["schedule"],
                    "run": Path(other["path"]).name,
                    "metric": name,
                    "value": value,
                    "n": int(ours.size),
                    "below": int((ours < value).sum()),
                    "tied": int((ours == value).sum()),
                    "percentile": float(scipy.stats.percentileofscore(ours, value, kind="mean")) if found else np.nan,
                    "our_mean": float(ours.mean()) if ours.size else np.nan,
                    "our_min": float(ours.min()) if ours.size else np.nan,
                    "our_max": float(ours.max()) if ours.size else np.nan,
                }
            )
    return pd.DataFrame(rows, columns=list(PERCENTILE_COLUMNS))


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
