"""The pre-registration (clipdecay.analysis.preregistration): the committed document's yaml block, and
every wrong field named with its hypothesis."""

from __future__ import annotations

from pathlib import Path

import pytest

from analysis_inputs import PREREG_HEADER, WELCH, write_prereg
from clipdecay.analysis.preregistration import read_preregistration

ROOT = Path(__file__).resolve().parents[1]
PREREGISTRATION = ROOT / "docs" / "preregistration.md"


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
        read_preregistration(write_prereg(tmp_path, WELCH, PREREG_HEADER.replace(old, new)))


def test_a_document_needs_exactly_one_yaml_block(tmp_path: Path) -> None:
    path = tmp_path / "two.md"
    path.write_text("```yaml\na: 1\n```\n\n```yaml\nb: 2\n```\n")
    with pytest.raises(ValueError, match="expected exactly one fenced ```yaml block, found 2"):
        read_preregistration(path)
