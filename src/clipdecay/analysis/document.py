"""The report as a document: one list of blocks (headings, contents, paragraphs, tables, figures).

``build.document`` makes the list; ``render`` writes it as ``table.md`` and ``report.html``, so the
two formats hold the same document.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import pandas as pd


@dataclass(frozen=True)
class Heading:
    """A section heading (level 1 to 3); ``detail``: the heading of a ``detail`` table (see ``Table``);
    ``anchor``: the target of links to it (``anchor_of(text)``), empty for none."""

    text: str
    level: int
    detail: bool = False
    anchor: str = ""


def anchor_of(text: str) -> str:
    """The anchor GitHub gives a Markdown heading of this text (lower case, every character but
    letters, digits, ``-``, ``_`` and spaces dropped, spaces made ``-``); ``report.html`` gives its
    heading the same ``id``, so one link works in both.

    :param text: the heading's text.
    """
    return re.sub(r"[^\w\- ]", "", text.lower()).replace(" ", "-")


@dataclass(frozen=True)
class Contents:
    """A table of contents: per entry the text of a heading and its ``anchor``."""

    entries: tuple[tuple[str, str], ...]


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
    summary, docs/usage.md, "The report")."""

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


Block = Heading | Contents | Paragraph | Table | Table1 | Figure
