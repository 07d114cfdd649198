"""The report's confirmatory section (``clipdecay report --preregistered``): the pre-registered round.

* ``analyze_confirmatory``: the confirmatory tables (``confirmatory.confirmatory_tables``) of the
  runs under the pre-registration's ``runs`` root, the power from those under its ``exploratory`` root.
* ``write_confirmatory_figure``: the stability figure into ``figures/``.
* ``confirmatory_blocks``: the section that opens the report, labelled with the runs per arm so far.
* ``confirmatory_csv_tables``: ``confirmatory.csv``, ``claims.csv``, ``power.csv``, ``stability.csv``,
  ``failure_rates.csv`` and ``other_readings.csv``, numbers to 4 significant digits (p-values and levels to 3).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from clipdecay.analysis import figures
from clipdecay.analysis.confirmatory import P_COLUMNS, confirmatory_tables
from clipdecay.analysis.document import Block, Figure, Heading, Paragraph, Table, anchor_of
from clipdecay.analysis.metrics import metrics_table
from clipdecay.analysis.preregistration import Preregistration
from clipdecay.analysis.render import rounded_numbers, text_cells
from clipdecay.analysis.runs import LoadedRuns

CONFIRMATORY_HEADING = "Confirmatory (pre-registered)"
STABILITY_FIGURE = "confirmatory_stability"
HYPOTHESIS_COLUMNS = (
    "id",
    "claim",
    "env",
    "suite",
    "reading",
    "test",
    "schedule",
    "versus",
    "direction",
    "n_schedule",
    "n_versus",
    "estimate",
    "ci_low",
    "ci_high",
    "p",
    "p_holm",
    "verdict",
    "reason",
)
OTHER_READING_COLUMNS = (
    "id",
    "env",
    "suite",
    "schedule",
    "versus",
    "tested_reading",
    "reading",
    "n_schedule",
    "n_versus",
    "estimate",
    "ci_low",
    "ci_high",
    "reason",
)


@dataclass
class ConfirmatoryAnalysis:
    """The confirmatory round as the report shows it.

    :param prereg: the pre-registration.
    :param source: the pre-registration's document.
    :param loaded: the runs under its ``runs`` root.
    :param exploratory: the runs under its ``exploratory`` root (the power analysis reads seeds 0-9).
    :param tables: ``confirmatory.confirmatory_tables`` of these runs, by CSV file name.
    :param figure: the stability figure's files (``png``, ``svg``), once written.
    """

    prereg: Preregistration
    source: Path
    loaded: LoadedRuns
    exploratory: LoadedRuns
    tables: dict[str, pd.DataFrame]
    figure: dict[str, Path] = field(default_factory=dict)


def analyze_confirmatory(
    prereg: Preregistration, source: Path, loaded: LoadedRuns, exploratory: LoadedRuns
) -> ConfirmatoryAnalysis:
    """The confirmatory tables of the loaded runs (no figure yet: ``write_confirmatory_figure``).

    :param prereg: the pre-registration.
    :param source: its document.
    :param loaded: the confirmatory runs (none yet is allowed: every hypothesis is then not tested).
    :param exploratory: the exploratory runs.
    """
    tables = confirmatory_tables(prereg, metrics_table(loaded.runs), metrics_table(exploratory.runs))
    return ConfirmatoryAnalysis(prereg, source, loaded, exploratory, tables)


def write_confirmatory_figure(analysis: ConfirmatoryAnalysis, figure_dir: Path) -> None:
    """Draw the stability figure into ``figure_dir`` (``confirmatory_stability.{png,svg}``) and record its files.

    :param analysis: the confirmatory round (``analyze_confirmatory``).
    :param figure_dir: the report's figure folder.
    """
    analysis.figure = figures.save_figure(
        figures.stability_figure(analysis.tables["stability"]), figure_dir, STABILITY_FIGURE
    )


def runs_per_arm(analysis: ConfirmatoryAnalysis) -> str:
    """``classic 3-5 of 40 (seeds 100-139); walker 0 of 7 (seeds 100-106)``: per seed range of the family,
    the fewest and most runs an arm of its hypotheses has so far, of the range's length.

    :param analysis: the confirmatory round.
    """
    table = analysis.tables["confirmatory"]
    parts = []
    for key, (first, last) in analysis.prereg.seeds.items():
        ids = {h.id for h in analysis.prereg.hypotheses if h.seeds == key}
        if not ids:
            continue
        rows = table[table["id"].isin(ids)]
        counts = [*rows["n_schedule"], *rows["n_versus"].dropna()]
        low, high = int(min(counts)), int(max(counts))
        so_far = str(low) if low == high else f"{low}-{high}"
        parts.append(f"{key} {so_far} of {last - first + 1} (seeds {first}-{last})")
    return "; ".join(parts)


def _versus_text(table: pd.DataFrame) -> pd.Series:
    """The comparison schedule, or the value a one-sample test compares with."""
    return table["versus"].where(table["versus"].notna(), table["value"].map(lambda v: f"{v:g}" if pd.notna(v) else ""))


def _shown(frame: pd.DataFrame) -> Table:
    return Table(text_cells(frame, P_COLUMNS))


def confirmatory_blocks(analysis: ConfirmatoryAnalysis) -> list[Block]:
    """The confirmatory section: the hypotheses with their tests and verdicts, the claims, the power,
    the failure rates, the other readings and the stability figure, each with the rule that reads it.

    :param analysis: the confirmatory round, figure written (``write_confirmatory_figure``).
    """
    prereg, table, tables = analysis.prereg, analysis.tables["confirmatory"], analysis.tables
    runs, source = str(analysis.loaded.root), str(analysis.source)
    blocks: list[Block] = [
        Heading(CONFIRMATORY_HEADING, 2, anchor=anchor_of(CONFIRMATORY_HEADING)),
        Paragraph(
            f"The pre-registered round of {source}: {len(table)} hypotheses on the runs of {runs} "
            f"({len(analysis.loaded.runs)} counted, {len(analysis.loaded.excluded)} excluded), "
            f"n per arm so far: {runs_per_arm(analysis)}. Every section after this one is exploratory.",
            code=(source, runs),
        ),
        Paragraph(
            f"One-sided tests, Holm's correction over the whole family at alpha = {prereg.alpha:g}. A hypothesis "
            "holds when its Holm-adjusted p is at most alpha; it is contradicted when its 95% interval lies "
            "entirely on the other side of 0 (descriptive, unadjusted); otherwise it cannot be told apart at this "
            "power. A hypothesis not tested counts in the family with p = 1. Estimates are schedule minus versus "
            "(failure rates for Fisher; the mean minus the value for one-sample).",
            note=True,
        ),
        Heading("Hypotheses", 3),
        _shown(table.assign(versus=_versus_text(table))[list(HYPOTHESIS_COLUMNS)]),
        Heading("Claims", 3),
        Paragraph(
            "A claim holds when every one of its hypotheses holds. A one-sample hypothesis states its claim's "
            "negation (the mean differs from the value the claim names), so when it holds it contradicts its "
            "claim, and a claim with one can be contradicted but never confirmed.",
            note=True,
        ),
        _shown(tables["claims"]),
        Heading(f"Power (from the exploratory draw of {analysis.exploratory.root})", 3),
        Paragraph(
            f"Smallest effect toward the tested side detected with power {prereg.power:g} at the planned seeds per "
            f"arm, at alpha / {len(table)} (strict) and at alpha, and the seeds per arm the exploratory effect "
            "would need (noncentral t; Fisher rows: exact, by enumeration).",
            note=True,
        ),
        _shown(tables["power"]),
    ]
    if not tables["failure_rates"].empty:
        blocks += [Heading("Failure rates (description, not tests)", 3), _shown(tables["failure_rates"])]
    if not tables["other_readings"].empty:
        other = tables["other_readings"]
        blocks += [
            Heading("Other readings (exploratory, no verdicts)", 3),
            Paragraph(
                "The two-arm hypotheses read on the pre-registration's other readings: schedule minus versus, "
                "the difference of means with its two-sided 95% Welch interval, on the same seeds. They decide "
                "nothing; a reader sees whether the tested reading stands alone.",
                note=True,
            ),
            _shown(other[[c for c in OTHER_READING_COLUMNS if c in other.columns]]),
        ]
    blocks += [
        Heading("Verdict stability", 3),
        Figure(
            "confirmatory stability",
            analysis.figure,
            "Each hypothesis's estimate with its 95% interval on the first n fresh seeds (blue) and on the "
            "exploratory draw (grey); the arrow is the tested side (stability.csv has the numbers).",
        ),
    ]
    return blocks


def confirmatory_csv_tables(analysis: ConfirmatoryAnalysis) -> dict[str, tuple[str, pd.DataFrame]]:
    """The confirmatory CSV files: per kind (``<name>_csv``), the file name and its table, rounded.

    :param analysis: the confirmatory round.
    """
    return {
        f"{name}_csv": (f"{name}.csv", rounded_numbers(frame, P_COLUMNS)) for name, frame in analysis.tables.items()
    }
