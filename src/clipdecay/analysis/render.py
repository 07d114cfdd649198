"""The report's writers: the document as Markdown and HTML, Table 1 as Markdown, HTML and LaTeX, tables as CSV.

* ``markdown_document``: ``table.md``, every block but the ``detail`` ones, figures as links.
* ``html_document``: ``report.html``, every block, figures embedded as base64 PNG so no server is
  needed.
* ``table1_markdown``, ``table1_html``, ``table1_latex``: Table 1 of one group, each cell our mean,
  its 95% bootstrap interval and n beside the paper's value, bold where best.
* ``write_csvs``: named DataFrames as CSV files.
* ``text_cells`` and ``rounded_numbers``: a table of numbers as text to a few significant digits (for
  Markdown and HTML) and rounded to the same digits (for CSV), as the confirmatory tables are shown.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Callable, Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from clipdecay.analysis.document import Block, Contents, Heading, Paragraph, Table, Table1
from clipdecay.analysis.metrics import metric
from clipdecay.analysis.table import task_order

# --- Table 1 --------------------------------------------------------------------------------------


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


# --- the document: Markdown ---------------------------------------------------------------------


def markdown_table(frame: pd.DataFrame) -> str:
    """A DataFrame as a Markdown table (cells as text, ``|`` escaped).

    :param frame: the table.
    """

    def cell(value: object) -> str:
        return "" if value is None or (isinstance(value, float) and pd.isna(value)) else str(value).replace("|", "\\|")

    lines = ["| " + " | ".join(map(str, frame.columns)) + " |", "|" + "---|" * len(frame.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def _with_code(text: str, code: Sequence[str], wrap: Callable[[str], str]) -> str:
    """``text`` with each of ``code`` wrapped by ``wrap`` (``escape`` first applied to the rest by the caller)."""
    for part in dict.fromkeys(code):
        text = text.replace(part, wrap(part))
    return text


def markdown_document(blocks: Sequence[Block], out_dir: Path) -> str:
    """``table.md``: every block but the ``detail`` ones; figures as links to ``figures/``.

    :param blocks: the document (``build.document``).
    :param out_dir: the folder ``table.md`` goes to; figure links are relative to it.
    """
    parts = []
    for block in blocks:
        if isinstance(block, (Heading, Table)) and block.detail:
            continue
        if isinstance(block, Heading):
            parts.append(f"{'#' * block.level} {block.text}\n")
        elif isinstance(block, Contents):
            parts.append("".join(f"- [{text}](#{anchor})\n" for text, anchor in block.entries))
        elif isinstance(block, Paragraph):
            parts.append(_with_code(block.text, block.code, lambda part: f"`{part}`") + "\n")
        elif isinstance(block, Table1):
            parts.append(table1_markdown(block.cells))
        elif isinstance(block, Table):
            parts.append(markdown_table(block.frame))
        else:
            link = block.paths["png"].relative_to(out_dir).as_posix()
            parts.append(f"![{block.caption}]({link})\n\n{block.caption}\n")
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


def _scrolling(table: str) -> str:
    """A table in a box as wide as the page that scrolls sideways when the table is wider."""
    return f'<div class="table-scroll">{table}</div>'


def _image(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def html_document(blocks: Sequence[Block]) -> str:
    """``report.html``: every block, figures embedded, so the page is self-contained.

    :param blocks: the document (``build.document``).
    """

    def esc(text: str) -> str:  # element text: <, > and & escaped; quotes stay as they are
        return html.escape(text, quote=False)

    body = []
    for block in blocks:
        if isinstance(block, Heading):
            anchor = f' id="{html.escape(block.anchor)}"' if block.anchor else ""
            body.append(f"<h{block.level}{anchor}>{esc(block.text)}</h{block.level}>")
        elif isinstance(block, Contents):
            items = "".join(f'<li><a href="#{html.escape(a)}">{esc(text)}</a></li>' for text, a in block.entries)
            body.append(f'<ul class="contents">{items}</ul>')
        elif isinstance(block, Paragraph):
            text = _with_code(esc(block.text), [esc(part) for part in block.code], lambda part: f"<code>{part}</code>")
            body.append(f'<p class="note">{text}</p>' if block.note else f"<p>{text}</p>")
        elif isinstance(block, Table1):
            body.append(_scrolling(table1_html(block.cells)))
        elif isinstance(block, Table):
            body.append(_scrolling(block.frame.to_html(index=False, escape=True, na_rep="", border=0, classes="data")))
        else:
            body.append(
                f'<figure><img alt="{html.escape(block.name)}" src="{_image(block.paths["png"])}">'
                f"<figcaption>{esc(block.caption)}</figcaption></figure>"
            )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>clipdecay report</title>'
        f"<style>{_STYLE}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n"
    )


# --- CSV ------------------------------------------------------------------------------------------


def write_csvs(out_dir: Path, tables: Mapping[str, tuple[str, pd.DataFrame]]) -> dict[str, Path]:
    """Write each table as ``out_dir/<file name>`` (no index column).

    :param out_dir: the folder the files go to (it exists).
    :param tables: per kind (the key of the returned mapping), the file name and the table.
    :returns: the written path per kind.
    """
    written = {}
    for kind, (name, frame) in tables.items():
        frame.to_csv(out_dir / name, index=False)
        written[kind] = out_dir / name
    return written


# --- Numbers to significant digits ----------------------------------------------------------------

SIGNIFICANT_DIGITS = 4
P_DIGITS = 3  # p-values and levels


def _digits(column: str, p_columns: Collection[str]) -> int:
    return P_DIGITS if column in p_columns else SIGNIFICANT_DIGITS


def _cell_text(value: Any, digits: int) -> str:
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, float | np.floating):
        return f"{value:.{digits}g}"
    return str(value)


def text_cells(frame: pd.DataFrame, p_columns: Collection[str] = ()) -> pd.DataFrame:
    """The table as text: numbers to 4 significant digits (those of ``p_columns`` to 3), booleans as
    yes / no, missing values empty.

    :param frame: the table.
    :param p_columns: the columns holding p-values and levels.
    """
    return pd.DataFrame(
        {column: [_cell_text(v, _digits(column, p_columns)) for v in frame[column]] for column in frame.columns},
        columns=frame.columns,
    )


def rounded_numbers(frame: pd.DataFrame, p_columns: Collection[str] = ()) -> pd.DataFrame:
    """The table with its float columns rounded to 4 significant digits (those of ``p_columns`` to 3), for CSV.

    :param frame: the table.
    :param p_columns: the columns holding p-values and levels.
    """
    out = frame.copy()
    for column in out.columns:
        if pd.api.types.is_float_dtype(out[column]):
            digits = _digits(column, p_columns)
            out[column] = out[column].map(lambda v, d=digits: float(f"{v:.{d}g}") if pd.notna(v) else v)
    return out
