"""clipdecay.analysis.render: Table 1 in Markdown and LaTeX, bold where best, text escaped."""

from __future__ import annotations

from analysis_inputs import pendulum_summary
from clipdecay.analysis import render, table


def test_table1_renders_the_best_bold_beside_the_papers_value() -> None:
    cells = table.table1_cells(pendulum_summary())
    markdown = render.table1_markdown(cells)
    assert "**-150.0** [-151.0, -149.0] n=3 · paper -190.14" in markdown
    assert "paper **-170.76**" in markdown
    latex = render.table1_latex(cells, "caption with_underscore & more")
    assert r"\textbf{-150.0}" in latex and r"with\_underscore \& more" in latex
