"""Rewrite the tables and quoted numbers of the documents from the report's CSVs, so they cannot drift.

A document marks a generated table with two comments; everything between them is this script's::

    <!-- table: verdicts.csv; where group=paper/jax metric=last100; columns env_id as task | verdict -->
    | task | verdict |
    |---|---|
    ...
    <!-- /table -->

and a quoted number the same way, on one line: ``<!-- value: FILE; where ...; TEMPLATE -->...<!-- /value -->``.

The spec after ``table:`` / ``value:`` is clauses separated by ``;``:

* the CSV first: a bare name is a file of the committed report (``results/report/``), a path with a
  ``/`` is relative to the repository's root (``checks/hopper-500k/report/table1.csv``);
* ``where COL=V1,V2 COL=V`` keeps the rows whose column holds one of the values, in the order the
  values are listed (the filters sort the rows, first filter first);
* ``columns TEMPLATE as LABEL | ...``: one column per template, a template being a Python format string
  over the row's columns (``{mean:.1f} [{ci_low:.1f}, {ci_high:.1f}]``); a bare column name is
  ``{name}``, and its label defaults to the template. A missing value (NaN) prints as ``—``;
* or ``rows COL, COL; pivot COL; cell TEMPLATE``: one row per combination of the ``rows`` columns, one
  column per value of the ``pivot`` column, each cell the template over the one row it names;
* for ``value:``, the template alone, over the one row the filters leave.

A template cannot hold ``;`` (it separates the clauses).

    python scripts/doc_tables.py            # rewrite README.md and docs/*.md in place
    python scripts/doc_tables.py --check    # exit 1, listing the blocks that differ from the CSVs
"""

from __future__ import annotations

import argparse
import math
import re
import string
import sys
from pathlib import Path
from typing import Any

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
REPORT = Path("results/report")
DOCUMENTS = ("README.md", "docs/*.md")
CLAUSES = ("where", "columns", "rows", "pivot", "cell")
BLOCK = re.compile(r"(<!-- (table|value): (.*?) -->)(.*?)(<!-- /\2 -->)", re.S)


class SpecError(ValueError):
    """A block's spec names a file, column or row that is not there."""


class _MissingAsDash(string.Formatter):
    def format_field(self, value: Any, format_spec: str) -> str:
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return "—"
        return super().format_field(value, format_spec)


def _fill(template: str, row: pd.Series) -> str:
    if "{" not in template:
        template = "{" + template + "}"
    try:
        return _MissingAsDash().format(template, **row.to_dict())
    except KeyError as missing:
        raise SpecError(f"template {template!r} names column {missing}, not in {list(row.index)}") from None


def _select(root: Path, spec: str) -> tuple[pd.DataFrame, dict[str, str]]:
    """The rows a spec's file and ``where`` clause name, and its other clauses by keyword."""
    name, *clauses = [part.strip() for part in spec.split(";")]
    path = root / (name if "/" in name else REPORT / name)
    if not path.is_file():
        raise SpecError(f"{name}: no such file {path}")
    frame = pd.read_csv(path)
    keyed = {}
    for clause in clauses:
        keyword, _, rest = clause.partition(" ")
        if keyword not in CLAUSES:
            expected = ", ".join(CLAUSES)
            raise SpecError(f"{spec}: unknown clause {keyword!r} (expected one of {expected}; ';' separates clauses)")
        keyed[keyword] = rest.strip()
    order = []
    for condition in keyed.pop("where", "").split():
        column, _, values = condition.partition("=")
        if column not in frame.columns:
            raise SpecError(f"{name}: where names column {column!r}, not in {list(frame.columns)}")
        wanted = values.split(",")
        frame = frame[frame[column].astype(str).isin(wanted)].copy()
        frame[f"_order_{column}"] = frame[column].astype(str).map(wanted.index)
        order.append(f"_order_{column}")
    if frame.empty:
        raise SpecError(f"{spec}: no row matches")
    return frame.sort_values(order, kind="stable") if order else frame, keyed


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def render_table(root: Path, spec: str) -> str:
    """The Markdown table a ``table:`` spec describes."""
    frame, keyed = _select(root, spec)
    if "columns" in keyed:
        columns = [part.strip().partition(" as ") for part in keyed["columns"].split(" | ")]
        header = [label or template for template, _, label in columns]
        rows = [[_fill(template, row) for template, _, _ in columns] for _, row in frame.iterrows()]
        return _markdown(header, rows)
    if not {"rows", "pivot", "cell"} <= keyed.keys():
        raise SpecError(f"{spec}: a table needs 'columns', or 'rows', 'pivot' and 'cell'")
    index = [column.strip() for column in keyed["rows"].split(",")]
    pivot = keyed["pivot"]
    across = list(dict.fromkeys(frame[pivot]))
    rows = []
    for key, group in frame.groupby(index, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        cells = []
        for value in across:
            match = group[group[pivot] == value]
            if len(match) > 1:
                raise SpecError(f"{spec}: {len(match)} rows for {key} and {pivot}={value}; filter further")
            cells.append(_fill(keyed["cell"], match.iloc[0]) if len(match) else "—")
        rows.append([str(part) for part in key] + cells)
    return _markdown(index + [str(value) for value in across], rows)


def render_value(root: Path, spec: str) -> str:
    """The text a ``value:`` spec describes: its last clause, over the one row its filters leave."""
    *selection, template = [part.strip() for part in spec.split(";")]
    frame, _ = _select(root, "; ".join(selection))
    if len(frame) != 1:
        raise SpecError(f"{spec}: {len(frame)} rows match, a value needs exactly one")
    return _fill(template, frame.iloc[0])


def render(root: Path, text: str) -> str:
    """``text`` with every marked block re-rendered from its CSV."""

    def block(match: re.Match[str]) -> str:
        opening, kind, spec, _, closing = match.groups()
        if kind == "table":
            return f"{opening}\n{render_table(root, spec)}\n{closing}"
        return f"{opening}{render_value(root, spec)}{closing}"

    return BLOCK.sub(block, text)


def stale_blocks(root: Path, path: Path) -> list[str]:
    """The blocks of the document at ``path`` whose text differs from what the CSVs give now."""
    text = path.read_text()
    stale = []
    for match in BLOCK.finditer(text):
        if render(root, match.group(0)) != match.group(0):
            line = text.count("\n", 0, match.start()) + 1
            stale.append(f"{path.relative_to(root)}:{line}: {match.group(2)}: {match.group(3)}")
    return stale


def documents(root: Path) -> list[Path]:
    """The documents whose blocks this script keeps: README.md and docs/*.md."""
    return sorted(path for pattern in DOCUMENTS for path in root.glob(pattern))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="rewrite nothing; exit 1 listing every stale block")
    parser.add_argument("--root", type=Path, default=ROOT, help="the repository's root (default: this checkout)")
    args = parser.parse_args(argv)
    try:
        if args.check:
            stale = [line for path in documents(args.root) for line in stale_blocks(args.root, path)]
            for line in stale:
                print(f"stale: {line}")
            return 1 if stale else 0
        for path in documents(args.root):
            text = path.read_text()
            rendered = render(args.root, text)
            if rendered != text:
                path.write_text(rendered)
                print(f"rewrote {path.relative_to(args.root)}")
    except SpecError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
