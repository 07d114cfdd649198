"""The report's confirmatory section (``clipdecay report --preregistered``): on hand-made run directories
under a pre-registration's two roots, the written tables hold hand-checkable values, the section opens
the document before the exploratory summary, and a wrong pre-registration is a one-line error before
anything is written."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import scipy.stats

from analysis_inputs import PREREG_HEADER, flow, write_prereg, write_run_dir
from clipdecay import cli
from clipdecay.analysis.report import ReportInputError, build_report

CARTPOLE = {"suite": "paper", "env": "CartPole-v1"}
# fmt: off
HYPOTHESES = "".join(
    [
        flow(id="A1", claim="linear-best", **CARTPOLE, reading="mean_all", test="welch", schedule="linear",
             versus="constant", direction="greater", seeds="fresh"),
        flow(id="A2", claim="at-22", **CARTPOLE, reading="last100", test="one-sample", schedule="linear", value=22,
             direction="less", seeds="fresh"),
        flow(id="A3", claim="linear-fails-less", **CARTPOLE, reading="last100", test="fisher", schedule="linear",
             versus="constant", threshold=21, direction="less", seeds="fresh"),
    ]
)
# fmt: on
# Every episode of a run returns the same value, so its mean_all and last100 are that value.
CONFIRMATORY = {"linear": [20.0, 21.0, 22.0, 23.0, 24.0], "constant": [10.0, 11.0, 12.0]}  # seeds 100-
EXPLORATORY = {"linear": [20.0, 22.0, 24.0], "constant": [10.0, 12.0, 14.0]}  # seeds 0-2


def write_roots(base: Path) -> None:
    """``confirmatory/`` (constant's seed 103 still running) and ``results/`` under ``base``."""
    for root, first, values in (("confirmatory", 100, CONFIRMATORY), ("results", 0, EXPLORATORY)):
        for schedule, returns in values.items():
            for k, value in enumerate(returns):
                write_run_dir(base / root, "CartPole-v1", schedule, first + k, [value] * 5, engine="jax")
    write_run_dir(base / "confirmatory", "CartPole-v1", "constant", 103, [13.0] * 5, engine="jax", status=None)


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Path]]:
    base = tmp_path_factory.mktemp("prereg")
    write_roots(base)
    prereg = write_prereg(base, HYPOTHESES)
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(base)  # the roots are relative to the current directory
        written = build_report(
            Path("results"), Path("out"), preregistered=Path(prereg.name), reps=200, aggregate_reps=100
        )
    return base / "out", written


def test_the_confirmatory_table_holds_each_test(report: tuple[Path, dict[str, Path]]) -> None:
    out, written = report
    assert written["confirmatory_csv"] == Path("out/confirmatory.csv")
    table = pd.read_csv(out / "confirmatory.csv").set_index("id")
    linear, constant = CONFIRMATORY["linear"], CONFIRMATORY["constant"]
    # A1: means 22 and 11 over 5 and 3 runs (seed 103 of constant is not done)
    welch = scipy.stats.ttest_ind(linear, constant, equal_var=False, alternative="greater").pvalue
    assert table.loc["A1", ["n_schedule", "n_versus", "schedule_mean", "versus_mean", "estimate"]].tolist() == [
        5,
        3,
        22.0,
        11.0,
        11.0,
    ]
    assert table.loc["A1", "p"] == float(f"{welch:.3g}")
    # A2: linear's mean is 22, the tested value: t = 0, p = 1/2
    assert table.loc["A2", ["estimate", "p"]].tolist() == [0.0, 0.5]
    # A3: below 21, linear fails 1 of 5 (the 20), constant 3 of 3; Fisher's p = C(4,1) C(4,4) / C(8,5) = 1/14
    assert table.loc["A3", ["schedule_mean", "versus_mean", "estimate"]].tolist() == [0.2, 1.0, -0.8]
    assert table.loc["A3", "p"] == float(f"{1 / 14:.3g}")
    # Holm over three: p_A1 * 3, then max(that, 1/14 * 2) = 1/7, then max(1/7, 0.5 * 1) = 0.5
    assert table["p_holm"].tolist() == [float(f"{3 * welch:.3g}"), 0.5, float(f"{1 / 7:.3g}")]
    assert table["verdict"].tolist() == ["holds", "cannot be told apart", "cannot be told apart"]


def test_the_other_tables_hold_the_claims_power_rates_and_stability(report: tuple[Path, dict[str, Path]]) -> None:
    out, _ = report
    claims = pd.read_csv(out / "claims.csv").set_index("claim")
    assert claims["verdict"].to_dict() == {
        "linear-best": "holds",
        "at-22": "cannot be told apart",
        "linear-fails-less": "cannot be told apart",
    }
    rates = pd.read_csv(out / "failure_rates.csv")
    assert rates[["schedule", "n", "failed", "rate"]].values.tolist() == [
        ["constant", 3, 3, 1.0],
        ["linear", 5, 1, 0.2],
    ]
    # the exploratory draw: linear 20, 22, 24 and constant 10, 12, 14, sd 2 each, difference 10
    power = pd.read_csv(out / "power.csv").set_index("id")
    assert power.loc["A1", ["n_exploratory_schedule", "sd_schedule", "sd_versus", "exploratory_estimate"]].tolist() == [
        3,
        2.0,
        2.0,
        10.0,
    ]
    assert power.loc["A1", "n_planned"] == 5
    stability = pd.read_csv(out / "stability.csv")
    a1 = stability[stability["id"] == "A1"]
    # a 5-seed range: the first 3, 4 and 5 seeds, beside the exploratory draw
    assert a1[["draw", "size", "seeds", "n_schedule", "n_versus"]].values.tolist() == [
        ["exploratory", 10, "0-9", 3, 3],
        ["confirmatory", 3, "100-102", 3, 3],
        ["confirmatory", 4, "100-103", 4, 3],
        ["confirmatory", 5, "100-104", 5, 3],
    ]
    assert a1["estimate"].tolist() == [10.0, 21 - 11, 21.5 - 11, 11.0]
    png = out / "figures" / "confirmatory_stability.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_section_opens_the_report_before_the_exploratory_ones(report: tuple[Path, dict[str, Path]]) -> None:
    out, _ = report
    markdown = (out / "table.md").read_text()
    headings = [line for line in markdown.splitlines() if line.startswith("## ")]
    assert headings[:2] == ["## Confirmatory (pre-registered)", "## Summary: the paper's claims (exploratory)"]
    section = markdown[markdown.index("## Confirmatory") : markdown.index("## Summary")]
    assert "3 hypotheses on the runs of `confirmatory` (8 counted, 1 excluded)" in section
    assert "n per arm so far: fresh 3-5 of 5 (seeds 100-104)" in section
    assert "| A3 | linear-fails-less | CartPole-v1 | paper | last100 | fisher | linear | constant | less | 5 | 3 |" in (
        section
    )
    assert "| A2 |" in section and "| 22 |" in section  # a one-sample row shows its value as versus
    assert "\n## Power" not in markdown and "### Power (from the exploratory draw of results)" in section
    assert "### Other readings (exploratory, no verdicts)" in section
    other = pd.read_csv(out / "other_readings.csv")
    assert set(other["id"]) == {"A1", "A3"} and "p" not in other.columns  # the two-arm hypotheses only
    assert set(other["reading"]) <= {"curve_mean", "eval_mean", "eval_last"} and "curve_mean" in set(other["reading"])
    assert "](figures/confirmatory_stability.png)" in section
    html = (out / "report.html").read_text()
    assert html.index('<h2 id="confirmatory-pre-registered">') < html.index("Summary: the paper's claims (exploratory)")


def test_without_a_preregistration_nothing_is_confirmatory(tmp_path: Path) -> None:
    write_roots(tmp_path)
    written = build_report(tmp_path / "results", tmp_path / "out", formats=["md", "csv"], reps=200, aggregate_reps=100)
    assert not any(kind.startswith(("confirmatory", "claims", "power", "stability")) for kind in written)
    markdown = written["md"].read_text()
    assert "Confirmatory" not in markdown and "## Summary: the paper's claims\n" in markdown
    assert not (tmp_path / "out" / "figures" / "confirmatory_stability.png").exists()


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("runs: confirmatory", "runs: missing", "field 'runs' is 'missing': no such directory"),
        ("exploratory: results", "exploratory: elsewhere", "field 'exploratory' is 'elsewhere': no such directory"),
        ("test: welch", "test: wilcoxon", "hypothesis A1: field 'test' is 'wilcoxon'; expected one of"),
        ("alpha: 0.05", "alpha: [0.05", "the yaml block does not parse"),
    ],
)
def test_a_wrong_preregistration_is_a_one_line_error_before_anything_is_written(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    old: str,
    new: str,
    message: str,
) -> None:
    write_roots(tmp_path)
    monkeypatch.chdir(tmp_path)
    prereg = write_prereg(tmp_path, HYPOTHESES.replace(old, new), PREREG_HEADER.replace(old, new))
    assert cli.main(["report", "results", "--out", "out", "--preregistered", prereg.name]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith(f"clipdecay: error: --preregistered {prereg.name}: ") and message in error
    assert len(error.splitlines()) == 1
    assert not (tmp_path / "out").exists()
    with pytest.raises(ReportInputError, match=message):
        build_report(Path("results"), Path("out"), preregistered=Path(prereg.name))


def test_a_missing_preregistration_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_roots(tmp_path)
    missing = tmp_path / "nowhere.md"
    assert cli.main(["report", str(tmp_path / "results"), "--preregistered", str(missing)]) == 2
    assert capsys.readouterr().err.strip() == f"clipdecay: error: --preregistered {missing}: no such file"
