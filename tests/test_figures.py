"""clipdecay.analysis.figures: the confirmatory round's stability figure, drawn from stability tables of
hand-made runs (the report's other figures are checked through the report, tests/test_report.py)."""

from __future__ import annotations

from pathlib import Path

from analysis_inputs import CONFIRMATORY_FAMILY, WELCH, family_runs, runs_table, write_prereg
from clipdecay.analysis.confirmatory import stability_table
from clipdecay.analysis.figures import save_figure, stability_figure
from clipdecay.analysis.preregistration import read_preregistration

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_the_stability_figure_is_a_png(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, WELCH))
    runs = runs_table({("s", "E", "lin"): [5.0, 1.0, 2.0, 9.0, 8.0], ("s", "E", "con"): [1.0, 2.0, 0.0, 3.0, 1.0]})
    exploratory = runs_table({("s", "E", "lin"): [1.0, 2.0, 3.0], ("s", "E", "con"): [0.0, 1.0, 1.0]}, first_seed=0)
    table = stability_table(prereg, runs, exploratory, sizes=(3, 5))
    png = save_figure(stability_figure(table), tmp_path / "figure", "stability")["png"]
    assert png.read_bytes()[:8] == PNG_SIGNATURE and png.stat().st_size > 5_000


def test_the_figure_leaves_out_what_was_not_tested(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, CONFIRMATORY_FAMILY))
    table = stability_table(prereg, family_runs(), family_runs().assign(seed=lambda r: r["seed"] - 100))
    assert table[table["id"] == "B4"]["estimate"].isna().all()
    figure = stability_figure(table, columns=2)
    untested = figure.axes[3]  # B4, the fourth panel
    assert [text.get_text() for text in untested.texts] == ["not tested"]
    assert all(not text.get_text() for ax in figure.axes[:3] for text in ax.texts)
    png = save_figure(figure, tmp_path, "stability")["png"]
    assert png.read_bytes()[:8] == PNG_SIGNATURE
