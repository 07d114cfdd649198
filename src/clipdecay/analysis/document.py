"""The report as a document: one list of blocks (headings, paragraphs, tables, figures).

``build.document`` makes the list; ``render`` writes it as ``table.md`` and ``report.html``, so the
two formats hold the same document.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import pandas as pd


@dataclass(frozen=True)
class Heading:
    """A section heading (level 1 to 3); ``detail``: the heading of a ``detail`` table (see ``Table``)."""

    text: str
    level: int
    detail: bool = False


@dataclass(frozen=True)
class Paragraph:
    """A paragraph of plain text; ``note``: set off as a note (a box in HTML); ``code``: parts of the
    text that are paths or file names, shown as code."""

    text: str
    note: bool = False
    code: tuple[str, ...] = ()


@dataclass(frozen=True)
class Table:
    """A table; ``detail``: a long per-run table that only ``report.html`` holds (``table.md`` is the
    summary, README "The report")."""

    frame: pd.DataFrame
    detail: bool = False


@dataclass(frozen=True)
class Table1:
    """Table 1 of one group (``table.table1_markdown`` / ``table1_html`` render its cells)."""

    cells: pd.DataFrame


@dataclass(frozen=True)
class Figure:
    """A figure: ``name`` (the HTML alt text), its files (``png``, ``svg``) and its caption."""

    name: str
    paths: Mapping[str, Path]
    caption: str


Block = Heading | Paragraph | Table | Table1 | Figure
