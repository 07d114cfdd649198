"""``clipdecay report``: Table 1 beside the paper, verdicts on its claims, figures, report.html.

``build_report`` loads every run under a folder, groups them by ``suite/engine`` (one Table 1 and
one set of figures per group), compares groups when there are several, and writes:

* ``md``:   ``table.md``  (every table, the verdicts, links to the figures, the exclusions)
* ``html``: ``report.html`` (self-contained: figures embedded as base64 PNG, no server needed)
* ``csv``:  ``table1.csv``, ``verdicts.csv``, ``aggregates.csv``, ``normalization_bounds.csv``,
  ``runs.csv``, ``excluded.csv`` and, with several groups, ``differences.csv``
* ``tex``:  ``table1.tex`` (one LaTeX table per group)

Figures (PNG and SVG) always go to ``figures/``.
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from clipdecay.analysis import figures
from clipdecay.analysis.claims import PAPER_CLAIMS, VERDICT_COLUMNS, improvement_claims, judge_claims
from clipdecay.analysis.load import LoadedRuns, Run, load_runs
from clipdecay.analysis.metrics import METRIC_NAMES, METRICS, metrics_table
from clipdecay.analysis.stats import (
    AGGREGATE_COLUMNS,
    AGGREGATE_REPS,
    BASELINE,
    BOOTSTRAP_REPS,
    BOUND_COLUMNS,
    CONFIDENCE,
    DEFAULT_SEED,
    aggregate_estimates,
    group_differences,
    summarize,
)
from clipdecay.analysis.table import (
    PAPER_SOURCE,
    schedule_order,
    table1_cells,
    table1_html,
    table1_latex,
    table1_markdown,
    task_order,
)

FORMATS: tuple[str, ...] = ("md", "html", "csv", "tex")
REFERENCE_SUITE = "paper"
READINGS_NOTE = (
    'The paper does not say which reading its "entire training" column is. This report shows three '
    "readings beside it: mean_all (the mean over all training episodes), curve_mean (the mean over "
    "updates of the last-100 rolling mean, SB3's logged rollout/ep_rew_mean curve) and eval_mean (the "
    'mean of the periodic deterministic evaluations). Its "last 100 episodes" column is last100; '
    "eval_last (the final evaluation) is shown beside it for comparison and is not the paper's reading."
)
VERDICT_NOTE = (
    "A claim that a schedule is best is supported when its 95% interval lies above every other "
    "schedule's, contradicted when another schedule's interval lies above its own, and not "
    "distinguishable when the intervals overlap; with fewer than 2 seeds there is no interval (not "
    "testable). Claims on tasks without runs are not listed."
)


@dataclass
class GroupAnalysis:
    """Everything reported for one ``suite/engine`` group of runs."""

    group: str
    runs: list[Run]
    summary: pd.DataFrame
    cells: pd.DataFrame
    verdicts: pd.DataFrame
    aggregates: pd.DataFrame
    bounds: pd.DataFrame
    figures: dict[str, dict[str, Path]] = field(default_factory=dict)

    @property
    def slug(self) -> str:
        """The group label made safe for file names (``paper/sb3`` -> ``paper_sb3``)."""
        return re.sub(r"[^A-Za-z0-9.-]+", "_", self.group)


def parse_formats(formats: Sequence[str]) -> list[str]:
    """Check the requested output formats.

    :param formats: names among ``FORMATS`` (``md``, ``html``, ``csv``, ``tex``).
    :raises ValueError: for an unknown or empty selection, naming the known formats.
    """
    chosen = [name.strip().lower() for name in formats if name.strip()]
    unknown = [name for name in chosen if name not in FORMATS]
    if unknown:
        raise ValueError(f"unknown report format {', '.join(map(repr, unknown))}; choose from {', '.join(FORMATS)}")
    if not chosen:
        raise ValueError(f"no report format given; choose from {', '.join(FORMATS)}")
    return list(dict.fromkeys(chosen))


def analyze_group(
    runs: Sequence[Run],
    runs_table: pd.DataFrame,
    seed: int = DEFAULT_SEED,
    reps: int = BOOTSTRAP_REPS,
    aggregate_reps: int = AGGREGATE_REPS,
) -> GroupAnalysis:
    """Summary, Table 1, verdicts and aggregate estimates of one group (no figures yet).

    :param runs: the group's runs.
    :param runs_table: their ``metrics_table`` rows.
    :param seed: seed of every bootstrap.
    :param reps: resamples of the per-cell bootstrap.
    :param aggregate_reps: resamples of rliable's bootstraps (IQM, probability of improvement).
    """
    summary = summarize(runs_table, reps=reps, seed=seed)
    schedules = schedule_order(runs_table["schedule"].unique())
    aggregate_parts, bound_parts = [], []
    for name in METRIC_NAMES if len(schedules) > 1 else ():
        estimates, bounds = aggregate_estimates(runs_table, name, schedules, reps=aggregate_reps, seed=seed)
        aggregate_parts.append(estimates)
        bound_parts.append(bounds)
    improvement: dict[tuple[str, str], pd.Series | None] = {}
    for claim in improvement_claims(PAPER_CLAIMS):
        claim_runs = runs_table[runs_table["env_id"].isin(claim.tasks)]
        if claim_runs.empty:
            continue
        compared = [BASELINE, *[s for s in claim.schedules if s in set(claim_runs["schedule"])]]
        estimates, _ = aggregate_estimates(claim_runs, "last100", compared, reps=aggregate_reps, seed=seed)
        poi = estimates[estimates["statistic"] == "probability_of_improvement"]
        for schedule in claim.schedules:
            rows = poi[poi["schedule"] == schedule]
            improvement[(claim.claim_id, schedule)] = rows.iloc[0] if len(rows) else None
    return GroupAnalysis(
        group=str(runs_table["group"].iloc[0]),
        runs=list(runs),
        summary=summary,
        cells=table1_cells(summary),
        verdicts=judge_claims(summary, improvement),
        aggregates=_concat(aggregate_parts, AGGREGATE_COLUMNS),
        bounds=_concat(bound_parts, BOUND_COLUMNS),
    )


def _concat(frames: Sequence[pd.DataFrame], columns: Sequence[str]) -> pd.DataFrame:
    kept = [frame for frame in frames if not frame.empty]
    return pd.concat(kept, ignore_index=True) if kept else pd.DataFrame(columns=list(columns))


def reference_group(groups: Sequence[str]) -> str:
    """The group the others are compared against: ``paper/sb3`` (the paper's suite on the reference
    engine) if loaded, else another engine's ``paper`` suite, else the first.

    :param groups: group labels (``suite/engine``), sorted.
    """
    if f"{REFERENCE_SUITE}/sb3" in groups:
        return f"{REFERENCE_SUITE}/sb3"
    return next((group for group in groups if group.split("/")[0] == REFERENCE_SUITE), groups[0])


def build_report(
    runs_dir: Path,
    out_dir: Path,
    formats: Sequence[str] = FORMATS,
    *,
    schedule_labels: Mapping[str, str] | None = None,
    seed: int = DEFAULT_SEED,
    reps: int = BOOTSTRAP_REPS,
    aggregate_reps: int = AGGREGATE_REPS,
) -> dict[str, Path]:
    """Load the runs under ``runs_dir`` and write the report into ``out_dir``.

    :param runs_dir: a folder of clipdecay run directories and/or SB3 / rl-zoo3 log folders.
    :param out_dir: where the report goes (created if missing).
    :param formats: among ``md``, ``html``, ``csv``, ``tex``.
    :param schedule_labels: schedule per zoo run folder (name or path relative to ``runs_dir``).
    :param seed: seed of every bootstrap (the same runs give the same report).
    :param reps: resamples of the per-cell bootstrap intervals.
    :param aggregate_reps: resamples of rliable's bootstraps.
    :returns: written files by kind: ``md`` (table.md), ``html`` (report.html), ``csv``
        (table1.csv), ``tex`` (table1.tex), the other CSV files as ``<name>_csv``, ``figures``.
    :raises ValueError: an unknown format, or no readable run under ``runs_dir``.
    """
    chosen = parse_formats(formats)
    runs_dir, out_dir = Path(runs_dir), Path(out_dir)
    loaded = load_runs(runs_dir, schedule_labels)
    if not loaded.runs:
        excluded = f" ({len(loaded.excluded)} excluded: {_excluded_summary(loaded)})" if loaded.excluded else ""
        raise ValueError(f"{runs_dir}: no readable runs{excluded}")
    runs_table = metrics_table(loaded.runs)
    analyses = []
    for group in sorted(runs_table["group"].unique(), key=lambda label: tuple(label.split("/"))):
        group_runs = [run for run in loaded.runs if run.group == group]
        analyses.append(analyze_group(group_runs, runs_table[runs_table["group"] == group], seed, reps, aggregate_reps))
    groups = [analysis.group for analysis in analyses]
    differences = pd.DataFrame()
    if len(groups) > 1:
        reference = reference_group(groups)
        differences = pd.concat(
            [
                group_differences(runs_table, group, reference, reps=reps, seed=seed)
                for group in groups
                if group != reference
            ],
            ignore_index=True,
        )

    out_dir.mkdir(parents=True, exist_ok=True)
    figure_dir = out_dir / "figures"
    for analysis in analyses:
        analysis.figures = _write_figures(analysis, figure_dir)
    written: dict[str, Path] = {"figures": figure_dir}
    if "md" in chosen:
        written["md"] = _write(out_dir / "table.md", _markdown(loaded, analyses, differences, out_dir))
    if "html" in chosen:
        written["html"] = _write(out_dir / "report.html", _html(loaded, runs_table, analyses, differences))
    if "csv" in chosen:
        written.update(_write_csvs(out_dir, loaded, runs_table, analyses, differences))
    if "tex" in chosen:
        tex = "\n".join(
            table1_latex(analysis.cells, f"{analysis.group}: mean over seeds [95% bootstrap CI] n, and {PAPER_SOURCE}")
            for analysis in analyses
        )
        written["tex"] = _write(out_dir / "table1.tex", tex)
    return written


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _excluded_summary(loaded: LoadedRuns) -> str:
    return "; ".join(
        f"{_relative(item.path, loaded.root)}: {item.status}, {item.reason}" for item in loaded.excluded[:5]
    ) + (" ..." if len(loaded.excluded) > 5 else "")


def _relative(path: Path, root: Path) -> str:
    try:
        return path.relative_to(root).as_posix() or "."
    except ValueError:
        return str(path)


def _write_figures(analysis: GroupAnalysis, figure_dir: Path) -> dict[str, dict[str, Path]]:
    made = {
        "learning_curves": figures.learning_curves_figure(analysis.runs, f"{analysis.group}: learning curves"),
        "clipping": figures.clipping_figure(analysis.runs, f"{analysis.group}: clip fraction and clip range"),
        "iqm": figures.iqm_figure(analysis.aggregates, f"{analysis.group}: IQM across tasks"),
        "improvement": figures.improvement_figure(analysis.aggregates, f"{analysis.group}: probability of improvement"),
    }
    return {
        name: figures.save_figure(fig, figure_dir, f"{analysis.slug}_{name}")
        for name, fig in made.items()
        if fig is not None
    }


FIGURE_CAPTIONS = {
    "learning_curves": (
        "Mean return of the last 100 training episodes against env steps, mean over seeds with a 95% bootstrap band "
        "(the paper's Fig. 3)."
    ),
    "clipping": (
        "Clip fraction (SB3's train/clip_fraction) and clip range per update against the fraction of training done, "
        "mean over seeds with a 95% band (the paper's Fig. 2)."
    ),
    "iqm": (
        "IQM across tasks and seeds of min-max normalized scores, with 95% stratified bootstrap intervals (rliable)."
    ),
    "improvement": (
        "Probability that a run of a schedule beats a run of constant on a task, averaged over tasks, with 95% "
        "stratified bootstrap intervals (rliable)."
    ),
}


# --- tables shared by Markdown and HTML ---------------------------------------------------------


def _verdict_table(analysis: GroupAnalysis) -> pd.DataFrame:
    return analysis.verdicts[["statement", "env_id", "metric", "verdict", "evidence"]].rename(
        columns={"statement": "claim", "env_id": "task"}
    )


def _quote_table(analysis: GroupAnalysis) -> pd.DataFrame:
    quotes = analysis.verdicts[["statement", "quote"]].drop_duplicates()
    return quotes.rename(columns={"statement": "claim", "quote": "the paper's words"})


def _aggregate_table(analysis: GroupAnalysis) -> pd.DataFrame:
    frame = analysis.aggregates.copy()
    frame["statistic"] = [
        "IQM (normalized)" if s == "iqm" else f"P(> {v})"
        for s, v in zip(frame["statistic"], frame["versus"], strict=True)
    ]
    frame["interval"] = [f"[{lo:.2f}, {hi:.2f}]" for lo, hi in zip(frame["ci_low"], frame["ci_high"], strict=True)]
    frame["estimate"] = frame["estimate"].map("{:.2f}".format)
    return frame[["metric", "statistic", "schedule", "estimate", "interval", "n_runs_per_task", "tasks"]]


def _difference_table(differences: pd.DataFrame) -> pd.DataFrame:
    """Rows comparison x reading x schedule, columns tasks; ``*`` marks an interval excluding 0."""
    frame = differences.copy()
    frame["cell"] = [
        f"{d:+.1f} "
        + ("(no interval)" if pd.isna(lo) else f"[{lo:+.1f}, {hi:+.1f}]")
        + f" n={n}/{m}"
        + ("*" if flag else "")
        for d, lo, hi, n, m, flag in zip(
            frame["difference"],
            frame["ci_low"],
            frame["ci_high"],
            frame["n"],
            frame["n_reference"],
            frame["distinguishable"],
            strict=True,
        )
    ]
    frame["comparison"] = frame["group"] + " − " + frame["reference"]
    frame["reading"] = frame["metric"]
    wide = frame.pivot_table(
        index=["comparison", "reading", "schedule"], columns="env_id", values="cell", aggfunc="first"
    )
    rank = {m.name: i for i, m in enumerate(METRICS)}
    schedules = {name: i for i, name in enumerate(schedule_order(frame["schedule"].unique()))}
    wide = wide.reset_index().sort_values(
        ["comparison", "reading", "schedule"],
        key=lambda c: c.map(rank) if c.name == "reading" else (c.map(schedules) if c.name == "schedule" else c),
    )
    return wide[["comparison", "reading", "schedule", *task_order(frame["env_id"].unique())]].fillna("")


DIFFERENCE_NOTE = (
    "Difference of means (group − reference) per task and schedule, with a 95% two-sample percentile "
    "bootstrap interval and the seed counts; * marks an interval that excludes 0 (distinguishable); an "
    "interval containing 0 is not distinguishable."
)


def _inventory(loaded: LoadedRuns, runs_table: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for run, (_, metrics_row) in zip(loaded.runs, runs_table.iterrows(), strict=True):
        rows.append(
            {
                "group": run.group,
                "task": run.env_id,
                "schedule": run.schedule,
                "seed": run.seed,
                "source": run.source,
                "episodes": int(metrics_row["episodes"]),
                "total_timesteps": run.total_timesteps,
                "wall_seconds": None if run.wall_seconds is None else round(run.wall_seconds, 1),
                "bootstrap_timeouts": run.bootstrap_timeouts,
                "path": _relative(run.path, loaded.root),
                "notes": "; ".join(run.notes),
            }
        )
    return pd.DataFrame(rows)


def _versions(loaded: LoadedRuns) -> pd.DataFrame:
    counts: dict[tuple[str, str], int] = {}
    for run in loaded.runs:
        text = (
            ", ".join(f"{name} {version}" for name, version in sorted(run.versions.items())) or "not recorded (zoo log)"
        )
        counts[(run.group, text)] = counts.get((run.group, text), 0) + 1
    return pd.DataFrame([{"group": g, "versions": v, "runs": n} for (g, v), n in counts.items()])


def _excluded(loaded: LoadedRuns) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {"path": _relative(item.path, loaded.root), "status": item.status, "reason": item.reason}
            for item in loaded.excluded
        ],
        columns=["path", "status", "reason"],
    )


def _wall_summary(loaded: LoadedRuns) -> pd.DataFrame:
    frame = pd.DataFrame(
        [{"group": r.group, "wall": r.wall_seconds or 0.0, "steps": r.total_timesteps} for r in loaded.runs]
    )
    summary = (
        frame.groupby("group")
        .agg(runs=("wall", "size"), wall_hours=("wall", "sum"), env_steps=("steps", "sum"))
        .reset_index()
    )
    summary["wall_hours"] = (summary["wall_hours"] / 3600).round(3)
    return summary


def _no_updates(analysis: GroupAnalysis, root: Path) -> list[str]:
    return [_relative(run.path, root) for run in analysis.runs if run.updates is None]


# --- Markdown -------------------------------------------------------------------------------------


def markdown_table(frame: pd.DataFrame) -> str:
    """A DataFrame as a Markdown table (cells as text, ``|`` escaped).

    :param frame: the table.
    """

    def cell(value: object) -> str:
        return "" if value is None or (isinstance(value, float) and pd.isna(value)) else str(value).replace("|", "\\|")

    lines = ["| " + " | ".join(map(str, frame.columns)) + " |", "|" + "---|" * len(frame.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def _markdown(loaded: LoadedRuns, analyses: Sequence[GroupAnalysis], differences: pd.DataFrame, out_dir: Path) -> str:
    parts = [
        "# clipdecay report\n",
        f"Runs from `{loaded.root}`: {len(loaded.runs)} counted, {len(loaded.excluded)} excluded.\n",
        READINGS_NOTE + "\n",
        f"Paper values: {PAPER_SOURCE}. Our cells: mean over seeds [95% percentile bootstrap interval] n=seeds; "
        "bold: best per column.\n",
    ]
    for analysis in analyses:
        parts += [f"## {analysis.group}\n", "### Table 1\n", table1_markdown(analysis.cells)]
        parts += [
            "### The paper's claims\n",
            markdown_table(_quote_table(analysis)),
            VERDICT_NOTE + "\n",
            markdown_table(_verdict_table(analysis)),
        ]
        if not analysis.aggregates.empty:
            parts += [
                "### Across tasks\n",
                markdown_table(_aggregate_table(analysis)),
                "Normalization bounds (min and max over this group's runs):\n",
                markdown_table(analysis.bounds.round(2)),
            ]
        for name, paths in analysis.figures.items():
            parts.append(
                f"![{FIGURE_CAPTIONS[name]}]({paths['png'].relative_to(out_dir).as_posix()})\n\n{FIGURE_CAPTIONS[name]}\n"
            )
        missing = _no_updates(analysis, loaded.root)
        if missing:
            parts.append(
                "No updates.csv, so no clip-fraction figure, for: " + ", ".join(f"`{p}`" for p in missing) + "\n"
            )
    if not differences.empty:
        parts += [
            "## Differences between groups\n",
            DIFFERENCE_NOTE + "\n",
            markdown_table(_difference_table(differences)),
        ]
    parts += ["## Runs\n", markdown_table(_wall_summary(loaded)), markdown_table(_versions(loaded))]
    parts += ["## Excluded runs\n", markdown_table(_excluded(loaded)) if loaded.excluded else "None.\n"]
    return "\n".join(parts)


# --- HTML -----------------------------------------------------------------------------------------

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; padding: 0 1em; max-width: 1400px; color: #222; }
.table-scroll { overflow-x: auto; margin: 1em 0; }
table { border-collapse: collapse; font-size: 0.9em; }
p, code, figcaption { overflow-wrap: anywhere; }
th, td { border: 1px solid #bbb; padding: 0.3em 0.5em; vertical-align: top; text-align: left; }
thead th { background: #eef; }
table.table1 td { text-align: right; white-space: nowrap; }
.paper { color: #666; }
figure { margin: 1em 0; } figure img { max-width: 100%; }
figcaption { font-size: 0.9em; color: #444; }
.note { background: #f6f6f0; padding: 0.6em 1em; border-left: 4px solid #cc9; }
"""


def _html_frame(frame: pd.DataFrame) -> str:
    return _scrolling(frame.to_html(index=False, escape=True, na_rep="", border=0, classes="data"))


def _scrolling(table: str) -> str:
    """A table in a box as wide as the page that scrolls sideways when the table is wider."""
    return f'<div class="table-scroll">{table}</div>'


def _image(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _html(
    loaded: LoadedRuns, runs_table: pd.DataFrame, analyses: Sequence[GroupAnalysis], differences: pd.DataFrame
) -> str:
    esc = html.escape
    body = [
        "<h1>clipdecay report</h1>",
        f"<p>Runs from <code>{esc(str(loaded.root))}</code>: {len(loaded.runs)} counted in {len(analyses)} "
        f"group(s), {len(loaded.excluded)} excluded (listed in the inventory).</p>",
        f'<p class="note">{esc(READINGS_NOTE)}</p>',
        f"<p>Paper values: {esc(PAPER_SOURCE)}. Our cells: mean over seeds [{CONFIDENCE:.0%} percentile bootstrap "
        "interval] n=seeds; bold: best per column, as in the paper.</p>",
    ]
    for analysis in analyses:
        body += [f"<h2>{esc(analysis.group)}</h2>", "<h3>Table 1</h3>", _scrolling(table1_html(analysis.cells))]
        body += [
            "<h3>The paper's claims</h3>",
            f'<p class="note">{esc(VERDICT_NOTE)}</p>',
            _html_frame(_quote_table(analysis)),
            _html_frame(_verdict_table(analysis)),
        ]
        if not analysis.aggregates.empty:
            body += [
                "<h3>Across tasks</h3>",
                _html_frame(_aggregate_table(analysis)),
                "<p>Normalization bounds (min and max over this group's runs of each task):</p>",
                _html_frame(analysis.bounds.round(2)),
            ]
        body.append("<h3>Figures</h3>")
        for name, paths in analysis.figures.items():
            body.append(
                f'<figure><img alt="{esc(name)}" src="{_image(paths["png"])}">'
                f"<figcaption>{esc(FIGURE_CAPTIONS[name])}</figcaption></figure>"
            )
        missing = _no_updates(analysis, loaded.root)
        if missing:
            body.append(
                "<p>No updates.csv, so no clip-fraction or clip-range curve, for: "
                + ", ".join(f"<code>{esc(p)}</code>" for p in missing)
                + ".</p>"
            )
    if not differences.empty:
        body += [
            "<h2>Differences between groups</h2>",
            f"<p>{esc(DIFFERENCE_NOTE)}</p>",
            _html_frame(_difference_table(differences)),
        ]
    body += [
        "<h2>Run inventory</h2>",
        "<h3>Time and budget</h3>",
        _html_frame(_wall_summary(loaded)),
        "<h3>Versions</h3>",
        _html_frame(_versions(loaded)),
        "<h3>Runs counted</h3>",
        _html_frame(_inventory(loaded, runs_table)),
        "<h3>Excluded runs</h3>",
        _html_frame(_excluded(loaded)) if loaded.excluded else "<p>None.</p>",
        "<h3>Metrics per run</h3>",
        _html_frame(runs_table.assign(path=[_relative(Path(p), loaded.root) for p in runs_table["path"]]).round(2)),
    ]
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>clipdecay report</title>'
        f"<style>{_STYLE}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n"
    )


# --- CSV ------------------------------------------------------------------------------------------


def _write_csvs(
    out_dir: Path,
    loaded: LoadedRuns,
    runs_table: pd.DataFrame,
    analyses: Sequence[GroupAnalysis],
    differences: pd.DataFrame,
) -> dict[str, Path]:
    labels = {m.name: m.label for m in METRICS}
    tables = {
        "csv": (
            "table1.csv",
            pd.concat([a.cells for a in analyses], ignore_index=True).assign(reading=lambda f: f["metric"].map(labels)),
        ),
        "verdicts_csv": ("verdicts.csv", _concat([a.verdicts for a in analyses], VERDICT_COLUMNS)),
        "aggregates_csv": ("aggregates.csv", _concat([a.aggregates for a in analyses], AGGREGATE_COLUMNS)),
        "bounds_csv": ("normalization_bounds.csv", _concat([a.bounds for a in analyses], BOUND_COLUMNS)),
        "runs_csv": (
            "runs.csv",
            runs_table.merge(
                _inventory(loaded, runs_table)[
                    ["path", "source", "total_timesteps", "wall_seconds", "bootstrap_timeouts", "notes"]
                ].assign(path=[str(run.path) for run in loaded.runs]),
                on="path",
            ),
        ),
        "excluded_csv": ("excluded.csv", _excluded(loaded)),
    }
    if not differences.empty:
        tables["differences_csv"] = ("differences.csv", differences)
    written = {}
    for kind, (name, frame) in tables.items():
        frame.to_csv(out_dir / name, index=False)
        written[kind] = out_dir / name
    return written
