"""Table 1 beside the paper's: rows metric x schedule, columns tasks (rendered by ``render``).

Each cell holds our mean over seeds, its 95% bootstrap interval and n, and the paper's value for
the paper column that the metric reads. The best schedule per metric and task is marked (``best``,
bold when rendered), as in the paper (ties: all of them), and so is the paper's best.

``read_table1_csv`` and ``reference_check`` compare a rerun's means with the intervals of a
committed ``table1.csv`` (``clipdecay report --reference``).
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from clipdecay.analysis.claims import PAPER_SCHEDULES
from clipdecay.analysis.metrics import METRICS, metric

PAPER_TABLE_RESOURCE = "paper_table1.csv"
PAPER_SOURCE = (
    'Farsang and Szegletes (2021), "Decaying Clipping Range in Proximal Policy Optimization", Table 1 '
    "(one run per task and schedule)"
)
PAPER_TASKS: tuple[str, ...] = (
    "CartPole-v1",
    "Pendulum-v0",
    "Acrobot-v1",
    "HopperBulletEnv-v0",
    "Walker2DBulletEnv-v0",
    "HalfCheetahBulletEnv-v0",
)
CELL_COLUMNS: tuple[str, ...] = (
    "group",
    "metric",
    "schedule",
    "env_id",
    "mean",
    "std",
    "ci_low",
    "ci_high",
    "n",
    "paper_metric",
    "paper_value",
    "best",
    "paper_best",
)


def paper_table1() -> pd.DataFrame:
    """The paper's Table 1 (shipped as ``clipdecay/data/paper_table1.csv``) in long form:
    ``paper_metric, schedule, env_id, paper_value``."""
    with resources.files("clipdecay").joinpath("data", PAPER_TABLE_RESOURCE).open() as handle:
        wide = pd.read_csv(handle, comment="#")
    long = wide.melt(id_vars=["metric", "schedule"], var_name="env_id", value_name="paper_value")
    return long.rename(columns={"metric": "paper_metric"})


def task_order(tasks: Sequence[str]) -> list[str]:
    """The paper's task order, then any other task alphabetically.

    :param tasks: task ids present.
    """
    present = set(tasks)
    return [task for task in PAPER_TASKS if task in present] + sorted(present - set(PAPER_TASKS))


def schedule_order(schedules: Sequence[str]) -> list[str]:
    """constant, linear, exponential, then any other schedule alphabetically.

    :param schedules: schedule names present.
    """
    present = set(schedules)
    return [name for name in PAPER_SCHEDULES if name in present] + sorted(present - set(PAPER_SCHEDULES))


def _mark_best(frame: pd.DataFrame, value: str, by: list[str]) -> pd.Series:
    best = frame.groupby(by)[value].transform("max")
    return pd.Series(np.isclose(frame[value], best, rtol=1e-12, atol=1e-9) & frame[value].notna(), index=frame.index)


def table1_cells(summary: pd.DataFrame, paper: pd.DataFrame | None = None) -> pd.DataFrame:
    """Table 1 of one group as rows of ``CELL_COLUMNS``: our summary joined with the paper's value
    of the column each metric reads; ``best`` and ``paper_best`` mark the bold cells.

    :param summary: ``comparisons.summarize`` rows of one group.
    :param paper: the paper's table in long form (``paper_table1()`` when None).
    """
    paper = paper_table1() if paper is None else paper
    cells = summary.copy()
    cells["paper_metric"] = [metric(name).paper_metric for name in cells["metric"]]
    cells = cells.merge(paper, on=["paper_metric", "schedule", "env_id"], how="left")
    cells["best"] = _mark_best(cells, "mean", ["metric", "env_id"])
    paper_best = paper.assign(paper_best=_mark_best(paper, "paper_value", ["paper_metric", "env_id"]))
    cells = cells.merge(
        paper_best[["paper_metric", "schedule", "env_id", "paper_best"]],
        on=["paper_metric", "schedule", "env_id"],
        how="left",
    )
    cells["paper_best"] = cells["paper_best"].astype("boolean").fillna(False).astype(bool)
    metric_rank = {m.name: i for i, m in enumerate(METRICS)}
    schedules = schedule_order(cells["schedule"].unique())
    tasks = task_order(cells["env_id"].unique())
    cells = cells.sort_values(
        ["metric", "schedule", "env_id"],
        key=lambda column: column.map(
            {
                "metric": metric_rank,
                "schedule": {s: i for i, s in enumerate(schedules)},
                "env_id": {t: i for i, t in enumerate(tasks)},
            }[column.name]
        ),
    )
    return cells[list(CELL_COLUMNS)].reset_index(drop=True)


# --- checking a rerun against a reference table1.csv ---------------------------------------------

REFERENCE_COLUMNS: tuple[str, ...] = ("group", "metric", "schedule", "env_id", "mean", "ci_low", "ci_high", "n")
REFERENCE_CHECK_COLUMNS: tuple[str, ...] = (
    "group",
    "reference_group",
    "metric",
    "env_id",
    "schedule",
    "mean",
    "n",
    "reference_mean",
    "reference_ci_low",
    "reference_ci_high",
    "reference_n",
    "status",
    "outside_by",
)
INSIDE, ABOVE, BELOW = "inside", "above", "below"
NO_REFERENCE_INTERVAL, NOT_IN_REFERENCE = "no interval", "not in reference"


def read_table1_csv(path: Path) -> pd.DataFrame:
    """A ``table1.csv`` written by ``clipdecay report`` (one row per group, metric, schedule and
    task, with ``mean, ci_low, ci_high, n``), checked.

    :param path: the CSV file.
    :raises ValueError: the file is missing or unreadable, not a CSV, lacks one of
        ``REFERENCE_COLUMNS``, has no rows, names an unknown metric or has a non-numeric value in
        ``mean, ci_low, ci_high, n``; the message is one line.
    """
    try:
        frame = pd.read_csv(path)
    except FileNotFoundError:
        raise ValueError("no such file") from None
    except OSError as err:
        raise ValueError(f"cannot be read ({err.strerror or type(err).__name__})") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ValueError(f"not a table1.csv ({_first_line(err)})") from None
    missing = [column for column in REFERENCE_COLUMNS if column not in frame.columns]
    if missing:
        raise ValueError(f"not a table1.csv of clipdecay report: no column {', '.join(missing)}")
    if frame.empty:
        raise ValueError("not a table1.csv of clipdecay report: no cells")
    unknown = sorted(set(frame["metric"].astype(str)) - {m.name for m in METRICS})
    if unknown:
        raise ValueError(f"not a table1.csv of clipdecay report: unknown metric {', '.join(unknown)}")
    for column in ("mean", "ci_low", "ci_high", "n"):
        try:
            frame[column] = pd.to_numeric(frame[column])
        except (ValueError, TypeError):
            raise ValueError(f"not a table1.csv of clipdecay report: column {column} is not numeric") from None
    return frame[list(REFERENCE_COLUMNS)]


def _first_line(err: Exception) -> str:
    lines = str(err).strip().splitlines()
    return f"{type(err).__name__}: {lines[0] if lines else ''}"


def matching_reference_group(group: str, reference_groups: Sequence[str]) -> str | None:
    """The reference's group to compare our group with: the same ``suite/engine``, else the same
    suite on the sb3 engine (the reference engine), else the same suite on the alphabetically first
    engine; None when the reference lacks the suite.

    :param group: our group, ``suite/engine``.
    :param reference_groups: the groups of the reference table.
    """
    if group in reference_groups:
        return group
    suite = group.split("/")[0]
    same_suite = sorted(g for g in set(reference_groups) if g.split("/")[0] == suite)
    if f"{suite}/sb3" in same_suite:
        return f"{suite}/sb3"
    return same_suite[0] if same_suite else None


def reference_check(cells: pd.DataFrame, reference: pd.DataFrame) -> pd.DataFrame:
    """Cell by cell, whether our mean lies inside the reference's interval of the same suite, task,
    schedule and metric (``matching_reference_group``), and how far outside when not.

    ``status``: ``inside`` (ci_low <= mean <= ci_high, closed), ``above`` or ``below`` (then
    ``outside_by`` is mean - ci_high > 0 or mean - ci_low < 0), ``no interval`` (the reference cell
    had fewer than 2 seeds) or ``not in reference``. ``outside_by`` is 0 inside, NaN otherwise.

    :param cells: our ``table1_cells`` rows (any number of groups).
    :param reference: a reference table (``read_table1_csv``).
    :returns: one row per cell of ours, in its order, with ``REFERENCE_CHECK_COLUMNS``.
    """
    reference_groups = list(dict.fromkeys(reference["group"]))
    lookup = {(row["group"], row["metric"], row["schedule"], row["env_id"]): row for _, row in reference.iterrows()}
    rows = []
    for _, cell in cells.iterrows():
        matched = matching_reference_group(cell["group"], reference_groups)
        theirs = lookup.get((matched, cell["metric"], cell["schedule"], cell["env_id"]))
        mean = float(cell["mean"])
        row = {
            "group": cell["group"],
            "reference_group": matched if theirs is not None else None,
            "metric": cell["metric"],
            "env_id": cell["env_id"],
            "schedule": cell["schedule"],
            "mean": mean,
            "n": int(cell["n"]),
            "reference_mean": np.nan,
            "reference_ci_low": np.nan,
            "reference_ci_high": np.nan,
            "reference_n": pd.NA,
            "status": NOT_IN_REFERENCE,
            "outside_by": np.nan,
        }
        if theirs is not None:
            low, high = float(theirs["ci_low"]), float(theirs["ci_high"])
            row.update(
                reference_mean=float(theirs["mean"]),
                reference_ci_low=low,
                reference_ci_high=high,
                reference_n=int(theirs["n"]),
            )
            if np.isnan(low) or np.isnan(high):
                row["status"] = NO_REFERENCE_INTERVAL
            elif mean > high:
                row.update(status=ABOVE, outside_by=mean - high)
            elif mean < low:
                row.update(status=BELOW, outside_by=mean - low)
            else:
                row.update(status=INSIDE, outside_by=0.0)
        rows.append(row)
    return pd.DataFrame(rows, columns=list(REFERENCE_CHECK_COLUMNS)).astype({"reference_n": "Int64"})
