"""clipdecay.analysis.comparisons: the report's comparison tables on tiny score tables with known answers."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from analysis_inputs import CONSTANT_SEEDS, LINEAR_SEEDS, score_table
from clipdecay.analysis import claims, comparisons


def test_score_matrices_keep_common_tasks_and_the_smallest_seed_count() -> None:
    runs_table = score_table(
        [
            ("A", "constant", 0, 1.0),
            ("A", "constant", 1, 2.0),
            ("A", "constant", 2, 3.0),
            ("A", "linear", 5, 4.0),
            ("A", "linear", 6, 5.0),
            ("B", "constant", 0, 7.0),
        ]
    )  # B has no linear run: dropped
    scores, tasks, n_runs = comparisons.score_matrices(runs_table, "last100", ["constant", "linear"])
    assert tasks == ["A"] and n_runs == 2
    np.testing.assert_array_equal(scores["constant"], [[1.0], [2.0]])
    np.testing.assert_array_equal(scores["linear"], [[4.0], [5.0]])


def test_aggregate_estimates_give_the_probability_of_improvement_and_iqm_across_tasks() -> None:
    rows = []
    for task, offset in (("A", 0.0), ("B", 100.0)):
        for seed in range(3):
            rows += [
                (task, "constant", seed, offset + seed),
                (task, "linear", seed, offset + 10 + seed),
                (task, "exponential", seed, offset + seed),
            ]
    estimates, bounds = comparisons.aggregate_estimates(
        score_table(rows), "last100", ["constant", "linear", "exponential"], reps=200
    )
    poi = estimates[estimates["statistic"] == "probability_of_improvement"].set_index("schedule")
    assert poi.loc["linear", ["estimate", "ci_low", "ci_high"]].tolist() == [1.0, 1.0, 1.0]  # every linear run wins
    assert poi.loc["exponential", "estimate"] == pytest.approx(0.5)  # same scores as constant
    iqm = estimates[estimates["statistic"] == "iqm"].set_index("schedule")
    # per task, scores 0,1,2 (constant, exponential) and 10,11,12 (linear) normalized by [0, 12]
    assert iqm.loc["linear", "estimate"] == pytest.approx(11 / 12)
    assert iqm.loc["constant", "estimate"] == pytest.approx(1 / 12)
    assert iqm.loc["constant", "ci_low"] <= 1 / 12 <= iqm.loc["constant", "ci_high"]
    assert set(bounds["env_id"]) == {"A", "B"} and (estimates["n_runs_per_task"] == 3).all()
    again, _ = comparisons.aggregate_estimates(
        score_table(rows), "last100", ["constant", "linear", "exponential"], reps=200
    )
    pd.testing.assert_frame_equal(estimates, again)  # seeded: the same report twice


def test_summarize_counts_seeds_and_skips_missing_readings() -> None:
    runs_table = score_table([("A", "constant", 0, 1.0), ("A", "constant", 1, 3.0), ("A", "linear", 0, 2.0)])
    runs_table["mean_all"] = [1.0, np.nan, 5.0]
    summary = comparisons.summarize(runs_table, metrics=["last100", "mean_all"]).set_index(["metric", "schedule"])
    assert summary.loc[("last100", "constant"), ["mean", "n"]].tolist() == [2.0, 2]
    assert summary.loc[("last100", "constant"), "std"] == pytest.approx(math.sqrt(2.0))
    assert summary.loc[("mean_all", "constant"), "n"] == 1  # the NaN reading is not counted
    assert np.isnan(summary.loc[("last100", "linear"), "ci_low"])


@pytest.mark.parametrize(
    ("ours", "theirs", "difference", "interval", "improvement"),
    [
        (LINEAR_SEEDS, CONSTANT_SEEDS, 6.0, (2.0, 10.0), 8 / 9),  # 8 of the 9 seed pairs won by linear
        ([11.0, 11.0], [1.0, 1.0], 10.0, (10.0, 10.0), 1.0),
        ([1.0, 2.0], [1.0, 2.0], 0.0, (-1.0, 1.0), 0.5),  # 1 win, 1 loss, 2 ties of 4 pairs
        ([3.0], [1.0, 2.0], 1.5, (math.nan, math.nan), 1.0),  # one seed: no interval
    ],
)
def test_compare_schedules_on_tiny_inputs(ours, theirs, difference, interval, improvement) -> None:
    rows = comparisons.compare_schedules(
        {"constant": theirs, "linear": ours}, "linear", reps=10_000, aggregate_reps=500
    )
    assert len(rows) == 1
    row = rows.iloc[0]
    assert (row["schedule"], row["versus"], row["n"], row["n_versus"]) == ("linear", "constant", len(ours), len(theirs))
    assert row["difference"] == pytest.approx(difference)
    np.testing.assert_allclose((row["ci_low"], row["ci_high"]), interval, equal_nan=True)
    assert row["improvement"] == pytest.approx(improvement)
    if math.isnan(interval[0]):
        assert math.isnan(row["improvement_low"]) and math.isnan(row["improvement_high"])
    else:
        assert 0.0 <= row["improvement_low"] <= improvement <= row["improvement_high"] <= 1.0


def test_versus_baseline_compares_each_schedule_with_constant_per_task_and_metric() -> None:
    rows = [("T", "constant", seed, value) for seed, value in enumerate(CONSTANT_SEEDS)]
    rows += [("T", "linear", seed, value) for seed, value in enumerate(LINEAR_SEEDS)]  # +6 [2, 10], above 0
    rows += [("T", "cosine", seed, value) for seed, value in enumerate([-8.0, -8.0, -2.0])]  # -8 [-12, -4]
    rows += [("T", "step", seed, value) for seed, value in enumerate(CONSTANT_SEEDS)]  # the same seeds: 0
    rows += [("U", "constant", 0, 1.0), ("U", "step", 0, 2.0)]  # one seed each: no interval
    table = score_table(rows).assign(group="schedules/jax")
    versus = comparisons.versus_baseline(table, metrics=["last100"], reps=10_000, aggregate_reps=500)
    got = versus.set_index(["env_id", "schedule"])
    assert set(got.index) == {("T", "linear"), ("T", "cosine"), ("T", "step"), ("U", "step")}
    assert set(versus["versus"]) == {"constant"} and set(versus["metric"]) == {"last100"}
    assert got.loc[("T", "linear"), ["difference", "ci_low", "ci_high"]].tolist() == pytest.approx([6.0, 2.0, 10.0])
    assert got.loc[("T", "cosine"), ["difference", "ci_low", "ci_high"]].tolist() == pytest.approx([-8.0, -12.0, -4.0])
    assert got.loc[("T", "linear"), "improvement"] == pytest.approx(8 / 9)
    assert got.loc[("T", "cosine"), "improvement"] == pytest.approx(0.0)
    assert got["verdict"].to_dict() == {
        ("T", "linear"): "better",
        ("T", "cosine"): "worse",
        ("T", "step"): "not distinguishable",
        ("U", "step"): "not testable",
    }


def test_versus_baseline_without_the_baseline_is_empty() -> None:
    table = score_table([("T", "linear", 0, 1.0), ("T", "linear", 1, 2.0)]).assign(group="g")
    assert comparisons.versus_baseline(table, metrics=["last100"]).empty


def test_compare_schedules_without_the_schedule_is_empty() -> None:
    assert comparisons.compare_schedules({"constant": [1.0, 2.0]}, "linear").empty


@pytest.mark.parametrize(
    ("value", "below", "tied", "percentile"),
    [
        (2.5, 2, 0, 50.0),
        (2.0, 1, 1, 37.5),  # a tie counts one half: (1 + 0.5) / 4
        (0.0, 0, 0, 0.0),
        (9.0, 4, 0, 100.0),
        (4.0, 3, 1, 87.5),
    ],
)
def test_run_percentiles_place_a_run_among_our_seeds(value, below, tied, percentile) -> None:
    ours = score_table([("A", "linear", k, v) for k, v in enumerate([1.0, 2.0, 3.0, 4.0])])
    theirs = score_table([("A", "linear", 1, value)]).assign(path="logs/ppo/A_1")
    row = comparisons.run_percentiles(ours, theirs, ["last100"]).iloc[0]
    assert (row["run"], row["n"], row["below"], row["tied"]) == ("A_1", 4, below, tied)
    assert row["percentile"] == pytest.approx(percentile)
    assert (row["our_mean"], row["our_min"], row["our_max"]) == (2.5, 1.0, 4.0)


def test_run_percentiles_without_our_seeds_has_no_percentile() -> None:
    ours = score_table([("A", "linear", 0, 1.0), ("A", "linear", 1, 2.0)])
    theirs = score_table([("A", "unknown", 1, 1.5), ("B", "linear", 1, 1.5)]).assign(path=["A_1", "B_1"])
    rows = comparisons.run_percentiles(ours, theirs, ["last100"])
    assert rows["n"].tolist() == [0, 0] and rows["percentile"].isna().all()
    assert rows["schedule"].tolist() == ["unknown", "linear"]


def test_two_seeds_against_two_give_a_point_interval_and_no_verdict() -> None:
    """2 runs against 2, completely separated (1 of the 6 orders when nothing differs): every bootstrap
    resample agrees, so P(linear > constant) is [1, 1] and the difference lies above 0; with fewer than
    MIN_SEEDS_FOR_VERDICT seeds that is "not testable", and a third seed on each side makes it a test."""
    two = [("T", "constant", 0, 1.0), ("T", "constant", 1, 2.0), ("T", "linear", 0, 3.0), ("T", "linear", 1, 4.0)]
    table = score_table(two).assign(group="g")
    (estimate,) = claims.improvement_estimates(
        table,
        [claims.Claim("c", "s", "q", "improves", ("last_100_episodes",), ("T",), ("linear",))],
        aggregate_reps=200,
    ).values()
    assert (estimate["estimate"], estimate["ci_low"], estimate["ci_high"]) == (1.0, 1.0, 1.0)
    assert claims.judge_improvement(estimate).verdict == claims.NOT_TESTABLE
    versus = comparisons.versus_baseline(table, metrics=["last100"], reps=1_000, aggregate_reps=200)
    assert versus["ci_low"].iloc[0] > 0 and versus["verdict"].tolist() == ["not testable"]

    three = score_table([*two, ("T", "constant", 2, 1.5), ("T", "linear", 2, 3.5)]).assign(group="g")
    versus = comparisons.versus_baseline(three, metrics=["last100"], reps=1_000, aggregate_reps=200)
    assert versus["verdict"].tolist() == ["better"]
