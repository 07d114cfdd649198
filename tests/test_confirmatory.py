"""The confirmatory round's tables (clipdecay.analysis.confirmatory): the tables and verdicts on small
hand-made run tables, and the whole family on a stand-in table in the format of results/report/runs.csv."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import clipdecay.analysis.power as power_module
from analysis_inputs import CONFIRMATORY_FAMILY, WELCH, family_runs, runs_table, write_prereg
from clipdecay.analysis.confirmatory import (
    CONTRADICTED,
    HOLDS,
    NOT_TESTED,
    P_COLUMNS,
    UNRESOLVED,
    claim_verdicts,
    confirmatory_table,
    confirmatory_tables,
    failure_rates,
    other_readings_table,
    power_table,
    stability_sizes,
    stability_table,
)
from clipdecay.analysis.power import welch_power
from clipdecay.analysis.preregistration import read_preregistration
from clipdecay.analysis.render import rounded_numbers
from clipdecay.analysis.stats import fisher_test, holm_adjust, one_sample_test, welch_test, wilson_interval

ROOT = Path(__file__).resolve().parents[1]
PREREGISTRATION = ROOT / "docs" / "preregistration.md"


# --- The table and the verdicts -------------------------------------------------------------------


def test_the_table_tests_each_hypothesis_on_its_own_runs(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, CONFIRMATORY_FAMILY))
    table = confirmatory_table(prereg, family_runs()).set_index("id")
    lin, con = [20.0, 21.0, 22.0, 23.0, 24.0], [1.0, 2.0, 3.0, 9.0, 10.0]
    welch = welch_test(lin, con, "greater")
    assert table.loc["B1", ["n_schedule", "n_versus"]].tolist() == [5, 5]  # sb3's runs and seed 105 are left out
    assert table.loc["B1", ["estimate", "ci_low", "ci_high", "p"]].tolist() == pytest.approx(
        [welch.estimate, welch.ci_low, welch.ci_high, welch.p]
    )
    one = one_sample_test(con, 10.0, "less")
    assert table.loc["B2", ["estimate", "p", "versus_mean"]].tolist() == pytest.approx([one.estimate, one.p, 10.0])
    assert pd.isna(table.loc["B2", "n_versus"]) and bool(table.loc["B2", "against_claim"])
    # lin fails (reading < 5) 0 of 5 times, con 3 of 5
    fisher = fisher_test(0, 5, 3, 5, "less")
    assert table.loc["B3", ["schedule_mean", "versus_mean", "estimate", "p"]].tolist() == pytest.approx(
        [0.0, 0.6, -0.6, fisher.p]
    )
    assert table.loc["B4", "verdict"] == NOT_TESTED and table.loc["B4", "p"] == 1.0
    assert (
        table.loc["B4", "reason"]
        == "1 run(s) of s/jax/F/lin with mean_all at seeds 100-104 (at least 2 per arm needed)"
    )
    assert table.loc["B4", ["n_schedule", "n_versus"]].tolist() == [1, 2]
    # the comparison arm of B5 comes from suite s; kl's seed without a reading is left out
    assert table.loc["B5", ["n_schedule", "n_versus", "versus_mean"]].tolist() == [3, 3, 2.0]
    # Holm over all five rows, the untested one included with p = 1
    assert table["p_holm"].tolist() == pytest.approx(holm_adjust(table["p"].tolist()).tolist())
    assert table["p_holm"].min() == pytest.approx(5 * table["p"].min())
    assert table["holds"].tolist() == (table["p_holm"] <= 0.05).tolist()
    assert table.loc["B1", "verdict"] == HOLDS


def test_verdicts_read_holm_then_the_interval(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, WELCH))
    far_below = runs_table(
        {("s", "E", "lin"): [1.0, 2.0, 3.0, 1.5, 2.5], ("s", "E", "con"): [10.0, 11.0, 12.0, 10.5, 11.5]}
    )
    close = runs_table({("s", "E", "lin"): [1.0, 2.0, 3.0, 1.5, 2.5], ("s", "E", "con"): [1.1, 2.0, 2.9, 1.5, 2.4]})
    assert confirmatory_table(prereg, far_below)["verdict"].item() == CONTRADICTED
    assert confirmatory_table(prereg, close)["verdict"].item() == UNRESOLVED


def test_a_seed_run_twice_is_an_error(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, WELCH))
    runs = runs_table({("s", "E", "lin"): [1.0, 2.0, 3.0], ("s", "E", "con"): [1.0, 2.0]})
    twice = pd.concat([runs, runs.iloc[[0]]], ignore_index=True)
    with pytest.raises(ValueError, match=r"hypothesis A1: runs hold seed\(s\) \[100\] of s/jax/E/lin more than once"):
        confirmatory_table(prereg, twice)
    with pytest.raises(ValueError, match="column 'mean_all' is missing"):
        confirmatory_table(prereg, runs.drop(columns="mean_all"))


def verdict_rows(*rows: tuple[str, str, str, bool]) -> pd.DataFrame:
    return pd.DataFrame(
        [{"claim": c, "id": i, "verdict": v, "holds": v == HOLDS, "against_claim": a} for c, i, v, a in rows]
    )


def test_claim_verdicts_follow_the_prereg() -> None:
    # fmt: off
    table = verdict_rows(
        ("best", "H1", HOLDS, False), ("best", "H2", HOLDS, False),
        ("mixed", "H3", HOLDS, False), ("mixed", "H4", UNRESOLVED, False),
        ("refuted", "H5", HOLDS, False), ("refuted", "H6", CONTRADICTED, False),
        ("equal", "H7", UNRESOLVED, True), ("equal", "H8", UNRESOLVED, True),
        ("unequal", "H9", UNRESOLVED, True), ("unequal", "H10", HOLDS, True),
        ("partial", "H11", HOLDS, False), ("partial", "H12", NOT_TESTED, False),
    )
    # fmt: on
    claims = claim_verdicts(table).set_index("claim")
    assert list(claims.index) == ["best", "mixed", "refuted", "equal", "unequal", "partial"]
    assert claims["verdict"].to_dict() == {
        "best": HOLDS,
        "mixed": UNRESOLVED,
        "refuted": CONTRADICTED,
        "equal": UNRESOLVED,  # a test against the claim that does not reject cannot confirm it
        "unequal": CONTRADICTED,  # a test against the claim that holds refutes it
        "partial": NOT_TESTED,
    }
    assert claims.loc["unequal", "reason"] == "against the claim: H10"
    assert claims.loc["best", ["hold", "of", "hypotheses"]].tolist() == [2, 2, "H1, H2"]


def test_failure_rates_describe_every_schedule_of_the_task(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, CONFIRMATORY_FAMILY))
    rates = failure_rates(prereg, family_runs())
    # task E's suites in the family: s and t; threshold 5 on last100, seeds 100-104
    assert rates[["suite", "schedule", "n", "failed"]].values.tolist() == [
        ["s", "con", 5, 3],
        ["s", "lin", 5, 0],
        ["t", "kl", 3, 0],
    ]
    assert rates.loc[0, ["rate", "ci_low", "ci_high"]].tolist() == pytest.approx([0.6, *wilson_interval(3, 5)])


def test_power_rows_invert_the_power_at_the_planned_seeds(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, CONFIRMATORY_FAMILY))
    exploratory = family_runs().assign(seed=lambda r: r["seed"] - 100)  # the same values at seeds 0-5
    power = power_table(prereg, exploratory).set_index("id")
    sd_x, sd_y = np.std([20, 21, 22, 23, 24], ddof=1), np.std([1, 2, 3, 9, 10, 99], ddof=1)
    assert power.loc["B1", ["sd_schedule", "sd_versus", "n_planned"]].tolist() == pytest.approx([sd_x, sd_y, 5])
    strict = 0.05 / 5
    assert power.loc["B1", "alpha_strict"] == pytest.approx(strict)
    assert float(welch_power(power.loc["B1", "detectable_strict"], sd_x, sd_y, 5, 5, strict)) == pytest.approx(
        0.8, abs=1e-6
    )
    assert power.loc["B1", "detectable_alpha"] < power.loc["B1", "detectable_strict"]
    effect = np.mean([20, 21, 22, 23, 24]) - np.mean([1, 2, 3, 9, 10, 99])  # 1.33, against sd 39.5
    assert power.loc["B1", "exploratory_estimate"] == pytest.approx(effect)
    needed = int(power.loc["B1", "seeds_strict"])
    assert float(welch_power(effect, sd_x, sd_y, needed - 1, needed - 1, strict)) < 0.8
    assert float(welch_power(effect, sd_x, sd_y, needed, needed, strict)) >= 0.8
    assert power.loc["B5", "n_planned"] == 3
    assert power.loc["B4", "note"].startswith("1 run(s) of s/jax/F/lin")
    # con's exploratory mean 20.7 lies above 10, the other side of "less": never detected
    assert power.loc["B2", ["seeds_strict", "seeds_alpha"]].tolist() == ["> 10000", "> 10000"]
    # B3's exploratory failure rates: lin 0 of 5, con 3 of 6 (seed 5's 99 passes); exact power
    assert power.loc["B3", ["schedule_mean", "versus_mean", "exploratory_estimate"]].tolist() == pytest.approx(
        [0.0, 0.5, -0.5]
    )
    assert int(power.loc["B3", "seeds_alpha"]) <= int(power.loc["B3", "seeds_strict"])


def test_stability_sizes_come_from_the_seed_range() -> None:
    assert stability_sizes(40) == (5, 10, 20, 40)
    assert stability_sizes(7) == (3, 5, 7)
    assert stability_sizes(100) == (5, 10, 20, 40, 100)


def test_stability_uses_the_first_seeds_in_order(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, WELCH))
    lin, con = [5.0, 1.0, 2.0, 9.0, 8.0], [1.0, 2.0, 0.0, 3.0, 1.0]
    runs = runs_table({("s", "E", "lin"): lin, ("s", "E", "con"): con})
    exploratory = runs_table({("s", "E", "lin"): [1.0, 2.0, 3.0], ("s", "E", "con"): [0.0, 1.0, 1.0]}, first_seed=0)
    table = stability_table(prereg, runs, exploratory, sizes=(3, 5))
    # a 5-seed range holds fewer than three of the sizes: 3, 4, 5
    assert table[["draw", "size", "seeds", "n_schedule"]].values.tolist() == [
        ["exploratory", 10, "0-9", 3],
        ["confirmatory", 3, "100-102", 3],
        ["confirmatory", 4, "100-103", 4],
        ["confirmatory", 5, "100-104", 5],
    ]
    assert table.loc[1, "estimate"] == pytest.approx(welch_test(lin[:3], con[:3], "greater").estimate)
    assert table.loc[0, "estimate"] == pytest.approx(2.0 - 2 / 3)


def test_an_untested_hypothesis_has_no_stability_estimate(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, CONFIRMATORY_FAMILY))
    table = stability_table(prereg, family_runs(), family_runs().assign(seed=lambda r: r["seed"] - 100))
    assert table[table["id"] == "B4"]["estimate"].isna().all()


def test_other_readings_are_differences_of_means_without_verdicts(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, WELCH))
    lin, con = [5.0, 1.0, 2.0, 9.0, 8.0], [1.0, 2.0, 0.0, 3.0, 1.0]
    runs = runs_table({("s", "E", "lin"): lin, ("s", "E", "con"): con})
    runs["eval_mean"] = runs["mean_all"] * 2
    runs.loc[runs["schedule"] == "con", "curve_mean"] = [1.0, float("nan"), float("nan"), float("nan"), 2.0]
    table = other_readings_table(prereg, runs).set_index("reading")
    assert sorted(table.index) == ["curve_mean", "eval_mean"]  # eval_last: not in the runs
    doubled = welch_test([2 * v for v in lin], [2 * v for v in con], "greater")
    assert table.loc["eval_mean", ["estimate", "ci_low", "ci_high"]].tolist() == pytest.approx(
        [doubled.estimate, doubled.ci_low, doubled.ci_high]
    )
    assert table.loc["eval_mean", "estimate"] == pytest.approx(2 * (5.0 - 1.4))
    assert table.loc["eval_mean", "tested_reading"] == "mean_all" and table.loc["eval_mean", "reason"] == ""
    assert "p" not in table.columns and "verdict" not in table.columns
    # curve_mean: lin has none, con two: no estimate, and the reason
    assert pd.isna(table.loc["curve_mean", "estimate"])
    assert "0 run(s) of s/jax/E/lin with curve_mean" in table.loc["curve_mean", "reason"]


# --- The whole family ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def standin() -> tuple[pd.DataFrame, pd.DataFrame]:
    """FORMAT CHECK, NOT A RESULT: the exploratory runs (seeds 0-9) relabelled as seeds 100-109 stand in
    for the confirmatory runs, which do not exist yet."""
    exploratory = pd.read_csv(ROOT / "results" / "report" / "runs.csv")
    return exploratory.assign(seed=exploratory["seed"] + 100), exploratory


def test_the_family_on_a_standin_table_has_its_format(standin: tuple[pd.DataFrame, pd.DataFrame]) -> None:
    runs, exploratory = standin
    prereg = read_preregistration(PREREGISTRATION)
    table = confirmatory_table(prereg, runs).set_index("id")
    assert len(table) == 30 and (table["reason"] == "").all()
    assert table.loc[["H27", "H28"], ["n_schedule", "n_versus"]].values.tolist() == [[3, 3], [3, 3]]
    assert (table.drop(index=["H27", "H28"])["n_schedule"] == 10).all()
    # kl-adaptive from the schedules suite against paper-modern's constant
    paper_modern = exploratory[
        (exploratory["suite"] == "paper-modern")
        & (exploratory["engine"] == "jax")
        & (exploratory["env_id"] == "Pendulum-v0")
        & (exploratory["schedule"] == "constant")
    ]
    assert table.loc["H29", "versus_mean"] == pytest.approx(paper_modern["mean_all"].mean())
    assert table.loc["H29", ["n_schedule", "n_versus"]].tolist() == [10, 10]
    assert set(table["verdict"]) <= {HOLDS, CONTRADICTED, UNRESOLVED}
    assert table.loc["H21", "versus_mean"] == 500.0 and pd.isna(table.loc["H21", "n_versus"])
    claims = claim_verdicts(table.reset_index())
    assert len(claims) == 7 and claims["of"].sum() == 30


def test_the_tables_of_the_family_round_to_their_digits(standin: tuple[pd.DataFrame, pd.DataFrame]) -> None:
    runs, exploratory = standin
    prereg = read_preregistration(PREREGISTRATION)
    tables = confirmatory_tables(prereg, runs, exploratory)
    assert list(tables) == ["confirmatory", "claims", "power", "stability", "failure_rates", "other_readings"]
    assert all(not frame.empty for frame in tables.values())
    written = rounded_numbers(tables["confirmatory"], P_COLUMNS)
    assert len(written) == 30
    assert all(float(f"{p:.3g}") == p for p in written["p"]) and not written["p"].isna().any()
    power = tables["power"].set_index("id")
    assert power.loc["H27", "n_planned"] == 7 and power.loc["H01", "n_planned"] == 40
    stability = tables["stability"]
    assert sorted(stability[stability["id"] == "H27"]["size"]) == [3, 5, 7, 10]  # 10: the exploratory row


def test_power_imports_no_other_clipdecay_module() -> None:
    # numpy, scipy and the standard library only; confirmatory's imports are the layers of pyproject.toml
    # (tests/test_layers.py)
    allowed = {"numpy", "scipy", "__future__", *sys.stdlib_module_names}
    tree = ast.parse(Path(power_module.__file__).read_text())
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    outside = {name for name in imported if name.split(".")[0] not in allowed}
    assert not outside, f"{power_module.__name__} imports {outside}"
