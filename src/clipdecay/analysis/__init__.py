"""Analysis of clipdecay runs: load -> metrics -> stats -> comparisons -> claims -> build -> render.

A small flat API of functions over runs, arrays and DataFrames (``docs/analysis.md``)::

    from clipdecay import analysis

    loaded = analysis.load_runs(Path("runs"))            # clipdecay run dirs and rl-zoo3 logs
    table = analysis.metrics_table(loaded.runs)          # one row per run: mean_all, last100, ...
    summary = analysis.summarize(table)                  # mean, std, 95% bootstrap CI, n
    iqm = analysis.interval_estimates({"linear": (scores,)}, analysis.interquartile_mean)  # (estimate, low, high)
    analysis.build_report(Path("runs"), Path("runs/report"))
    analysis.build_report(Path("runs"), Path("out"), authors=Path("logs/ppo"), reference=Path("table1.csv"))

The modules, each importing only from those below it (pyproject.toml's import-linter contracts):
``report`` (``build_report``) > ``build`` (groups, sections, the document's contents) > ``render``
(Markdown, HTML, CSV, LaTeX) and ``figures`` > ``document`` (the document model) and ``table``
(Table 1's cells) > ``claims`` and ``confirmatory`` (the pre-registered round's tables) >
``comparisons`` (the report's comparison tables) and ``preregistration`` (the pre-registration's
yaml block) > ``stats`` (primitives), ``metrics`` and ``power`` (of the one-sided tests) > ``load``
(run directories) > ``zoo`` (rl-zoo3 / SB3 logs) > ``runs`` (the ``Run`` record).

The analysis reads files only; it never imports an engine.
"""

from clipdecay.analysis.claims import PAPER_CLAIMS, Claim, judge_claims
from clipdecay.analysis.comparisons import (
    aggregate_estimates,
    compare_schedules,
    group_differences,
    run_percentiles,
    score_matrices,
    summarize,
)
from clipdecay.analysis.load import load_run_dir, load_runs
from clipdecay.analysis.metrics import (
    METRICS,
    curve_mean,
    evaluation_metrics,
    last_episodes_mean_at,
    metrics_table,
    run_metrics,
)
from clipdecay.analysis.render import table1_latex, table1_markdown
from clipdecay.analysis.report import FORMATS, build_report
from clipdecay.analysis.runs import ExcludedRun, LoadedRuns, Run
from clipdecay.analysis.stats import (
    bootstrap_difference_ci,
    bootstrap_mean_ci,
    interquartile_mean,
    interval_estimates,
    minmax_normalize,
    probability_of_improvement,
    stratified_bootstrap_ci,
    stratified_resamples,
)
from clipdecay.analysis.table import paper_table1, read_table1_csv, reference_check, table1_cells
from clipdecay.analysis.zoo import load_zoo_run

__all__ = [
    "PAPER_CLAIMS",
    "Claim",
    "judge_claims",
    "ExcludedRun",
    "LoadedRuns",
    "Run",
    "load_run_dir",
    "load_runs",
    "load_zoo_run",
    "METRICS",
    "curve_mean",
    "evaluation_metrics",
    "last_episodes_mean_at",
    "metrics_table",
    "run_metrics",
    "FORMATS",
    "build_report",
    "aggregate_estimates",
    "bootstrap_difference_ci",
    "bootstrap_mean_ci",
    "interquartile_mean",
    "interval_estimates",
    "probability_of_improvement",
    "stratified_bootstrap_ci",
    "stratified_resamples",
    "compare_schedules",
    "group_differences",
    "minmax_normalize",
    "run_percentiles",
    "score_matrices",
    "summarize",
    "paper_table1",
    "read_table1_csv",
    "reference_check",
    "table1_cells",
    "table1_latex",
    "table1_markdown",
]
