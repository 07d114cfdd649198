"""``clipdecay report``: Table 1 beside the paper, verdicts on its claims, figures, report.html.

``build_report`` loads every run under a folder (``load``), groups them by ``suite/engine`` and
computes every table (``build``), and writes (``render``):

* ``md``:   ``table.md``  (every table, the verdicts, links to the figures, the exclusions)
* ``html``: ``report.html`` (the same document, figures embedded as base64 PNG so no server is needed,
  and the per-run inventory tables)
* ``csv``:  ``table1.csv``, ``verdicts.csv``, ``aggregates.csv``, ``normalization_bounds.csv``,
  ``runs.csv``, ``excluded.csv``, ``versus_constant.csv``; with several groups ``differences.csv``; with ``authors``
  ``authors_percentiles.csv``; with ``reference`` ``reference_check.csv``; with ``preregistered``
  ``confirmatory.csv``, ``claims.csv``, ``power.csv``, ``stability.csv``, ``failure_rates.csv``,
  ``other_readings.csv``
* ``tex``:  ``table1.tex`` (one LaTeX table per group)

Markdown and HTML are rendered from one document (``build.document``: headings, paragraphs, tables,
figures). Figures (PNG and SVG) always go to ``figures/``.

Optional inputs: ``authors``, a folder of the paper authors' rl-zoo runs, drawn over our learning
curves and placed among our seeds; ``reference``, a committed ``table1.csv`` whose intervals our
means are checked against; ``preregistered``, the pre-registration (``docs/preregistration.md``),
whose hypotheses are tested on the runs of its ``runs`` root, in a confirmatory section that opens
the report. Each is read and checked before anything is written.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from clipdecay.analysis.build import (
    analyze,
    csv_tables,
    document,
    excluded_summary,
    in_study_order,
    table1_caption,
    write_figures,
)
from clipdecay.analysis.confirmatory_section import ConfirmatoryAnalysis, analyze_confirmatory
from clipdecay.analysis.load import load_runs
from clipdecay.analysis.preregistration import Preregistration, read_preregistration
from clipdecay.analysis.render import html_document, markdown_document, table1_latex, write_csvs
from clipdecay.analysis.runs import LoadedRuns
from clipdecay.analysis.stats import AGGREGATE_REPS, BOOTSTRAP_REPS, DEFAULT_SEED
from clipdecay.analysis.table import read_table1_csv

FORMATS: tuple[str, ...] = ("md", "html", "csv", "tex")
FIGURE_FORMATS = frozenset({"md", "html"})
"""The formats whose documents show the figures: only with one of them are the figures drawn."""


class ReportInputError(ValueError):
    """An optional input of ``build_report`` that cannot be used; the message starts with the
    parameter's name, which is also the name of the ``clipdecay report`` option (``--authors``)."""

    def __init__(self, argument: str, path: Path, problem: str):
        super().__init__(f"{argument} {path}: {problem}")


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


def build_report(
    runs_dir: Path,
    out_dir: Path,
    formats: Sequence[str] = FORMATS,
    *,
    schedule_labels: Mapping[str, str] | None = None,
    authors: Path | None = None,
    reference: Path | None = None,
    preregistered: Path | None = None,
    seed: int = DEFAULT_SEED,
    reps: int = BOOTSTRAP_REPS,
    aggregate_reps: int = AGGREGATE_REPS,
) -> dict[str, Path]:
    """Load the runs under ``runs_dir`` and write the report into ``out_dir``.

    :param runs_dir: a folder of clipdecay run directories and/or SB3 / rl-zoo3 log folders.
    :param out_dir: where the report goes (created if missing).
    :param formats: among ``md``, ``html``, ``csv``, ``tex``. The figures (``figures/``, PNG and SVG)
        are drawn with ``md`` or ``html``, the documents that show them; ``csv`` and ``tex`` alone
        write tables only.
    :param schedule_labels: schedule per zoo run folder (name or path relative to ``runs_dir``).
    :param authors: a folder of the paper authors' runs (rl-zoo logs, read by ``load_runs``):
        per group, their curves drawn on ours and their percentiles among our seeds.
    :param reference: a ``table1.csv`` of an earlier report: per cell, whether our mean lies
        inside its interval.
    :param preregistered: a pre-registration (``docs/preregistration.md``): its hypotheses tested on the
        runs under its ``runs`` root, the power from those under its ``exploratory`` root (both relative
        to the current directory), in a confirmatory section before the exploratory ones.
    :param seed: seed of every bootstrap (the same runs give the same report).
    :param reps: resamples of the per-cell bootstrap intervals.
    :param aggregate_reps: resamples of the stratified bootstraps (IQM, probability of improvement).
    :returns: written files by kind: ``md`` (table.md), ``html`` (report.html), ``csv``
        (table1.csv), ``tex`` (table1.tex), the other CSV files as ``<name>_csv``, ``figures`` (with
        ``md`` or ``html``).
    :raises ReportInputError: ``authors`` is not a folder with a readable run, ``reference``
        is not a ``table1.csv``, or ``preregistered`` is not a valid pre-registration whose roots
        are folders; raised before anything is written.
    :raises ValueError: an unknown format, or no readable run under ``runs_dir``.
    """
    chosen = parse_formats(formats)
    runs_dir, out_dir = Path(runs_dir), Path(out_dir)
    reference_table = _read_reference(Path(reference)) if reference is not None else None
    prereg = _read_preregistered(Path(preregistered)) if preregistered is not None else None
    if authors is not None and not Path(authors).is_dir():
        raise ReportInputError("authors", authors, "not a directory" if Path(authors).exists() else "no such directory")
    loaded = load_runs(runs_dir, schedule_labels)
    if not loaded.runs:
        raise ValueError(f"{runs_dir}: no readable runs{excluded_summary(loaded)}")
    authors_loaded = load_runs(Path(authors)) if authors is not None else None
    if authors_loaded is not None and not authors_loaded.runs:
        raise ReportInputError("authors", authors, f"no readable runs{excluded_summary(authors_loaded)}")
    confirmatory = _confirmatory(prereg, Path(preregistered), runs_dir, loaded) if prereg is not None else None
    contents = analyze(loaded, authors_loaded, reference_table, seed, reps, aggregate_reps, confirmatory)

    out_dir.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    if FIGURE_FORMATS & set(chosen):  # the tables alone (csv, tex) are written without drawing a figure
        written["figures"] = out_dir / "figures"
        write_figures(contents, written["figures"])
    blocks = document(contents)
    if "md" in chosen:
        written["md"] = _write(out_dir / "table.md", markdown_document(blocks, out_dir))
    if "html" in chosen:
        written["html"] = _write(out_dir / "report.html", html_document(blocks))
    if "csv" in chosen:
        written.update(write_csvs(out_dir, csv_tables(contents)))
    if "tex" in chosen:
        analyses = in_study_order(contents.analyses)
        tex = "\n".join(table1_latex(analysis.cells, table1_caption(analysis)) for analysis in analyses)
        written["tex"] = _write(out_dir / "table1.tex", tex)
    return written


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _read_reference(path: Path) -> pd.DataFrame:
    try:
        return read_table1_csv(path)
    except ValueError as err:
        raise ReportInputError("reference", path, str(err)) from None


def _read_preregistered(path: Path) -> Preregistration:
    """The pre-registration, checked, with its ``runs`` and ``exploratory`` roots existing folders."""
    if not path.is_file():
        raise ReportInputError("preregistered", path, "no such file")
    try:
        prereg = read_preregistration(path)
    except ValueError as err:
        raise ReportInputError("preregistered", path, str(err)) from None
    for name in ("runs", "exploratory"):
        root = Path(getattr(prereg, name))
        if not root.is_dir():
            problem = "not a directory" if root.exists() else "no such directory"
            raise ReportInputError("preregistered", path, f"field '{name}' is '{root}': {problem}")
    return prereg


def _confirmatory(prereg: Preregistration, source: Path, runs_dir: Path, loaded: LoadedRuns) -> ConfirmatoryAnalysis:
    """The confirmatory round on the runs of the pre-registration's roots (the exploratory root read once
    when it is ``runs_dir``)."""
    exploratory = Path(prereg.exploratory)
    same = exploratory.resolve() == runs_dir.resolve()
    exploratory_loaded = loaded if same else load_runs(exploratory)
    return analyze_confirmatory(prereg, source, load_runs(Path(prereg.runs)), exploratory_loaded)
