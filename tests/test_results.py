"""The committed results: the report in results/report is the one the committed runs give.

Rebuilt as docs/results.md says (``clipdecay report results --out results/report --authors
../shared/paper/authors-logs/ppo --preregistered docs/preregistration.md``); every bootstrap is
seeded, so the numbers must match to the last digit. A run added to results/ or confirmatory/
without rebuilding the report fails here."""

from pathlib import Path

import pytest

from clipdecay.analysis import build_report

REPO = Path(__file__).resolve().parents[1]
AUTHORS = REPO.parent / "shared" / "paper" / "authors-logs" / "ppo"  # beside the clone, as in CI
COMPARED = (
    "table1.csv",
    "verdicts.csv",
    "aggregates.csv",
    "versus_constant.csv",
    "authors_percentiles.csv",
    "runs.csv",
    "excluded.csv",
    # the pre-registered round, from the runs of confirmatory/
    "confirmatory.csv",
    "claims.csv",
    "power.csv",
    "failure_rates.csv",
    "stability.csv",
    "other_readings.csv",
)


@pytest.mark.slow
def test_the_committed_report_is_current_for_the_committed_runs(tmp_path, monkeypatch) -> None:
    if not AUTHORS.is_dir():
        pytest.skip(f"the paper authors' logs are not at {AUTHORS} (CI and the team's machines have them there)")
    monkeypatch.chdir(REPO)  # the paths in runs.csv are as the README's command prints them
    build_report(
        Path("results"),
        tmp_path,
        formats=["csv"],
        authors=Path("../shared/paper/authors-logs/ppo"),
        preregistered=Path("docs/preregistration.md"),
    )
    for name in COMPARED:
        committed = (REPO / "results" / "report" / name).read_text()
        assert (tmp_path / name).read_text() == committed, (
            f"results/report/{name} is stale: rerun `clipdecay report results --out results/report "
            "--authors ../shared/paper/authors-logs/ppo --preregistered docs/preregistration.md` and commit it"
        )
