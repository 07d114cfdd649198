"""clipdecay.analysis.table: the paper's Table 1, our cells beside it, and the check against a reference."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis_inputs import pendulum_summary
from clipdecay.analysis import table


def test_paper_table_ships_with_its_source() -> None:
    paper = table.paper_table1()
    assert len(paper) == 36
    assert (
        paper.set_index(["paper_metric", "schedule", "env_id"]).loc[
            ("all_training", "linear", "CartPole-v1"), "paper_value"
        ]
        == 435.10
    )
    text = (Path(table.__file__).parent.parent / "data" / table.PAPER_TABLE_RESOURCE).read_text()
    assert "Farsang" in text and "Table 1" in text


def test_table1_marks_the_best_schedule_per_column_and_the_papers_best() -> None:
    cells = table.table1_cells(pendulum_summary()).set_index("schedule")
    assert cells["best"].to_dict() == {"constant": False, "linear": True, "exponential": False}
    assert cells["paper_best"].to_dict() == {"constant": False, "linear": False, "exponential": True}
    assert cells.loc["exponential", "paper_value"] == -170.76


def _table1_row(group: str, schedule: str, mean: float, low: float, high: float, n: int = 5) -> dict:
    cell = {"group": group, "metric": "last100", "schedule": schedule, "env_id": "Acrobot-v1"}
    return {**cell, "mean": mean, "ci_low": low, "ci_high": high, "n": n}


@pytest.mark.parametrize(
    ("mean", "low", "high", "status", "outside_by"),
    [
        (-80.0, -82.0, -78.0, table.INSIDE, 0.0),
        (-82.0, -82.0, -78.0, table.INSIDE, 0.0),  # the interval is closed
        (-75.0, -82.0, -78.0, table.ABOVE, 3.0),
        (-90.0, -82.0, -78.0, table.BELOW, -8.0),
        (-80.0, math.nan, math.nan, table.NO_REFERENCE_INTERVAL, math.nan),  # a one-seed reference cell
    ],
)
def test_reference_check_per_cell(mean, low, high, status, outside_by) -> None:
    ours = pd.DataFrame([_table1_row("paper/sb3", "linear", mean, mean - 1, mean + 1)])
    reference = pd.DataFrame([_table1_row("paper/sb3", "linear", -80.0, low, high)])
    row = table.reference_check(ours, reference).iloc[0]
    assert row["status"] == status and row["reference_group"] == "paper/sb3"
    np.testing.assert_allclose(row["outside_by"], outside_by, equal_nan=True)


def test_reference_check_marks_cells_the_reference_lacks() -> None:
    ours = pd.DataFrame(
        [_table1_row("paper/jax", "linear", -80.0, -81.0, -79.0), _table1_row("quick/sb3", "linear", 1.0, 0.0, 2.0)]
    )
    reference = pd.DataFrame([_table1_row("paper/sb3", "constant", -80.0, -82.0, -78.0)])
    check = table.reference_check(ours, reference)
    assert check["status"].tolist() == [table.NOT_IN_REFERENCE] * 2 and check["reference_group"].isna().all()


@pytest.mark.parametrize(
    ("group", "reference_groups", "expected"),
    [
        ("paper/jax", ["paper/jax", "paper/sb3"], "paper/jax"),  # the same suite and engine
        ("paper/jax", ["paper-modern/sb3", "paper/sb3"], "paper/sb3"),  # else the reference engine
        ("paper/jax", ["paper/torch", "paper/cuda"], "paper/cuda"),  # else the first engine by name
        ("quick/sb3", ["paper/sb3"], None),
    ],
)
def test_matching_reference_group(group, reference_groups, expected) -> None:
    assert table.matching_reference_group(group, reference_groups) == expected


PAPER_STYLE_TABLE = "metric,schedule,CartPole-v1\nall_training,constant,419.85\n"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (PAPER_STYLE_TABLE, "not a table1.csv of clipdecay report: no column group, env_id, mean, ci_low, ci_high, n"),
        ("", "not a table1.csv (EmptyDataError"),
        (b"\x89PNG\r\n\x1a\n\x00\xff\xfe", "not a table1.csv ("),
        ("group,metric,schedule,env_id,mean,ci_low,ci_high,n\n", "no cells"),
        ("group,metric,schedule,env_id,mean,ci_low,ci_high,n\ng,best,linear,A,1,0,2,3\n", "unknown metric best"),
        ("group,metric,schedule,env_id,mean,ci_low,ci_high,n\ng,last100,linear,A,1,low,2,3\n", "ci_low is not numeric"),
        (None, "no such file"),
    ],
)
def test_read_table1_csv_refuses_what_is_not_a_table1(tmp_path: Path, content, message) -> None:
    path = tmp_path / "table1.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(ValueError, match=re.escape(message)) as caught:
        table.read_table1_csv(path)
    assert len(str(caught.value).splitlines()) == 1
