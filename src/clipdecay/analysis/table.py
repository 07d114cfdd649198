"""Table 1 beside the paper's: rows metric x schedule, columns tasks (Markdown, LaTeX, HTML, CSV).

Each cell holds our mean over seeds, its 95% bootstrap interval and n, and the paper's value for
the paper column that the metric reads. The best schedule per metric and task is bold, as in the
paper (ties: all of them), and so is the paper's best.
"""

from __future__ import annotations

import html
from collections.abc import Callable, Sequence
from importlib import resources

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

    :param summary: ``stats.summarize`` rows of one group.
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


def _ours_text(cell: pd.Series) -> str:
    interval = "" if np.isnan(cell["ci_low"]) else f" [{cell['ci_low']:.1f}, {cell['ci_high']:.1f}]"
    return f"{cell['mean']:.1f}{interval} n={int(cell['n'])}"


def _paper_text(cell: pd.Series) -> str:
    return "—" if pd.isna(cell["paper_value"]) else f"{cell['paper_value']:.2f}"


def _rendered_rows(
    cells: pd.DataFrame, render_cell: Callable[[str, str, str, pd.Series], str], empty: str
) -> tuple[list[str], list[tuple[str, str, list[str]]]]:
    """The tasks, and per Table 1 row its reading label, schedule and one rendered entry per task.

    :param cells: ``table1_cells`` rows of one group.
    :param render_cell: ``(our mean, its interval and n, the paper's value, cell) -> entry``, the
        three texts plain; the format adds its markup (bold where ``cell["best"]`` or
        ``cell["paper_best"]``) and escaping.
    :param empty: the entry of a task without a cell in that row.
    """
    tasks = task_order(cells["env_id"].unique())
    lookup = {(c["metric"], c["schedule"], c["env_id"]): c for _, c in cells.iterrows()}
    rows = []
    for name, schedule in dict.fromkeys(zip(cells["metric"], cells["schedule"], strict=True)):
        entries = []
        for task in tasks:
            cell = lookup.get((name, schedule, task))
            if cell is None:
                entries.append(empty)
                continue
            mean = f"{cell['mean']:.1f}"
            entries.append(render_cell(mean, _ours_text(cell)[len(mean) :], _paper_text(cell), cell))
        rows.append((metric(name).label, schedule, entries))
    return tasks, rows


def table1_markdown(cells: pd.DataFrame) -> str:
    """Table 1 as a Markdown table: ``ours [CI] n=k · paper value``, bold where best.

    :param cells: ``table1_cells`` rows of one group.
    """

    def render(mean: str, rest: str, paper: str, cell: pd.Series) -> str:
        mean = f"**{mean}**" if cell["best"] else mean
        paper = f"**{paper}**" if cell["paper_best"] else paper
        return f"{mean}{rest} · paper {paper}"

    tasks, rows = _rendered_rows(cells, render, "")
    lines = ["| reading | schedule | " + " | ".join(tasks) + " |", "|---|---|" + "---|" * len(tasks)]
    lines += [f"| {label} | {schedule} | " + " | ".join(entries) + " |" for label, schedule, entries in rows]
    return "\n".join(lines) + "\n"


def _tex(text: str) -> str:
    replacements = {
        "\\": r"\textbackslash{}",
        "&": r"\&",
        "%": r"\%",
        "$": r"\$",
        "#": r"\#",
        "_": r"\_",
        "{": r"\{",
        "}": r"\}",
        "~": r"\textasciitilde{}",
        "^": r"\textasciicircum{}",
    }
    return "".join(replacements.get(char, char) for char in text)


def table1_latex(cells: pd.DataFrame, caption: str) -> str:
    """Table 1 as a LaTeX ``table`` (booktabs-free ``tabular``): ours, interval and n over the
    paper's value in each cell, ``\\textbf`` where best.

    :param cells: ``table1_cells`` rows of one group.
    :param caption: the table caption (escaped here).
    """

    def render(mean: str, rest: str, paper: str, cell: pd.Series) -> str:
        mean = rf"\textbf{{{mean}}}" if cell["best"] else mean
        paper = paper.replace("—", "--")
        paper = rf"\textbf{{{paper}}}" if cell["paper_best"] else paper
        return rf"\shortstack{{{mean}{_tex(rest)}\\ paper {paper}}}"

    tasks, rows = _rendered_rows(cells, render, "")
    lines = [
        r"\begin{table*}[!tb]",
        r"\centering",
        rf"\caption{{{_tex(caption)}}}",
        r"\begin{tabular}{|l|l|" + "c|" * len(tasks) + "}",
        r"\hline",
        r"\textbf{Reading} & \textbf{Schedule} & " + " & ".join(rf"\textbf{{{_tex(t)}}}" for t in tasks) + r" \\",
        r"\hline",
    ]
    lines += [
        f"{_tex(label)} & {_tex(schedule)} & " + " & ".join(entries) + r" \\ \hline"
        for label, schedule, entries in rows
    ]
    lines += [r"\end{tabular}", r"\end{table*}"]
    return "\n".join(lines) + "\n"


def table1_html(cells: pd.DataFrame) -> str:
    """Table 1 as an HTML ``<table class="table1">``, ``<b>`` where best.

    :param cells: ``table1_cells`` rows of one group.
    """

    def render(mean: str, rest: str, paper: str, cell: pd.Series) -> str:
        mean = f"<b>{mean}</b>" if cell["best"] else mean
        paper = f"<b>{html.escape(paper)}</b>" if cell["paper_best"] else html.escape(paper)
        return f'<td>{mean}{html.escape(rest)}<br><span class="paper">paper {paper}</span></td>'

    tasks, rows = _rendered_rows(cells, render, "<td></td>")
    head = "".join(f"<th>{html.escape(t)}</th>" for t in tasks)
    body = [
        f"<tr><th>{html.escape(label)}</th><th>{html.escape(schedule)}</th>{''.join(entries)}</tr>"
        for label, schedule, entries in rows
    ]
    return (
        f'<table class="table1"><thead><tr><th>reading</th><th>schedule</th>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table>"
    )
