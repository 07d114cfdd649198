"""Figures (matplotlib, drawn and saved with the Agg canvas), one color per schedule in every figure.

* ``learning_curves_figure``: per task, the last-100 mean return against env steps on a common
  grid, mean over seeds with a 95% bootstrap band (the paper's Fig. 3). A run summarized per update
  (``episodes_by_update.csv``) contributes its last-100 value at the latest update at or before each
  grid point: a step function at update resolution (``Run.last100_at``).
* ``clipping_figure``: per task, clip fraction and clip range against the fraction of training
  done (the paper's Fig. 2); only runs with ``updates.csv``.
* ``iqm_figure`` and ``improvement_figure``: the interval estimates of the IQM and of the
  probability of improvement (``comparisons.aggregate_estimates``), drawn as rliable draws them: a
  bar per interval, a tick at the point estimate.
* ``authors_figure``: one task, one panel per schedule: our mean last-100 curve with its band and
  the paper authors' single run on top.
* ``stability_figure``: the confirmatory round's estimate and interval of each hypothesis on the first
  n fresh seeds, beside the exploratory draw's (``confirmatory.stability_table``).

``save_figure`` writes PNG and SVG. Figures are ``matplotlib.figure.Figure`` objects bound to the Agg
canvas, so no GUI backend is touched and importing this module changes no global backend.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from clipdecay.analysis.confirmatory import NOT_TESTED
from clipdecay.analysis.metrics import metric
from clipdecay.analysis.runs import Run
from clipdecay.analysis.stats import columnwise_mean_ci
from clipdecay.analysis.table import schedule_order, task_order

SCHEDULE_COLORS: dict[str, str] = {  # Okabe-Ito, readable by color-blind readers
    "constant": "#0072B2",
    "linear": "#E69F00",
    "exponential": "#009E73",
    "unknown": "#7F7F7F",
}
# the rest of Okabe-Ito, then matplotlib's tab10 colors that differ from those; cycled beyond twelve
_EXTRA_COLORS = (
    "#CC79A7", "#D55E00", "#56B4E9", "#F0E442", "#000000",
    "#9467BD", "#8C564B", "#BCBD22", "#17BECF", "#D62728", "#2CA02C", "#E377C2",
)  # fmt: skip
GRID_POINTS = 100
FIGURE_FORMATS: tuple[str, ...] = ("png", "svg")


def schedule_colors(schedules: Iterable[str]) -> dict[str, str]:
    """A color per schedule of one figure: fixed for the paper's three, and for any other names the
    next unused colors in ``schedule_order``, so no two of a figure share one (up to twelve others).

    :param schedules: the schedule names the figure shows (of the whole group, so that its figures agree).
    """
    ordered = schedule_order(set(schedules))
    others = [name for name in ordered if name not in SCHEDULE_COLORS]
    colors = {name: _EXTRA_COLORS[i % len(_EXTRA_COLORS)] for i, name in enumerate(others)}
    return {name: SCHEDULE_COLORS.get(name) or colors[name] for name in ordered}


def _agg_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _band(ax: Axes, x: np.ndarray, matrix: np.ndarray, schedule: str, color: str) -> None:
    mean, low, high = columnwise_mean_ci(matrix)
    ax.plot(x, mean, color=color, label=f"{schedule} (n={matrix.shape[0]})", linewidth=1.6)
    if not np.isnan(low).all():
        ax.fill_between(x, low, high, color=color, alpha=0.2, linewidth=0)


def _last100_curve(run: Run, grid: np.ndarray) -> np.ndarray:
    return run.last100_at(grid)  # a step function at update resolution for a summarized run


def _mean_curve(ax: Axes, runs: Sequence[Run], grid: np.ndarray, schedule: str, color: str) -> None:
    """The mean last-100 curve of ``runs`` with its 95% band, where every run has finished an episode."""
    matrix = np.stack([_last100_curve(run, grid) for run in runs])
    drawn = ~np.isnan(matrix).any(axis=0)
    if drawn.any():
        _band(ax, grid[drawn], matrix[:, drawn], schedule, color)


def _label_curve_axes(ax: Axes, title: str) -> None:
    ax.set_title(title)
    ax.set_xlabel("env steps")
    ax.set_ylabel("mean return, last 100 episodes")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")


def learning_curves_figure(runs: Sequence[Run], title: str, points: int = GRID_POINTS) -> Figure:
    """Mean over seeds of the last-100 return curve per task and schedule, with a 95% band.

    Each run's curve is read at ``points`` evenly spaced step counts up to the task's largest
    budget (``Run.last100_at``; for a run summarized per update, the value of its latest update at or
    before each point, a step function); grid points where some run of a schedule has no finished
    episode yet (or, summarized, no update yet) are not drawn.

    :param runs: runs of one group.
    :param title: the figure title.
    :param points: grid points per curve.
    """
    tasks = task_order({run.env_id for run in runs})
    colors = schedule_colors(run.schedule for run in runs)
    columns = min(len(tasks), 3)
    rows = int(np.ceil(len(tasks) / columns))
    fig = _agg_figure(4.2 * columns, 3.2 * rows)
    axes = fig.subplots(rows, columns, squeeze=False)
    for ax, task in zip(axes.flat, tasks, strict=False):
        task_runs = [run for run in runs if run.env_id == task]
        grid = np.linspace(0, max(run.total_timesteps for run in task_runs), points + 1)[1:]
        for schedule in schedule_order({run.schedule for run in task_runs}):
            _mean_curve(ax, [run for run in task_runs if run.schedule == schedule], grid, schedule, colors[schedule])
        _label_curve_axes(ax, task)
    for ax in list(axes.flat)[len(tasks) :]:
        ax.set_visible(False)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


AUTHORS_LINESTYLES = ("--", ":", "-.")  # one per authors' run of a schedule, should there be several


def authors_figure(runs: Sequence[Run], authors: Sequence[Run], title: str, points: int = GRID_POINTS) -> Figure:
    """One task, one panel per schedule: our mean last-100 curve over seeds with its 95% band (as
    in ``learning_curves_figure``), and each of the authors' runs of that schedule on top (black,
    dashed; a second run of the same schedule dotted), against env steps on a common grid up to the
    largest budget of either. Our runs summarized per update are step functions there, as in
    ``learning_curves_figure``.

    :param runs: our runs of one task (one group).
    :param authors: the authors' runs of the same task.
    :param title: the figure title.
    :param points: grid points per curve.
    """
    schedules = schedule_order({run.schedule for run in [*runs, *authors]})
    colors = schedule_colors(schedules)
    grid = np.linspace(0, max(run.total_timesteps for run in [*runs, *authors]), points + 1)[1:]
    fig = _agg_figure(4.2 * len(schedules), 3.4)
    axes = fig.subplots(1, len(schedules), squeeze=False, sharey=True)
    for ax, schedule in zip(axes.flat, schedules, strict=True):
        ours = [run for run in runs if run.schedule == schedule]
        if ours:
            _mean_curve(ax, ours, grid, schedule, colors[schedule])
        theirs = [run for run in authors if run.schedule == schedule]
        for run, linestyle in zip(theirs, itertools.cycle(AUTHORS_LINESTYLES), strict=False):
            curve = _last100_curve(run, grid)
            drawn = ~np.isnan(curve)
            ax.plot(grid[drawn], curve[drawn], color="black", linestyle=linestyle, label=f"authors {run.path.name}")
        _label_curve_axes(ax, schedule)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def clipping_figure(runs: Sequence[Run], title: str, points: int = GRID_POINTS) -> Figure | None:
    """Clip fraction (top row) and clip range (bottom row) against the fraction of training done,
    per task and schedule, mean over seeds with a 95% band; None when no run has ``updates.csv``.

    :param runs: runs of one group.
    :param title: the figure title.
    :param points: grid points per curve.
    """
    with_updates = [run for run in runs if run.updates is not None and not run.updates.empty]
    if not with_updates:
        return None
    tasks = task_order({run.env_id for run in with_updates})
    colors = schedule_colors(run.schedule for run in with_updates)
    fig = _agg_figure(4.2 * len(tasks), 6.4)
    axes = fig.subplots(2, len(tasks), squeeze=False)
    grid = np.linspace(0, 1, points + 1)
    for column, task in enumerate(tasks):
        task_runs = [run for run in with_updates if run.env_id == task]
        for row, quantity in enumerate(("clip_fraction", "clip_range")):
            ax = axes[row, column]
            for schedule in schedule_order({run.schedule for run in task_runs}):
                curves = []
                for run in task_runs:
                    if run.schedule != schedule:
                        continue
                    done = run.updates["timestep"].to_numpy(dtype=float) / run.total_timesteps
                    curves.append(
                        np.interp(grid, done, run.updates[quantity].to_numpy(dtype=float), left=np.nan, right=np.nan)
                    )
                matrix = np.stack(curves)
                drawn = ~np.isnan(matrix).any(axis=0)
                if drawn.any():
                    _band(ax, grid[drawn], matrix[:, drawn], schedule, colors[schedule])
            ax.set_title(f"{task}: {quantity.replace('_', ' ')}")
            ax.set_xlabel("fraction of training done")
            ax.set_ylabel(quantity.replace("_", " "))
            ax.grid(alpha=0.3)
            ax.legend(fontsize="small")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _interval_rows(
    ax: Axes, estimates: Sequence[float], lows: Sequence[float], highs: Sequence[float], colors: Sequence[str]
) -> None:
    """One row per estimate, the first on top: its interval as a bar, its point estimate as a black tick."""
    height = 0.6
    for row, (estimate, low, high, color) in enumerate(zip(estimates, lows, highs, colors, strict=True)):
        ax.barh(row, high - low, height=height, left=low, color=color, alpha=0.75)
        ax.vlines(estimate, row - height / 2, row + height / 2, color="k", alpha=0.6, linewidth=1.5)
    ax.set_ylim(len(estimates) - 0.5, -0.5)
    ax.set_yticks(range(len(estimates)))
    ax.set_xlim(0, 1)
    ax.grid(axis="x", alpha=0.3)
    ax.set_axisbelow(True)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)


def iqm_figure(aggregates: pd.DataFrame, title: str) -> Figure | None:
    """Interval estimates of the IQM of normalized scores: one panel per metric, one row per
    schedule with its 95% stratified bootstrap interval (bar) and point estimate (tick).

    :param aggregates: ``comparisons.aggregate_estimates`` rows of one group (all metrics).
    :param title: the figure title.
    """
    iqm = aggregates[aggregates["statistic"] == "iqm"]
    schedules = schedule_order(iqm["schedule"].unique())
    metric_names = [
        name for name in dict.fromkeys(iqm["metric"]) if set(iqm[iqm["metric"] == name]["schedule"]) == set(schedules)
    ]
    if not metric_names or not schedules:
        return None
    colors = schedule_colors(schedules)
    fig = _agg_figure(3.0 * len(metric_names) + 1.0, 0.45 * len(schedules) + 1.4)
    axes = fig.subplots(1, len(metric_names), squeeze=False, sharey=True)
    for ax, name in zip(axes.flat, metric_names, strict=True):
        rows = iqm[iqm["metric"] == name].set_index("schedule").loc[schedules]
        _interval_rows(ax, rows["estimate"], rows["ci_low"], rows["ci_high"], [colors[s] for s in schedules])
        ax.set_xticks([0.0, 0.5, 1.0])
        ax.set_title(metric(name).label.replace(": ", ":\n"), fontsize="medium")
    axes.flat[0].set_yticklabels(schedules)
    fig.supxlabel("IQM of min-max normalized score", fontsize="medium")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def improvement_figure(aggregates: pd.DataFrame, title: str) -> Figure | None:
    """Probability of improvement, one panel per metric: per schedule X its P(X > constant) with the
    95% stratified bootstrap interval (bar) and point estimate (tick); X on the left, the schedule it
    is compared with on the right, 0.5 (no difference) dotted.

    :param aggregates: ``comparisons.aggregate_estimates`` rows of one group (all metrics).
    :param title: the figure title.
    """
    poi = aggregates[aggregates["statistic"] == "probability_of_improvement"]
    metric_names = list(dict.fromkeys(poi["metric"]))
    colors = schedule_colors(aggregates["schedule"])  # the IQM figure's schedules: the same colors
    if not metric_names:
        return None
    pairs = max(len(poi[poi["metric"] == name]) for name in metric_names)
    fig = _agg_figure(6.0, (0.45 * pairs + 1.0) * len(metric_names))
    axes = fig.subplots(len(metric_names), 1, squeeze=False)
    for ax, name in zip(axes.flat, metric_names, strict=True):
        rows = poi[poi["metric"] == name]
        rows = rows.set_index("schedule").loc[schedule_order(rows["schedule"].unique())].reset_index()
        _interval_rows(ax, rows["estimate"], rows["ci_low"], rows["ci_high"], [colors[s] for s in rows["schedule"]])
        ax.set_yticklabels(rows["schedule"])
        versus = ax.twinx()
        versus.set_ylim(ax.get_ylim())
        versus.set_yticks(range(len(rows)), labels=rows["versus"])
        versus.spines["top"].set_visible(False)
        ax.set_xticks([0.0, 0.25, 0.5, 0.75, 1.0])
        ax.axvline(0.5, color="k", linewidth=0.8, linestyle=":")
        ax.set_title(metric(name).label, fontsize="small")
        ax.tick_params(labelsize="small")
        versus.tick_params(labelsize="small")
    axes.flat[-1].set_xlabel("P(X > Y)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _panel_title(row: pd.Series) -> str:
    versus = row["versus"] if isinstance(row["versus"], str) else f"{row['value']:g}"
    return f"{row['id']} {row['env'].split('-')[0]} {row['suite']}\n{row['schedule']} vs {versus}, {row['reading']}"


def stability_figure(table: pd.DataFrame, columns: int = 6) -> Figure:
    """The confirmatory round's verdict stability (``confirmatory.stability_table``), one small panel per
    hypothesis.

    Each panel shows the exploratory estimate (grey, left) and the confirmatory estimates at each n
    (blue), with their 95% intervals, and 0 as a dashed line; the arrow in the title is the tested side.

    :param table: ``stability_table``'s result.
    :param columns: panels per row (at most one per hypothesis).
    """
    ids = list(dict.fromkeys(table["id"]))
    columns = max(1, min(columns, len(ids)))
    rows = math.ceil(len(ids) / columns)
    fig = _agg_figure(2.3 * columns, 2.0 * rows)
    width, height = fig.get_size_inches()  # margins in inches: room for the shared axis labels
    fig.subplots_adjust(
        left=0.75 / width, right=0.99, bottom=0.7 / height, top=1 - 0.5 / height, wspace=0.35, hspace=0.75
    )
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    for ax, hypothesis_id in zip(axes, ids, strict=False):
        panel = table[table["id"] == hypothesis_id].reset_index(drop=True)
        positions = np.arange(len(panel))
        for draw, color in (("exploratory", "0.55"), ("confirmatory", "tab:blue")):
            points = panel[(panel["draw"] == draw) & panel["estimate"].notna()]
            ax.errorbar(
                positions[points.index],
                points["estimate"].to_numpy(),
                yerr=[
                    (points["estimate"] - points["ci_low"]).to_numpy(),
                    (points["ci_high"] - points["estimate"]).to_numpy(),
                ],
                fmt="o",
                color=color,
                markersize=3,
                capsize=2,
                linewidth=1,
            )
        ax.axhline(0, color="black", linestyle="--", linewidth=0.7)
        if panel["estimate"].isna().all():
            ax.text(0.5, 0.5, NOT_TESTED, transform=ax.transAxes, ha="center", va="center", fontsize=7)
        ax.set_xticks(
            positions,
            ["expl." if d == "exploratory" else str(s) for d, s in zip(panel["draw"], panel["size"], strict=True)],
        )
        arrow = "↑" if panel["direction"].iloc[0] == "greater" else "↓"
        ax.set_title(f"{_panel_title(panel.iloc[0])} {arrow}", fontsize=7)
        ax.tick_params(labelsize=6)
    for ax in axes[len(ids) :]:
        ax.set_axis_off()
    fig.supxlabel("seeds per arm (first n fresh seeds; expl. = exploratory draw)", fontsize=8)
    fig.supylabel("estimate with 95% interval", fontsize=8)
    return fig


def save_figure(fig: Figure, directory: Path, stem: str) -> dict[str, Path]:
    """Write ``fig`` as ``<stem>.png`` and ``<stem>.svg`` in ``directory``.

    :param fig: the figure.
    :param directory: the output folder (created if missing).
    :param stem: the file name without extension.
    :returns: the written paths by format.
    """
    directory.mkdir(parents=True, exist_ok=True)
    written = {}
    with matplotlib.rc_context({"svg.hashsalt": "clipdecay", "svg.fonttype": "none"}):
        for extension in FIGURE_FORMATS:
            path = directory / f"{stem}.{extension}"
            metadata = {"Date": None} if extension == "svg" else {}
            fig.savefig(path, dpi=110, bbox_inches="tight", metadata=metadata)
            written[extension] = path
    return written
