"""The confirmatory round (clipdecay.analysis.confirmatory): the pre-registration's yaml block, the
one-sided tests on hand-computed values and against scipy, Holm's correction, the tables and verdicts
on small hand-made run tables, and the whole family on a stand-in table in the format of
results/report/runs.csv."""

from __future__ import annotations

import ast
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.stats

import clipdecay.analysis.confirmatory as confirmatory_module
import clipdecay.analysis.power as power_module
from clipdecay.analysis.confirmatory import (
    CONTRADICTED,
    HOLDS,
    NOT_TESTED,
    UNRESOLVED,
    claim_verdicts,
    confirmatory_table,
    failure_rates,
    fisher_test,
    holm_adjust,
    one_sample_test,
    power_table,
    read_preregistration,
    stability_figure,
    stability_sizes,
    stability_table,
    welch_test,
    wilson_interval,
    write_confirmatory,
)
from clipdecay.analysis.power import welch_power

ROOT = Path(__file__).resolve().parents[1]
PREREGISTRATION = ROOT / "docs" / "preregistration.md"
Z = scipy.stats.norm.ppf(0.975)

HEADER = """runs: confirmatory
exploratory: results
engine: jax
alpha: 0.05
correction: holm
power: 0.8
seeds:
  fresh: [100, 104]
  short: [100, 102]
hypotheses:
"""


def write_prereg(tmp_path: Path, hypotheses: str, header: str = HEADER) -> Path:
    path = tmp_path / "prereg.md"
    path.write_text(
        f"# A pre-registration\n\n```sh\necho not yaml\n```\n\n```yaml\n{header}{hypotheses}```\n\nAfter.\n"
    )
    return path


def flow(**fields: object) -> str:
    """One hypothesis as a line of the yaml block, its fields in the order given."""
    return "  - {" + ", ".join(f"{key}: {value}" for key, value in fields.items()) + "}\n"


WELCH_FIELDS = {"claim": "lin-best", "suite": "s", "env": "E", "reading": "mean_all", "test": "welch"}
WELCH = flow(id="A1", **WELCH_FIELDS, schedule="lin", versus="con", direction="greater", seeds="fresh")


def runs_table(
    cells: dict[tuple[str, str, str], list[float]], first_seed: int = 100, engine: str = "jax"
) -> pd.DataFrame:
    """A per-run table: ``cells`` maps (suite, env, schedule) to one reading per seed from ``first_seed``;
    mean_all and last100 both take the reading."""
    rows = [
        {
            "group": f"{suite}/{engine}",
            "suite": suite,
            "engine": engine,
            "env_id": env,
            "schedule": schedule,
            "seed": first_seed + i,
            "mean_all": value,
            "last100": value,
        }
        for (suite, env, schedule), values in cells.items()
        for i, value in enumerate(values)
    ]
    return pd.DataFrame(rows)


# --- The pre-registration -------------------------------------------------------------------------


def test_the_committed_preregistration_reads_as_thirty_hypotheses() -> None:
    prereg = read_preregistration(PREREGISTRATION)
    assert [h.id for h in prereg.hypotheses] == [f"H{i:02d}" for i in range(1, 31)]
    assert (prereg.runs, prereg.exploratory, prereg.engine) == ("confirmatory", "results", "jax")
    assert (prereg.alpha, prereg.correction, prereg.power) == (0.05, "holm", 0.8)
    assert dict(prereg.seeds) == {"classic": (100, 139), "walker": (100, 106)}
    by_id = {h.id: h for h in prereg.hypotheses}
    assert (by_id["H29"].suite, by_id["H29"].versus_suite, by_id["H29"].schedule) == (
        "schedules",
        "paper-modern",
        "kl-adaptive",
    )
    assert by_id["H01"].versus_suite == "paper"
    assert (by_id["H27"].first_seed, by_id["H27"].last_seed, by_id["H27"].seed_count) == (100, 106, 7)
    assert (by_id["H21"].test, by_id["H21"].value, by_id["H21"].versus, by_id["H21"].direction) == (
        "one-sample",
        500.0,
        None,
        "less",
    )
    assert (by_id["H30"].test, by_id["H30"].threshold, by_id["H30"].versus) == ("fisher", -400.0, "constant")
    assert [h.id for h in prereg.hypotheses if h.against_claim] == [f"H{i}" for i in range(21, 27)]


@pytest.mark.parametrize(
    ("hypotheses", "message"),
    [
        (
            WELCH.replace("test: welch", "test: wilcoxon"),
            r"A1: field 'test' is 'wilcoxon'; expected one of welch, one-sample, fisher",
        ),
        (
            WELCH.replace("direction: greater", "direction: up"),
            r"A1: field 'direction' is 'up'; expected one of greater, less",
        ),
        (WELCH.replace("versus: con, ", ""), r"A1: field 'versus' is missing; a welch test needs versus"),
        (
            WELCH.replace("seeds: fresh", "seeds: later"),
            r"A1: field 'seeds' is 'later'; expected a key of 'seeds': fresh, short",
        ),
        (WELCH.replace("reading: mean_all", "reading: eval_mean"), r"A1: field 'reading' is 'eval_mean'"),
        (WELCH.replace("claim: lin-best, ", ""), r"A1: field 'claim' is missing"),
        (WELCH.replace("env: E", "envs: E"), r"A1: field 'env' is missing"),
        (WELCH.replace("seeds: fresh", "seeds: fresh, thresold: 3"), r"A1: field 'thresold' is unknown"),
        (WELCH.replace("seeds: fresh", "seeds: fresh, value: 3"), r"A1: field 'value' is not used by a welch test"),
        (WELCH + WELCH, r"A1: field 'id' is used twice"),
        (
            WELCH.replace("test: welch, schedule: lin, versus: con", "test: one-sample, schedule: lin"),
            r"A1: field 'value' is missing; a one-sample test needs value",
        ),
        (
            WELCH.replace("test: welch", "test: fisher"),
            r"A1: field 'threshold' is missing; a fisher test needs versus and threshold",
        ),
        (
            WELCH.replace("test: welch, schedule: lin, versus: con", "test: one-sample, schedule: lin, value: x"),
            r"A1: field 'value' is 'x'; expected a finite number",
        ),
        (
            WELCH.replace(
                "test: welch, schedule: lin, versus: con", "test: one-sample, schedule: lin, value: 5, versus_suite: t"
            ),
            r"A1: field 'versus_suite' needs a comparison arm",
        ),
    ],
)
def test_a_wrong_hypothesis_is_named_with_its_field(tmp_path: Path, hypotheses: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        read_preregistration(write_prereg(tmp_path, hypotheses))


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("alpha: 0.05", "alpha: 5", r"field 'alpha' is 5.0; expected a number between 0 and 1"),
        ("correction: holm", "correction: bonferroni", r"field 'correction' is 'bonferroni'"),
        ("fresh: [100, 104]", "fresh: [104, 100]", r"field 'seeds.fresh' is \[104, 100\]; expected \[first, last\]"),
        ("engine: jax\n", "", r"field 'engine' is missing"),
    ],
)
def test_a_wrong_top_field_is_named(tmp_path: Path, old: str, new: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        read_preregistration(write_prereg(tmp_path, WELCH, HEADER.replace(old, new)))


def test_a_document_needs_exactly_one_yaml_block(tmp_path: Path) -> None:
    path = tmp_path / "two.md"
    path.write_text("```yaml\na: 1\n```\n\n```yaml\nb: 2\n```\n")
    with pytest.raises(ValueError, match="expected exactly one fenced ```yaml block, found 2"):
        read_preregistration(path)


# --- The tests ------------------------------------------------------------------------------------


def test_wilson_interval_by_hand() -> None:
    # k = 0, n = 10: centre = half-width = (z^2 / 2) / (n + z^2) = 0.138767, so [0, 0.277533]
    assert wilson_interval(0, 10) == pytest.approx((0.0, (Z**2) / (10 + Z**2)), abs=1e-12)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.277533), abs=1e-6)
    # k = 5, n = 10: 0.5 -+ z / (n + z^2) * sqrt(n / 4 + z^2 / 4) = 0.5 -+ 0.263406
    half = Z / (10 + Z**2) * math.sqrt(10 / 4 + Z**2 / 4)
    assert wilson_interval(5, 10) == pytest.approx((0.5 - half, 0.5 + half), abs=1e-12)
    assert wilson_interval(5, 10) == pytest.approx((0.236594, 0.763406), abs=1e-6)
    with pytest.raises(ValueError, match="k = 3, n = 0; expected 0 <= k <= n and n >= 1"):
        wilson_interval(3, 0)


def test_holm_by_hand() -> None:
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1: 0.02, 0.03, 0.06, 0.04 -> running maximum 0.06
    assert holm_adjust([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02], abs=1e-15)
    assert holm_adjust([0.5, 0.6]).tolist() == [1.0, 1.0]  # capped at 1
    adjusted = holm_adjust(np.random.default_rng(3).uniform(size=30))
    raw = np.random.default_rng(3).uniform(size=30)
    order = np.argsort(raw)
    assert np.all(np.diff(adjusted[order]) >= 0) and np.all(adjusted >= raw) and np.all(adjusted <= 1)
    with pytest.raises(ValueError, match="expected a list of numbers in"):
        holm_adjust([0.1, float("nan")])


def test_welch_test_by_hand_and_against_scipy() -> None:
    x, y = [1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 1.0, 1.0]
    # means 2.5 and 0.5, variances 5/3 and 1/3: se = sqrt(5/12 + 1/12) = sqrt(1/2), Welch-Satterthwaite
    # df = 0.5^2 / ((5/12)^2 / 3 + (1/12)^2 / 3) = 4.1538
    se, df = math.sqrt(0.5), 0.25 / ((5 / 12) ** 2 / 3 + (1 / 12) ** 2 / 3)
    result = welch_test(x, y, "greater")
    assert result.estimate == pytest.approx(2.0)
    assert result.p == pytest.approx(scipy.stats.t.sf(2.0 / se, df), rel=1e-10)
    assert (result.ci_low, result.ci_high) == pytest.approx(
        (2.0 - scipy.stats.t.ppf(0.975, df) * se, 2.0 + scipy.stats.t.ppf(0.975, df) * se), rel=1e-10
    )
    assert welch_test(x, y, "less").p == pytest.approx(1 - result.p, rel=1e-10)
    assert welch_test(x, y, "greater").p == scipy.stats.ttest_ind(x, y, equal_var=False, alternative="greater").pvalue
    with pytest.raises(ValueError, match="direction is 'above'; expected one of greater, less"):
        welch_test(x, y, "above")


def test_one_sample_test_by_hand() -> None:
    x = [490.0, 496.0, 500.0, 498.0]  # mean 496, sd sqrt(56/3)
    se = math.sqrt(56 / 3) / 2
    result = one_sample_test(x, 500.0, "less")
    assert result.estimate == pytest.approx(-4.0)
    assert result.p == pytest.approx(scipy.stats.t.cdf(-4.0 / se, 3), rel=1e-10)
    half = scipy.stats.t.ppf(0.975, 3) * se
    assert (result.ci_low, result.ci_high) == pytest.approx((-4.0 - half, -4.0 + half), rel=1e-10)


def test_a_sample_with_no_spread_follows_the_prereg_rule() -> None:
    assert one_sample_test([500.0] * 5, 500.0, "less").p == 1.0  # the mean equals the value
    assert one_sample_test([499.0] * 5, 500.0, "less").p == 0.0  # strictly on the tested side
    assert one_sample_test([501.0] * 5, 500.0, "less").p == 1.0  # on the other side
    flat = one_sample_test([500.0] * 5, 500.0, "less")
    assert (flat.estimate, flat.ci_low, flat.ci_high) == (0.0, 0.0, 0.0)
    assert welch_test([2.0, 2.0], [1.0, 1.0], "greater").p == 0.0
    assert welch_test([1.0, 1.0], [1.0, 1.0], "greater").p == 1.0


def test_fisher_test_by_hand() -> None:
    # 0 of 10 failed against 5 of 10: P(no failure among the first arm's 10 of 20 runs with 5 failures)
    # = C(15, 10) / C(20, 10) = 3003 / 184756
    result = fisher_test(0, 10, 5, 10, "less")
    assert result.p == pytest.approx(3003 / 184756, rel=1e-10)
    assert result.estimate == pytest.approx(-0.5)
    # Newcombe's hybrid interval from the Wilson intervals [0, 0.277533] and [0.236594, 0.763406]
    (lx, ux), (ly, uy) = wilson_interval(0, 10), wilson_interval(5, 10)
    assert result.ci_low == pytest.approx(-0.5 - math.hypot(0.0 - lx, uy - 0.5), rel=1e-12)
    assert result.ci_high == pytest.approx(-0.5 + math.hypot(ux - 0.0, 0.5 - ly), rel=1e-12)
    assert (result.ci_low, result.ci_high) == pytest.approx((-0.763406, -0.117367), abs=1e-6)
    assert fisher_test(0, 10, 5, 10, "greater").p == pytest.approx(1.0)


# --- The table and the verdicts -------------------------------------------------------------------

LAST100_ON_E = {"suite": "s", "env": "E", "reading": "last100"}
# fmt: off
FAMILY = "".join(
    [
        flow(id="B1", **WELCH_FIELDS, schedule="lin", versus="con", direction="greater", seeds="fresh"),
        flow(id="B2", claim="at-ten", **LAST100_ON_E, test="one-sample", schedule="con", value=10, direction="less",
             seeds="fresh"),
        flow(id="B3", claim="lin-fails-less", **LAST100_ON_E, test="fisher", schedule="lin", versus="con", threshold=5,
             direction="less", seeds="fresh"),
        flow(id="B4", **{**WELCH_FIELDS, "env": "F"}, schedule="lin", versus="con", direction="greater", seeds="fresh"),
        flow(id="B5", **{**WELCH_FIELDS, "claim": "other-suite", "suite": "t"}, versus_suite="s", schedule="kl",
             versus="con", direction="greater", seeds="short"),
    ]
)
# fmt: on


def family_runs() -> pd.DataFrame:
    runs = runs_table(
        {
            ("s", "E", "lin"): [20.0, 21.0, 22.0, 23.0, 24.0],
            ("s", "E", "con"): [1.0, 2.0, 3.0, 9.0, 10.0, 99.0],  # seed 105 lies outside the range
            ("s", "F", "lin"): [5.0],  # one run: B4 cannot be tested
            ("s", "F", "con"): [1.0, 2.0],
            ("t", "E", "kl"): [30.0, 31.0, 32.0],
        }
    )
    other_engine = runs_table({("s", "E", "lin"): [-1e6, -1e6, -1e6]}, engine="sb3")
    no_reading = runs_table({("t", "E", "kl"): [np.nan]}, first_seed=103)
    return pd.concat([runs, other_engine, no_reading], ignore_index=True)


def test_the_table_tests_each_hypothesis_on_its_own_runs(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, FAMILY))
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
    prereg = read_preregistration(write_prereg(tmp_path, FAMILY))
    rates = failure_rates(prereg, family_runs())
    # task E's suites in the family: s and t; threshold 5 on last100, seeds 100-104
    assert rates[["suite", "schedule", "n", "failed"]].values.tolist() == [
        ["s", "con", 5, 3],
        ["s", "lin", 5, 0],
        ["t", "kl", 3, 0],
    ]
    assert rates.loc[0, ["rate", "ci_low", "ci_high"]].tolist() == pytest.approx([0.6, *wilson_interval(3, 5)])


def test_power_rows_invert_the_power_at_the_planned_seeds(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, FAMILY))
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
    png = stability_figure(table, tmp_path / "figure" / "stability.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5_000


def test_the_figure_leaves_out_what_was_not_tested(tmp_path: Path) -> None:
    prereg = read_preregistration(write_prereg(tmp_path, FAMILY))
    table = stability_table(prereg, family_runs(), family_runs().assign(seed=lambda r: r["seed"] - 100))
    assert table[table["id"] == "B4"]["estimate"].isna().all()
    png = stability_figure(table, tmp_path / "stability.png", columns=2)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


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


def test_write_confirmatory_writes_every_table(standin: tuple[pd.DataFrame, pd.DataFrame], tmp_path: Path) -> None:
    runs, exploratory = standin
    prereg = read_preregistration(PREREGISTRATION)
    paths = write_confirmatory(prereg, runs, exploratory, tmp_path / "out")
    assert [p.name for p in paths] == [
        "confirmatory.csv",
        "claims.csv",
        "power.csv",
        "stability.csv",
        "failure_rates.csv",
        "confirmatory.md",
        "stability.png",
    ]
    assert all(p.exists() and p.stat().st_size > 0 for p in paths)
    written = pd.read_csv(paths[0])
    assert len(written) == 30
    assert all(float(f"{p:.3g}") == p for p in written["p"]) and not written["p"].isna().any()
    power = pd.read_csv(paths[2]).set_index("id")
    assert power.loc["H27", "n_planned"] == 7 and power.loc["H01", "n_planned"] == 40
    stability = pd.read_csv(paths[3])
    assert sorted(stability[stability["id"] == "H27"]["size"]) == [3, 5, 7, 10]  # 10: the exploratory row
    markdown = paths[5].read_text()
    assert "| H30 |" in markdown and "## Claims" in markdown and "stability.png" in markdown


def test_the_modules_import_no_other_clipdecay_module() -> None:
    # they must survive a restructuring of the analysis package: numpy, pandas, scipy, matplotlib,
    # yaml and the standard library only (confirmatory may import power)
    allowed = {"numpy", "pandas", "scipy", "matplotlib", "yaml", "__future__", *sys.stdlib_module_names}
    for module, own in ((confirmatory_module, {"clipdecay.analysis.power"}), (power_module, set())):
        tree = ast.parse(Path(module.__file__).read_text())
        imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
        imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
        outside = {name for name in imported if name.split(".")[0] not in allowed and name not in own}
        assert not outside, f"{module.__name__} imports {outside}"
