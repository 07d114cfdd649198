"""clipdecay.analysis.claims: verdicts on the paper's claims from difference intervals."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from analysis_inputs import CONSTANT_SEEDS, LINEAR_SEEDS, score_table
from clipdecay.analysis import claims, comparisons, stats


def _cells(values: dict[str, tuple[float, float, float, int]]) -> pd.DataFrame:
    return pd.DataFrame(
        [{"schedule": s, "mean": m, "ci_low": lo, "ci_high": hi, "n": n} for s, (m, lo, hi, n) in values.items()]
    )


def _comparisons(intervals: dict[str, tuple[float, float]]) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "schedule": "linear",
                "versus": versus,
                "difference": (low + high) / 2,
                "ci_low": low,
                "ci_high": high,
                "improvement": 0.5,
                "improvement_low": 0.25,
                "improvement_high": 0.75,
                "n": 5,
                "n_versus": 5,
            }
            for versus, (low, high) in intervals.items()
        ],
        columns=list(comparisons.COMPARISON_COLUMNS),
    )


THREE_CELLS = {"linear": (10, 9, 11, 5), "constant": (5, 4, 6, 5), "exponential": (6, 5, 8, 5)}


@pytest.mark.parametrize(
    ("cells", "intervals", "verdict"),
    [
        (THREE_CELLS, {"constant": (1, 3), "exponential": (0.5, 2)}, claims.SUPPORTED),
        (THREE_CELLS, {"constant": (1, 3), "exponential": (0.0, 2)}, claims.NOT_DISTINGUISHABLE),  # reaches 0
        (THREE_CELLS, {"constant": (-1, 3), "exponential": (-2, 2)}, claims.NOT_DISTINGUISHABLE),
        (THREE_CELLS, {"constant": (1, 3), "exponential": (-3, -1)}, claims.CONTRADICTED),  # worse than one
        (THREE_CELLS, {"constant": (-1, 3), "exponential": (-3, -0.5)}, claims.CONTRADICTED),
        (
            {"linear": (10, math.nan, math.nan, 1), "constant": (5, math.nan, math.nan, 1)},
            {"constant": (math.nan, math.nan)},
            claims.NOT_TESTABLE,
        ),
        ({"constant": (5, 4, 6, 5)}, {}, claims.NO_DATA),
    ],
)
def test_judge_best_from_the_difference_intervals(cells, intervals, verdict) -> None:
    assert claims.judge_best(_cells(cells), _comparisons(intervals), "linear").verdict == verdict


def test_best_is_supported_where_the_separate_intervals_overlap_but_the_difference_excludes_0() -> None:
    runs_table = score_table(
        [("Acrobot-v1", "linear", k, v) for k, v in enumerate(LINEAR_SEEDS)]
        + [("Acrobot-v1", "constant", k, v) for k, v in enumerate(CONSTANT_SEEDS)]
    )
    summary = comparisons.summarize(runs_table, metrics=["last100"])
    intervals = summary.set_index("schedule")[["ci_low", "ci_high"]]
    assert intervals.loc["linear"].tolist() == [4.0, 10.0] and intervals.loc["constant"].tolist() == [0.0, 6.0]
    assert stats.intervals_overlap(tuple(intervals.loc["linear"]), tuple(intervals.loc["constant"]))
    acrobot = [claim for claim in claims.PAPER_CLAIMS if claim.claim_id == "linear-best-last100-acrobot"]
    verdicts = claims.judge_claims(summary, runs_table, {}, acrobot, aggregate_reps=500)
    assert len(verdicts) == 1
    row = verdicts.iloc[0]
    assert (row["env_id"], row["metric"], row["verdict"]) == ("Acrobot-v1", "last100", claims.SUPPORTED)
    assert row["differences"] == "linear − constant +6.0 [+2.0, +10.0]"
    assert row["improvement"].startswith("P(linear > constant) 0.89 [")
    assert "linear 8.0 [4.0, 10.0] n=3" in row["evidence"] and "constant 2.0 [0.0, 6.0] n=3" in row["evidence"]
    # the same seeds with the claim turned round: constant is significantly worse than linear
    swapped = runs_table.assign(schedule=runs_table["schedule"].map({"linear": "constant", "constant": "linear"}))
    summary = comparisons.summarize(swapped, metrics=["last100"])
    turned = claims.judge_claims(summary, swapped, {}, acrobot, aggregate_reps=500)
    assert turned.iloc[0]["verdict"] == claims.CONTRADICTED and "below constant" in turned.iloc[0]["evidence"]


@pytest.mark.parametrize(
    ("values", "verdict"),
    [
        ({"linear": (500, 500, 500, 5), "constant": (500, 500, 500, 5)}, claims.SUPPORTED),
        ({"linear": (499, 498, 500, 5), "constant": (500, 500, 500, 5)}, claims.SUPPORTED),
        ({"linear": (480, 470, 490, 5), "constant": (500, 500, 500, 5)}, claims.CONTRADICTED),
        ({"linear": (480, 470, 490, 5), "constant": (482, 475, 489, 5)}, claims.CONTRADICTED),  # equal, not 500
    ],
)
def test_judge_equal(values, verdict) -> None:
    assert claims.judge_equal(_cells(values), 500.0).verdict == verdict
