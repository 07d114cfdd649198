"""clipdecay.analysis.metrics on hand-made run directories with known values."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis_inputs import write_run_dir
from clipdecay.analysis import load, metrics


def test_metrics_of_a_hand_made_run_have_known_values(tmp_path: Path) -> None:
    # 150 episodes with returns 1..150 ending at steps 10, 20, ..., 1500, written in shuffled order
    write_run_dir(
        tmp_path,
        "CartPole-v1",
        "linear",
        0,
        list(range(1, 151)),
        shuffle_monitor=True,
        update_timesteps=[5, 100, 1000, 1500],
        total_timesteps=1500,
        evaluations=[(100, 1.0), (100, 3.0), (200, 5.0), (200, 7.0)],
    )
    loaded = load.load_runs(tmp_path)
    assert [r.env_id for r in loaded.runs] == ["CartPole-v1"] and loaded.excluded == []
    row = metrics.metrics_table(loaded.runs).iloc[0]
    assert row["episodes"] == 150
    assert row["mean_all"] == pytest.approx(75.5)
    assert row["last100"] == pytest.approx(100.5)  # episodes 51..150, in timestep order
    # curve read at the updates: step 5 has no episode yet (skipped), 100 -> 1..10, 1000 -> 1..100, 1500 -> 51..150
    assert row["curve_mean"] == pytest.approx((5.5 + 50.5 + 100.5) / 3)
    assert row["eval_mean"] == pytest.approx(4.0)  # evaluations average 2 and 6
    assert row["eval_last"] == pytest.approx(6.0)


@pytest.mark.parametrize(
    ("returns", "ends", "at", "window", "expected"),
    [
        ([1, 2, 3], [10, 20, 30], [5, 10, 25, 30, 99], 100, [math.nan, 1.0, 1.5, 2.0, 2.0]),
        ([1, 2, 3, 10], [10, 20, 30, 40], [40], 2, [6.5]),
        ([4, 8], [10, 10], [10], 100, [6.0]),  # two episodes ending at the same step both count
    ],
)
def test_last_episodes_mean_at(returns, ends, at, window, expected) -> None:
    got = metrics.last_episodes_mean_at(returns, ends, at, window=window)
    np.testing.assert_allclose(got, expected, equal_nan=True)


def test_metrics_without_evaluations_are_missing_not_zero(tmp_path: Path) -> None:
    write_run_dir(tmp_path, "CartPole-v1", "constant", 0, [1.0, 2.0])
    row = metrics.metrics_table(load.load_runs(tmp_path).runs).iloc[0]
    assert np.isnan(row["eval_mean"]) and np.isnan(row["eval_last"])
    assert metrics.evaluation_metrics(None) == {"eval_mean": None, "eval_last": None}


def test_evaluation_metrics_average_each_evaluation_then_over_them_in_order_of_timestep() -> None:
    # rows out of order: the evaluation at step 100 returns 1 and 3 (mean 2), at 200 returns 5, 6 and 10 (mean 7)
    evaluations = pd.DataFrame(
        {"timestep": [200, 100, 200, 100, 200], "episode": [0, 0, 1, 1, 2], "return": [5.0, 1.0, 6.0, 3.0, 10.0]}
    ).assign(length=10)
    assert metrics.evaluation_metrics(evaluations) == {"eval_mean": 4.5, "eval_last": 7.0}
