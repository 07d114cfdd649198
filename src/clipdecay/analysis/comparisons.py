"""The comparison tables of the report, built from ``stats``' primitives (``docs/analysis.md``, "Statistics").

* Per task and schedule (``summarize``): mean, sample standard deviation, 95% bootstrap interval, n.
* Across tasks (``aggregate_estimates``): the IQM of min-max normalized scores per schedule, and the
  probability of improvement of each schedule over ``constant``, with stratified bootstrap intervals.
* Between two groups of runs (``group_differences``): the difference of means with its interval.
* Between two schedules on one task (``compare_schedules``, ``versus_baseline``, for the verdicts):
  the difference interval, and the probability of improvement with its bootstrap interval.
* Where single runs (the paper authors') fall among our seeds: ``run_percentiles``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.stats

from clipdecay.analysis.metrics import METRIC_NAMES
from clipdecay.analysis.stats import (
    AGGREGATE_REPS,
    BOOTSTRAP_REPS,
    CONFIDENCE,
    DEFAULT_SEED,
    bootstrap_difference_ci,
    bootstrap_mean_ci,
    improvement_intervals,
    interquartile_mean,
    interval_estimates,
    minmax_normalize,
    probability_of_improvement,
)

BASELINE = "constant"
SUMMARY_COLUMNS: tuple[str, ...] = ("group", "metric", "env_id", "schedule", "mean", "std", "ci_low", "ci_high", "n")


# The fewest seeds per schedule (per task, for probabilities of improvement across tasks) that any
# verdict here or in ``claims`` is judged on; fewer is "not testable". Two give an interval but not
# a test: with 2 runs against 2 and no difference at all, one pair lies above the other in 1 of the
# 6 equally likely orders, and then every bootstrap resample agrees, so the interval is one point
# (P(X > Y) [1, 1], a difference above 0). Three against three leave that to 1 order in 20.
MIN_SEEDS_FOR_VERDICT = 3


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
    """Scores per schedule as the stratified bootstrap takes them: arrays of shape (runs, tasks), the
    same tasks and run count for every schedule.

    Tasks where a schedule has no reading are dropped; every (task, schedule) keeps its first
    ``n`` runs in order of seed, ``n`` the smallest count over them (runs are not paired: the
    bootstrap resamples each schedule's runs independently).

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
    schedule over ``baseline``, across the tasks of one group, with stratified bootstrap intervals
    (``stats.interval_estimates``).

    :param runs_table: the runs of one group.
    :param metric: the metric column.
    :param schedules: the schedules compared (``baseline`` among them for improvement estimates).
    :param baseline: the schedule the others are compared against.
    :param reps: bootstrap resamples.
    :param confidence: coverage of the intervals.
    :param seed: seed of the bootstrap's own generator (``stats.stratified_resamples``).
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
    iqm = interval_estimates(
        {schedule: (normalized[schedule],) for schedule in schedules}, interquartile_mean, reps, confidence, seed
    )
    for schedule in schedules:
        estimate, low, high = iqm[schedule]
        rows.append(
            {
                **common,
                "statistic": "iqm",
                "schedule": schedule,
                "versus": "",
                "estimate": estimate,
                "ci_low": low,
                "ci_high": high,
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
    ``improvement``, the probability of improvement P(a seed of schedule beats a seed of the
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
