"""The report's contents: per ``suite/engine`` group its tables, verdicts and figures, and the document.

* ``analyze``: from the loaded runs, every group's summary, Table 1, verdicts, aggregates and
  comparisons with constant (``GroupAnalysis``), the differences between groups, the authors'
  percentiles and the reference check (``ReportContents``).
* ``write_figures``: each group's figures (PNG and SVG) into ``figures/``.
* ``document``: the report as one list of blocks (``document``), each section a table built here
  with the prose note that says how to read it; ``render`` writes it as Markdown and HTML.
* ``csv_tables``: the tables of the CSV files.

With a pre-registration, the confirmatory section (``confirmatory_section``) opens the document and
its tables join the CSV files; every other section is exploratory.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from clipdecay.analysis import figures
from clipdecay.analysis.claims import (
    CONTRADICTED,
    NO_DATA,
    NOT_DISTINGUISHABLE,
    NOT_TESTABLE,
    PAPER_CLAIMS,
    SUPPORTED,
    VERDICT_COLUMNS,
    improvement_estimates,
    judge_claims,
)
from clipdecay.analysis.comparisons import (
    AGGREGATE_COLUMNS,
    BASELINE,
    BOUND_COLUMNS,
    DIFFERENCE_COLUMNS,
    PERCENTILE_COLUMNS,
    VERSUS_BASELINE_COLUMNS,
    aggregate_estimates,
    group_differences,
    run_percentiles,
    summarize,
    versus_baseline,
)
from clipdecay.analysis.confirmatory_section import (
    ConfirmatoryAnalysis,
    confirmatory_blocks,
    confirmatory_csv_tables,
    write_confirmatory_figure,
)
from clipdecay.analysis.document import Block, Contents, Figure, Heading, Paragraph, Table, Table1, anchor_of
from clipdecay.analysis.metrics import METRIC_NAMES, METRICS, metrics_table
from clipdecay.analysis.runs import LoadedRuns, Run
from clipdecay.analysis.stats import AGGREGATE_REPS, BOOTSTRAP_REPS, CONFIDENCE, DEFAULT_SEED
from clipdecay.analysis.table import (
    ABOVE,
    BELOW,
    INSIDE,
    NO_REFERENCE_INTERVAL,
    NOT_IN_REFERENCE,
    PAPER_SOURCE,
    reference_check,
    schedule_order,
    table1_cells,
    task_order,
)

REFERENCE_SUITE = "paper"
READINGS_NOTE = (
    'The paper does not say which reading its "entire training" column is. This report shows three '
    "readings beside it: mean_all (the mean over all training episodes), curve_mean (the mean over "
    "updates of the last-100 rolling mean, SB3's logged rollout/ep_rew_mean curve) and eval_mean (the "
    'mean of the periodic deterministic evaluations). Its "last 100 episodes" column is last100; '
    "eval_last (the final evaluation) is shown beside it for comparison and is not the paper's reading."
)
VERDICT_NOTE = (
    "A claim that a schedule X is best is judged from the 95% two-sample percentile bootstrap interval of "
    "the difference of means, X minus each other schedule (each schedule's seeds resampled independently): "
    "supported when every difference's interval lies above 0, contradicted when one lies below 0 (X is worse "
    "than that schedule), otherwise not distinguishable. Beside it, the probability of improvement "
    "P(X > Y), the chance that a seed of X beats a seed of Y on that task (ties one half), with its 95% "
    "bootstrap interval. With fewer than 2 seeds there is no interval (not testable). Claims on tasks "
    "without runs are not listed."
)
VERSUS_BASELINE_NOTE = (
    f"Every schedule against {BASELINE}, per task and reading: the difference of means (schedule − {BASELINE}) "
    "with its 95% two-sample percentile bootstrap interval, and the probability of improvement "
    f"P(schedule > {BASELINE}), the chance that a seed of the schedule beats a seed of {BASELINE} (ties one "
    "half), with its 95% bootstrap interval. ▲ marks a difference whose interval lies above 0 (better than "
    f"{BASELINE}), ▼ one below 0 (worse); versus_constant.csv has the numbers."
)
AUTHORS_METRICS: tuple[str, ...] = ("mean_all", "last100")


def file_safe(label: str) -> str:
    """A label made safe for file names (``paper/sb3`` -> ``paper_sb3``).

    :param label: a group label or task id.
    """
    return re.sub(r"[^A-Za-z0-9.-]+", "_", label)


@dataclass
class GroupAnalysis:
    """Everything reported for one ``suite/engine`` group of runs.

    ``versus_baseline``: each schedule against constant per task and metric
    (``comparisons.versus_baseline``); ``authors``: where each of the paper authors' runs falls among this
    group's seeds (``comparisons.run_percentiles``), None when no authors' runs were given;
    ``authors_figures``: the figure of each task with the authors' runs drawn on ours.
    """

    group: str
    runs: list[Run]
    summary: pd.DataFrame
    cells: pd.DataFrame
    verdicts: pd.DataFrame
    aggregates: pd.DataFrame
    bounds: pd.DataFrame
    versus_baseline: pd.DataFrame
    figures: dict[str, dict[str, Path]] = field(default_factory=dict)
    authors: pd.DataFrame | None = None
    authors_figures: dict[str, dict[str, Path]] = field(default_factory=dict)

    @property
    def slug(self) -> str:
        """The group label made safe for file names (``paper/sb3`` -> ``paper_sb3``)."""
        return file_safe(self.group)


@dataclass
class ReportContents:
    """What one report shows, computed once by ``build_report``; each format renders all of it.

    ``authors``: the paper authors' runs (None without them); ``reference_check``: our cells against
    the reference table (``table.reference_check``; None without a reference); ``confirmatory``: the
    pre-registered round (None without a pre-registration).
    """

    loaded: LoadedRuns
    runs_table: pd.DataFrame
    analyses: list[GroupAnalysis]
    differences: pd.DataFrame
    authors: LoadedRuns | None = None
    reference_check: pd.DataFrame | None = None
    confirmatory: ConfirmatoryAnalysis | None = None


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
    :param aggregate_reps: resamples of the stratified bootstraps (IQM, probability of improvement).
    """
    summary = summarize(runs_table, reps=reps, seed=seed)
    schedules = schedule_order(runs_table["schedule"].unique())
    aggregate_parts, bound_parts = [], []
    for name in METRIC_NAMES if len(schedules) > 1 else ():
        estimates, bounds = aggregate_estimates(runs_table, name, schedules, reps=aggregate_reps, seed=seed)
        aggregate_parts.append(estimates)
        bound_parts.append(bounds)
    improvement = improvement_estimates(runs_table, PAPER_CLAIMS, aggregate_reps=aggregate_reps, seed=seed)
    return GroupAnalysis(
        group=str(runs_table["group"].iloc[0]),
        runs=list(runs),
        summary=summary,
        cells=table1_cells(summary),
        verdicts=judge_claims(summary, runs_table, improvement, reps=reps, aggregate_reps=aggregate_reps, seed=seed),
        aggregates=_concat(aggregate_parts, AGGREGATE_COLUMNS),
        bounds=_concat(bound_parts, BOUND_COLUMNS),
        versus_baseline=versus_baseline(runs_table, reps=reps, aggregate_reps=aggregate_reps, seed=seed),
    )


def _concat(frames: Sequence[pd.DataFrame], columns: Sequence[str]) -> pd.DataFrame:
    kept = [frame for frame in frames if not frame.empty]
    return pd.concat(kept, ignore_index=True) if kept else pd.DataFrame(columns=list(columns))


def comparison_pairs(groups: Sequence[str]) -> list[tuple[str, str]]:
    """The (group, reference) pairs of ``differences.csv``: each pair differs in one factor, so that
    each difference means one thing.

    * the arm: ``<suite>/<engine>`` against ``paper/<engine>`` (e.g. ``paper-modern/jax - paper/jax``);
    * the engine: ``<suite>/<engine>`` against ``<suite>/sb3``, SB3 being the reference engine
      (e.g. ``paper/jax - paper/sb3``).

    A group with neither partner is compared with the reference group: ``paper/sb3`` if loaded, else
    another engine's ``paper`` suite, else the first group.

    :param groups: group labels (``suite/engine``), sorted.
    """
    present = set(groups)
    pairs = []
    for group in groups:
        suite, engine = group.split("/")
        partners = [f"{REFERENCE_SUITE}/{engine}"] if suite != REFERENCE_SUITE else []
        partners += [f"{suite}/sb3"] if engine != "sb3" else []
        pairs += [(group, partner) for partner in partners if partner in present]
    paired = {name for pair in pairs for name in pair}
    if f"{REFERENCE_SUITE}/sb3" in present:
        fallback = f"{REFERENCE_SUITE}/sb3"
    else:
        fallback = next((group for group in groups if group.split("/")[0] == REFERENCE_SUITE), groups[0])
    pairs += [(group, fallback) for group in groups if group not in paired and group != fallback]
    return pairs


def analyze(
    loaded: LoadedRuns,
    authors: LoadedRuns | None = None,
    reference: pd.DataFrame | None = None,
    seed: int = DEFAULT_SEED,
    reps: int = BOOTSTRAP_REPS,
    aggregate_reps: int = AGGREGATE_REPS,
    confirmatory: ConfirmatoryAnalysis | None = None,
) -> ReportContents:
    """Everything the report shows, computed once (no figures yet: ``write_figures``).

    :param loaded: our runs (at least one).
    :param authors: the paper authors' runs, placed among our seeds per group; None without them.
    :param reference: a reference ``table1.csv`` (``table.read_table1_csv``); None without one.
    :param seed: seed of every bootstrap.
    :param reps: resamples of the per-cell bootstrap.
    :param aggregate_reps: resamples of the stratified bootstraps (IQM, probability of improvement).
    :param confirmatory: the pre-registered round (``confirmatory_section.analyze_confirmatory``); None without one.
    """
    runs_table = metrics_table(loaded.runs)
    analyses = []
    for group in sorted(runs_table["group"].unique(), key=lambda label: tuple(label.split("/"))):
        group_runs = [run for run in loaded.runs if run.group == group]
        analyses.append(analyze_group(group_runs, runs_table[runs_table["group"] == group], seed, reps, aggregate_reps))
    groups = [analysis.group for analysis in analyses]
    pairs = comparison_pairs(groups)
    differences = _concat(
        [group_differences(runs_table, group, versus, reps=reps, seed=seed) for group, versus in pairs],
        DIFFERENCE_COLUMNS,
    )
    if authors is not None:
        authors_table = metrics_table(authors.runs)
        for analysis in analyses:
            tasks = {run.env_id for run in analysis.runs}
            analysis.authors = run_percentiles(
                runs_table[runs_table["group"] == analysis.group],
                authors_table[authors_table["env_id"].isin(tasks)],
                AUTHORS_METRICS,
            )
    return ReportContents(
        loaded=loaded,
        runs_table=runs_table,
        analyses=analyses,
        differences=differences,
        authors=authors,
        reference_check=(
            None
            if reference is None
            else reference_check(pd.concat([a.cells for a in analyses], ignore_index=True), reference)
        ),
        confirmatory=confirmatory,
    )


def write_figures(contents: ReportContents, figure_dir: Path) -> None:
    """Draw each group's figures into ``figure_dir`` and record their files on its ``GroupAnalysis``.

    :param contents: the report's contents (``analyze``).
    :param figure_dir: the folder the PNG and SVG files go to.
    """
    for analysis in contents.analyses:
        analysis.figures = _write_figures(analysis, figure_dir)
        if contents.authors is not None:
            analysis.authors_figures = _write_authors_figures(analysis, contents.authors.runs, figure_dir)
    if contents.confirmatory is not None:
        write_confirmatory_figure(contents.confirmatory, figure_dir)


def table1_caption(analysis: GroupAnalysis) -> str:
    """The caption of one group's Table 1 in ``table1.tex``.

    :param analysis: the group.
    """
    return f"{analysis.group}: mean over seeds [95% bootstrap CI] n, and {PAPER_SOURCE}"


def excluded_summary(loaded: LoadedRuns) -> str:
    """`` (2 excluded: a: failed, boom; ...)``, or nothing when none was excluded.

    :param loaded: the runs of one folder.
    """
    if not loaded.excluded:
        return ""
    listed = "; ".join(
        f"{_relative(item.path, loaded.root)}: {item.status}, {item.reason}" for item in loaded.excluded[:5]
    ) + (" ..." if len(loaded.excluded) > 5 else "")
    return f" ({len(loaded.excluded)} excluded: {listed})"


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


def _write_authors_figures(
    analysis: GroupAnalysis, authors: Sequence[Run], figure_dir: Path
) -> dict[str, dict[str, Path]]:
    """``figures/authors_<group>_<task>.{png,svg}`` for each task of the group the authors ran."""
    written = {}
    for task in task_order({run.env_id for run in analysis.runs}):
        theirs = [run for run in authors if run.env_id == task]
        if theirs:
            fig = figures.authors_figure(
                [run for run in analysis.runs if run.env_id == task], theirs, f"{analysis.group}: {task}"
            )
            written[task] = figures.save_figure(fig, figure_dir, f"authors_{analysis.slug}_{file_safe(task)}")
    return written


FIGURE_CAPTIONS = {
    "learning_curves": (
        "Mean return of the last 100 training episodes against env steps, mean over seeds with a 95% bootstrap band "
        "(the paper's Fig. 3)."
    ),
    "clipping": (
        "Clip fraction (SB3's train/clip_fraction) and clip range per update against the fraction of training done, "
        "mean over seeds with a 95% band (the paper's Fig. 2)."
    ),
    "iqm": ("IQM across tasks and seeds of min-max normalized scores, with 95% stratified bootstrap intervals."),
    "improvement": (
        "Probability that a run of a schedule beats a run of constant on a task, averaged over tasks, with 95% "
        "stratified bootstrap intervals."
    ),
}
SUMMARIZED_NOTE = (
    "{summarized} of these {runs} runs keep their episodes summarized per update (episodes_by_update.csv, "
    "clipdecay compress --summarize-episodes): their last-100 curve is known at each update only, so in the "
    "learning curves it is a step function at update resolution (each update's value until the next). Their "
    "metrics are those of their full episode logs."
)
AUTHORS_CAPTION = (
    "{task}: per schedule, our mean return of the last 100 training episodes over seeds with its 95% bootstrap "
    "band, and the authors' single run (black, dashed), against env steps. The authors' steps are those of their "
    "finished episodes (their monitor logs hold no step counter), a slight undercount."
)


# --- the tables of the document ---------------------------------------------------------


def _verdict_table(analysis: GroupAnalysis) -> pd.DataFrame:
    columns = ["statement", "env_id", "metric", "verdict", "differences", "improvement", "evidence"]
    return analysis.verdicts[columns].rename(
        columns={
            "statement": "claim",
            "env_id": "task",
            "differences": "difference of means [95% CI]",
            "improvement": "probability of improvement [95% CI]",
        }
    )


def _authors_note(authors: LoadedRuns) -> str:
    return (
        f"The paper authors' runs from {authors.root} ({len(authors.runs)} read, {len(authors.excluded)} excluded: "
        "listed under Excluded runs), matched to ours by task and schedule. Each cell: the authors' value, then its "
        "percentile among our seeds (the share of our seeds below it, ties counting one half), how many of our n "
        "seeds lie below it and how many tie. No percentile where we have no seed of that task and schedule."
    )


def _authors_table(analysis: GroupAnalysis) -> pd.DataFrame:
    """Rows task x schedule x authors' run, columns our n and one cell per metric."""
    frame = analysis.authors.copy()
    if frame.empty:
        return pd.DataFrame(columns=["task", "schedule", "authors' run", "our n", *AUTHORS_METRICS])
    frame["cell"] = [
        f"{value:.1f}" + ("" if pd.isna(pct) else f": {pct:.0f}% ({below} below, {tied} tied)")
        for value, pct, below, tied in zip(
            frame["value"], frame["percentile"], frame["below"], frame["tied"], strict=True
        )
    ]
    wide = frame.pivot_table(index=["env_id", "schedule", "run", "n"], columns="metric", values="cell", aggfunc="first")
    tasks = {task: i for i, task in enumerate(task_order(frame["env_id"].unique()))}
    schedules = {name: i for i, name in enumerate(schedule_order(frame["schedule"].unique()))}
    wide = wide.reset_index().sort_values(
        ["env_id", "schedule", "run"],
        key=lambda c: c.map(tasks) if c.name == "env_id" else (c.map(schedules) if c.name == "schedule" else c),
    )
    metrics = [name for name in AUTHORS_METRICS if name in wide.columns]
    return wide[["env_id", "schedule", "run", "n", *metrics]].rename(
        columns={"env_id": "task", "run": "authors' run", "n": "our n"}
    )


REFERENCE_NOTE = (
    "Each of our means against the 95% interval of the same suite, task, schedule and reading in the reference "
    "table1.csv (the same suite and engine, else the same suite on sb3, else on another engine), with how far "
    "outside it lies when it does. The reference interval is of the reference's mean: a faithful rerun's mean, "
    "itself noisy, lands inside it less often than 95% (about 83% with as many seeds as the reference)."
)


def _reference_summary(check: pd.DataFrame) -> str:
    counts = check["status"].value_counts()
    outside = (ABOVE, BELOW, NO_REFERENCE_INTERVAL, NOT_IN_REFERENCE)
    parts = ", ".join(f"{counts[status]} {status}" for status in outside if status in counts)
    return f"{counts.get(INSIDE, 0)} of {len(check)} cells inside the reference interval" + (
        f"; {parts}." if parts else "."
    )


def _reference_table(check: pd.DataFrame) -> pd.DataFrame:
    frame = check.copy()
    frame["ours"] = [f"{mean:.1f} n={n}" for mean, n in zip(frame["mean"], frame["n"], strict=True)]
    columns = ("reference_mean", "reference_ci_low", "reference_ci_high", "reference_n")
    reference = zip(*(frame[column] for column in columns), strict=True)
    frame["reference interval"] = [
        "" if pd.isna(m) else f"{m:.1f} [{lo:.1f}, {hi:.1f}] n={n}" for m, lo, hi, n in reference
    ]
    frame["check"] = [
        f"{status} by {abs(by):.1f}" if status != INSIDE and not pd.isna(by) else status
        for status, by in zip(frame["status"], frame["outside_by"], strict=True)
    ]
    return frame[
        ["group", "reference_group", "metric", "env_id", "schedule", "ours", "reference interval", "check"]
    ].rename(columns={"reference_group": "reference", "metric": "reading", "env_id": "task"})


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


def _difference_text(difference: float, low: float, high: float) -> str:
    return f"{difference:+.1f} " + ("(no interval)" if pd.isna(low) else f"[{low:+.1f}, {high:+.1f}]")


def _tasks_as_columns(frame: pd.DataFrame, rows: list[str]) -> pd.DataFrame:
    """``frame``'s ``cell`` per ``rows`` (ending in reading, schedule) x task: readings in METRICS'
    order, schedules in the paper's, tasks as columns in the paper's."""
    wide = frame.pivot_table(index=rows, columns="env_id", values="cell", aggfunc="first")
    rank = {m.name: i for i, m in enumerate(METRICS)}
    schedules = {name: i for i, name in enumerate(schedule_order(frame["schedule"].unique()))}
    wide = wide.reset_index().sort_values(
        rows,
        key=lambda c: c.map(rank) if c.name == "reading" else (c.map(schedules) if c.name == "schedule" else c),
    )
    return wide[[*rows, *task_order(frame["env_id"].unique())]].fillna("")


def _versus_baseline_table(versus: pd.DataFrame) -> pd.DataFrame:
    """Rows reading x schedule, columns tasks; each cell the difference and P(> constant), marked."""
    frame = versus.copy()
    marks = {"better": " ▲", "worse": " ▼"}
    frame["cell"] = [
        _difference_text(d, lo, hi)
        + f"{marks.get(verdict, '')} · P {p:.2f}"
        + ("" if pd.isna(plo) else f" [{plo:.2f}, {phi:.2f}]")
        for d, lo, hi, verdict, p, plo, phi in zip(
            frame["difference"],
            frame["ci_low"],
            frame["ci_high"],
            frame["verdict"],
            frame["improvement"],
            frame["improvement_low"],
            frame["improvement_high"],
            strict=True,
        )
    ]
    frame["reading"] = frame["metric"]
    return _tasks_as_columns(frame, ["reading", "schedule"])


def _difference_table(differences: pd.DataFrame) -> pd.DataFrame:
    """Rows comparison x reading x schedule, columns tasks; ``*`` marks an interval excluding 0."""
    frame = differences.copy()
    frame["cell"] = [
        _difference_text(d, lo, hi) + f" n={n}/{m}" + ("*" if flag else "")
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
    return _tasks_as_columns(frame, ["comparison", "reading", "schedule"])


DIFFERENCE_NOTE = (
    "Difference of means (group − reference) per task and schedule, between groups that differ in one "
    "factor: the arm (a suite against the paper suite on the same engine) or the engine (the jax engine "
    "against sb3 on the same suite). Each has a 95% two-sample percentile "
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


def document(contents: ReportContents) -> list[Block]:
    """The report as one list of blocks; ``render.markdown_document`` and ``render.html_document`` write
    the same list.

    It opens with its answer: with a pre-registration the confirmatory section
    (``confirmatory_section.confirmatory_blocks``), then the verdict on each of the paper's claims in each
    group (``claims_summary``, labelled exploratory when a confirmatory section precedes it), then a table
    of contents, then the groups in the study's order (``study_order``), the differences between groups,
    the reference check and the run inventory.

    :param contents: the report's contents, figures written (``analyze``, ``write_figures``).
    """
    loaded = contents.loaded
    analyses = in_study_order(contents.analyses)
    summary = claims_summary(analyses)
    opening: list[Block] = [
        Heading("clipdecay report", 1),
        Paragraph(
            f"Runs from {loaded.root}: {len(loaded.runs)} counted in {len(analyses)} group(s), "
            f"{len(loaded.excluded)} excluded (listed under Excluded runs).",
            code=(str(loaded.root),),
        ),
        *(confirmatory_blocks(contents.confirmatory) if contents.confirmatory is not None else ()),
        _section_heading(SUMMARY_HEADING if contents.confirmatory is None else f"{SUMMARY_HEADING} (exploratory)"),
        Paragraph(SUMMARY_NOTE, note=True),
    ]
    unjudged = [analysis.group for analysis in analyses if analysis.group not in summary.columns]
    opening.append(Table(summary.reset_index()) if not summary.empty else Paragraph(NO_CLAIM_NOTE))
    if unjudged and not summary.empty:
        opening.append(Paragraph(f"Without a run on a task of the paper's claims: {', '.join(unjudged)}."))
    blocks: list[Block] = [
        Paragraph(READINGS_NOTE, note=True),
        Paragraph(
            f"Paper values: {PAPER_SOURCE}. Our cells: mean over seeds [{CONFIDENCE:.0%} percentile bootstrap "
            "interval] n=seeds; bold: best per column, as in the paper."
        ),
    ]
    for analysis in analyses:
        blocks += [_section_heading(analysis.group), Heading("Table 1", 3), Table1(analysis.cells)]
        blocks += [
            Heading("The paper's claims", 3),
            Paragraph(VERDICT_NOTE, note=True),
            Table(_quote_table(analysis)),
            Table(_verdict_table(analysis)),
        ]
        if not analysis.versus_baseline.empty:
            blocks += [
                Heading(f"Each schedule against {BASELINE}", 3),
                Paragraph(VERSUS_BASELINE_NOTE, note=True),
                Table(_versus_baseline_table(analysis.versus_baseline)),
            ]
        if not analysis.aggregates.empty:
            blocks += [
                Heading("Across tasks", 3),
                Table(_aggregate_table(analysis)),
                Paragraph("Normalization bounds (min and max over this group's runs of each task):"),
                Table(analysis.bounds.round(2)),
            ]
        blocks.append(Heading("Figures", 3))
        blocks += [Figure(name, paths, FIGURE_CAPTIONS[name]) for name, paths in analysis.figures.items()]
        summarized = sum(run.summarized for run in analysis.runs)
        if summarized:
            blocks.append(Paragraph(SUMMARIZED_NOTE.format(summarized=summarized, runs=len(analysis.runs))))
        missing = _no_updates(analysis, loaded.root)
        if missing:
            blocks.append(
                Paragraph(
                    "No updates.csv, so no clip-fraction or clip-range curve, for: " + ", ".join(missing) + ".",
                    code=tuple(missing),
                )
            )
        if contents.authors is not None:
            blocks += [
                Heading("The authors' runs", 3),
                Paragraph(_authors_note(contents.authors), note=True),
                Table(_authors_table(analysis)),
            ]
            blocks += [
                Figure(f"authors {task}", paths, AUTHORS_CAPTION.format(task=task))
                for task, paths in analysis.authors_figures.items()
            ]
    if not contents.differences.empty:
        blocks += [
            _section_heading("Differences between groups"),
            Paragraph(DIFFERENCE_NOTE),
            Table(_difference_table(contents.differences)),
        ]
    if contents.reference_check is not None:
        blocks += [
            _section_heading("Check against the reference"),
            Paragraph(REFERENCE_NOTE, note=True),
            Paragraph(_reference_summary(contents.reference_check)),
            Table(_reference_table(contents.reference_check)),
        ]
    runs_table = contents.runs_table
    blocks += [
        _section_heading("Run inventory"),
        Heading("Time and budget", 3),
        Table(_wall_summary(loaded)),
        Heading("Versions", 3),
        Table(_versions(loaded)),
        Heading("Runs counted", 3, detail=True),
        Table(_inventory(loaded, runs_table), detail=True),
        Heading("Excluded runs", 3),
        Table(_excluded(loaded)) if loaded.excluded else Paragraph("None."),
    ]
    if contents.authors is not None and contents.authors.excluded:
        blocks += [Paragraph("Of the authors' runs:"), Table(_excluded(contents.authors))]
    paths = [_relative(Path(p), loaded.root) for p in runs_table["path"]]
    blocks += [Heading("Metrics per run", 3, detail=True), Table(runs_table.assign(path=paths).round(2), detail=True)]
    sections = [block for block in blocks if isinstance(block, Heading) and block.anchor]
    contents_list = Contents(tuple((heading.text, heading.anchor) for heading in sections))
    return [*opening, Heading("Contents", 2), contents_list, *blocks]


def _section_heading(text: str) -> Heading:
    """A level-2 heading that the table of contents links to."""
    return Heading(text, 2, anchor=anchor_of(text))


STUDY_SUITES: tuple[str, ...] = ("paper", "paper-modern", "schedules", "mujoco", "mujoco-zoo")
STUDY_ENGINES: tuple[str, ...] = ("jax", "sb3")


def study_order(groups: Sequence[str]) -> list[str]:
    """Groups in the order the study reads them: the suites of ``STUDY_SUITES`` (the paper arm,
    paper-modern, the schedules suite, MuJoCo), each suite's engines as in ``STUDY_ENGINES`` (the
    sb3 cross-check beside jax) then any other engine alphabetically; then any other suite
    alphabetically.

    :param groups: group labels, ``suite/engine``.
    """

    def rank(group: str) -> tuple[int, str, int, str]:
        suite, _, engine = group.partition("/")
        suite_rank = STUDY_SUITES.index(suite) if suite in STUDY_SUITES else len(STUDY_SUITES)
        engine_rank = STUDY_ENGINES.index(engine) if engine in STUDY_ENGINES else len(STUDY_ENGINES)
        return suite_rank, suite, engine_rank, engine

    return sorted(groups, key=rank)


def in_study_order(analyses: Sequence[GroupAnalysis]) -> list[GroupAnalysis]:
    """The group analyses in ``study_order``.

    :param analyses: one per group.
    """
    by_group = {analysis.group: analysis for analysis in analyses}
    return [by_group[group] for group in study_order(list(by_group))]


SUMMARY_HEADING = "Summary: the paper's claims"
SUMMARY_NOTE = (
    "Each of the paper's claims in each group: how many of its verdicts, one per task and reading the claim "
    "covers, are supported, contradicted, not distinguishable, not testable or without data (no data: no run "
    "of a schedule it needs); the group's section lists them one by one with their intervals. — : no run on a "
    "task of the claim."
)
NO_CLAIM_NOTE = "No group has a run on a task of the paper's claims."
_VERDICT_RANK = {SUPPORTED: 0, CONTRADICTED: 1, NOT_DISTINGUISHABLE: 2, NOT_TESTABLE: 3, NO_DATA: 4}


def claims_summary(analyses: Sequence[GroupAnalysis]) -> pd.DataFrame:
    """The claims x groups table that opens the report: per claim (rows, in ``PAPER_CLAIMS``' order,
    labelled by its statement) and group with verdicts (columns, in the order of ``analyses``), the
    verdict when the claim has one there, else how many of each (``2 contradicted, 7 not
    distinguishable``); ``—`` where the group has none for it.

    :param analyses: the groups, in the order of the columns.
    """
    verdicts = _concat([analysis.verdicts for analysis in analyses], VERDICT_COLUMNS)
    groups = [analysis.group for analysis in analyses if not analysis.verdicts.empty]
    claims = [claim for claim in PAPER_CLAIMS if claim.claim_id in set(verdicts["claim"])]
    rows = []
    for claim in claims:
        row = {"claim": claim.statement}
        for group in groups:
            found = verdicts[(verdicts["claim"] == claim.claim_id) & (verdicts["group"] == group)]["verdict"]
            row[group] = _verdict_counts(found.tolist())
        rows.append(row)
    return pd.DataFrame(rows, columns=["claim", *groups]).set_index("claim")


def _verdict_counts(verdicts: Sequence[str]) -> str:
    """``supported``, or ``2 contradicted, 7 not distinguishable``, or ``—`` for no verdict."""
    if not verdicts:
        return "—"
    if len(verdicts) == 1:
        return verdicts[0]
    counts = Counter(verdicts)
    ordered = sorted(counts, key=lambda v: (_VERDICT_RANK.get(v.split(" (")[0], len(_VERDICT_RANK)), v))
    return ", ".join(f"{counts[verdict]} {verdict}" for verdict in ordered)


def csv_tables(contents: ReportContents) -> dict[str, tuple[str, pd.DataFrame]]:
    """The report's CSV files: per kind (``csv`` for table1.csv, else ``<name>_csv``), the file name
    and its table; ``differences.csv`` with several groups, ``authors_percentiles.csv`` with the
    authors' runs, ``reference_check.csv`` with a reference, the confirmatory tables with a pre-registration.

    :param contents: the report's contents (``analyze``).
    """
    loaded, runs_table, analyses = contents.loaded, contents.runs_table, contents.analyses
    labels = {m.name: m.label for m in METRICS}
    tables = {
        "csv": (
            "table1.csv",
            pd.concat([a.cells for a in analyses], ignore_index=True).assign(reading=lambda f: f["metric"].map(labels)),
        ),
        "verdicts_csv": ("verdicts.csv", _concat([a.verdicts for a in analyses], VERDICT_COLUMNS)),
        "aggregates_csv": ("aggregates.csv", _concat([a.aggregates for a in analyses], AGGREGATE_COLUMNS)),
        "bounds_csv": ("normalization_bounds.csv", _concat([a.bounds for a in analyses], BOUND_COLUMNS)),
        "versus_csv": (
            "versus_constant.csv",
            _concat([a.versus_baseline for a in analyses], VERSUS_BASELINE_COLUMNS),
        ),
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
    if not contents.differences.empty:
        tables["differences_csv"] = ("differences.csv", contents.differences)
    if contents.authors is not None:
        tables["authors_csv"] = ("authors_percentiles.csv", _concat([a.authors for a in analyses], PERCENTILE_COLUMNS))
    if contents.reference_check is not None:
        tables["reference_csv"] = ("reference_check.csv", contents.reference_check)
    if contents.confirmatory is not None:
        tables.update(confirmatory_csv_tables(contents.confirmatory))
    return tables
