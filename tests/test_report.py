"""clipdecay report: Table 1, verdicts, differences, figures and report.html on hand-made and real runs."""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib import image as mpimg

from analysis_inputs import write_run_dir, write_zoo_run, zoo_returns_in_time_order
from clipdecay import cli, rundir
from clipdecay.analysis.report import build_report

# Per task and schedule, the return of every episode of seed k is base + k (so a run's metrics are
# known exactly); paper-modern adds 10 to every return.
BASES = {
    "CartPole-v1": {"constant": 500.0, "linear": 500.0, "exponential": 500.0},
    "Pendulum-v0": {"constant": -200.0, "linear": -190.0, "exponential": -150.0},
}
SEEDS = (0, 1, 2)
SHIFT = {"paper": 0.0, "paper-modern": 10.0}


@pytest.fixture(scope="module")
def hand_made(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Path]]:
    root = tmp_path_factory.mktemp("runs")
    for suite, shift in SHIFT.items():
        for env_id, schedules in BASES.items():
            for schedule, base in schedules.items():
                for seed in SEEDS:
                    write_run_dir(
                        root,
                        env_id,
                        schedule,
                        seed,
                        [base + seed + shift] * 120,
                        suite=suite,
                        update_timesteps=[300, 600, 900, 1200],
                        total_timesteps=1200,
                        evaluations=[(600, base), (1200, base + 1)],
                    )
    write_run_dir(root, "Pendulum-v0", "linear", 7, [0.0] * 5, status=None)  # incomplete
    write_run_dir(root, "Pendulum-v0", "linear", 8, [0.0] * 5, status="failed")
    out = root / "report"
    return root, build_report(root, out)


def test_report_writes_every_format(hand_made) -> None:
    _, written = hand_made
    for kind in (
        "md",
        "html",
        "csv",
        "tex",
        "runs_csv",
        "verdicts_csv",
        "aggregates_csv",
        "differences_csv",
        "excluded_csv",
    ):
        assert written[kind].is_file() and written[kind].stat().st_size > 0, kind
    assert written["md"].name == "table.md" and written["html"].name == "report.html"
    for group in ("paper_sb3", "paper-modern_sb3"):
        for name in ("learning_curves", "clipping", "iqm", "improvement"):
            for extension in ("png", "svg"):
                assert (written["figures"] / f"{group}_{name}.{extension}").stat().st_size > 1000


def test_table1_cells_hold_mean_interval_n_and_the_papers_value(hand_made) -> None:
    _, written = hand_made
    cells = pd.read_csv(written["csv"]).set_index(["group", "metric", "schedule", "env_id"])
    cell = cells.loc[("paper/sb3", "last100", "exponential", "Pendulum-v0")]
    assert cell["mean"] == pytest.approx(-149.0) and cell["n"] == 3  # seeds give -150, -149, -148
    assert cell["ci_low"] == pytest.approx(-150.0) and cell["ci_high"] == pytest.approx(-148.0)
    assert cell["paper_value"] == -170.76 and bool(cell["best"]) and bool(cell["paper_best"])
    modern = cells.loc[("paper-modern/sb3", "mean_all", "constant", "Pendulum-v0")]
    assert modern["mean"] == pytest.approx(-189.0) and modern["paper_value"] == -629.01
    assert cells.loc[("paper/sb3", "eval_last", "linear", "Pendulum-v0"), "mean"] == pytest.approx(-189.0)
    # every CartPole schedule ties at the maximum: all bold, as in the paper
    assert cells.xs(("paper/sb3", "last100"), level=("group", "metric")).xs("CartPole-v1", level="env_id")["best"].all()
    markdown = written["md"].read_text()
    assert "**-149.0** [-150.0, -148.0] n=3 · paper **-170.76**" in markdown
    assert r"\textbf{-149.0}" in written["tex"].read_text()


def test_verdicts_follow_the_intervals(hand_made) -> None:
    _, written = hand_made
    verdicts = pd.read_csv(written["verdicts_csv"])
    paper = verdicts[verdicts["group"] == "paper/sb3"].set_index(["claim", "env_id", "metric"])["verdict"]
    assert paper[("exponential-best-last100-pendulum", "Pendulum-v0", "last100")] == "supported"
    assert paper[("all-equal-500-last100-cartpole", "CartPole-v1", "last100")] == "supported"
    # linear is not best on Pendulum: exponential's interval lies above it, under every reading
    for reading in ("mean_all", "curve_mean", "eval_mean"):
        assert paper[("linear-best-all-training-classic", "Pendulum-v0", reading)] == "contradicted"
    # on CartPole the three schedules overlap (500 + seed for all): not distinguishable
    assert paper[("linear-best-all-training-classic", "CartPole-v1", "mean_all")] == "not distinguishable"
    # beside each verdict: the differences and probabilities of improvement it rests on
    (row,) = [
        row
        for _, row in verdicts.iterrows()
        if (row["group"], row["claim"]) == ("paper/sb3", "exponential-best-last100-pendulum")
    ]
    assert row["differences"].startswith("exponential − constant +50.0 [")
    assert "; exponential − linear +40.0 [" in row["differences"]
    assert row["improvement"] == (
        "P(exponential > constant) 1.00 [1.00, 1.00]; P(exponential > linear) 1.00 [1.00, 1.00]"
    )
    assert "| probability of improvement [95% CI] |" in written["md"].read_text()
    modern = verdicts[verdicts["group"] == "paper-modern/sb3"].set_index(["claim", "env_id", "metric"])["verdict"]
    assert modern[("all-equal-500-last100-cartpole", "CartPole-v1", "last100")] == "contradicted"  # 510, not 500


def test_differences_between_suites_per_task_and_schedule(hand_made) -> None:
    _, written = hand_made
    differences = pd.read_csv(written["differences_csv"])
    assert set(differences["group"]) == {"paper-modern/sb3"} and set(differences["reference"]) == {"paper/sb3"}
    training = differences[differences["metric"].isin(["mean_all", "curve_mean", "last100"])]
    assert len(training) == 3 * 2 * 3  # readings x tasks x schedules
    np.testing.assert_allclose(training["difference"], 10.0)
    assert (training["ci_low"] <= 10.0).all() and (training["ci_high"] >= 10.0).all()
    evaluations = differences[differences["metric"] == "eval_mean"]
    np.testing.assert_allclose(evaluations["difference"], 0.0)  # evaluations are the same in both suites
    assert not evaluations["distinguishable"].any()


def test_excluded_runs_are_listed_with_their_reason(hand_made) -> None:
    root, written = hand_made
    excluded = pd.read_csv(written["excluded_csv"]).set_index("path")
    assert excluded.loc["paper/sb3/Pendulum-v0/linear/seed_7", "status"] == "incomplete"
    assert excluded.loc["paper/sb3/Pendulum-v0/linear/seed_8", "status"] == "failed"
    runs = pd.read_csv(written["runs_csv"])
    assert len(runs) == 2 * 2 * 3 * len(SEEDS) and 7 not in set(runs["seed"]) and 8 not in set(runs["seed"])
    page = written["html"].read_text()
    assert "seed_7" in page and "no result.json" in page and "RuntimeError: boom" in page
    assert "python 3.11, stable_baselines3 2.9.2" in page  # versions in the inventory


def test_markdown_and_html_are_one_document(hand_made) -> None:
    """table.md and report.html render the same list of sections: the same headings in the same order,
    but for the per-run inventory tables that only the page holds."""
    import re

    _, written = hand_made
    markdown = [line.lstrip("#").strip() for line in written["md"].read_text().splitlines() if line.startswith("#")]
    page = re.findall(r"<h[123][^>]*>(.*?)</h[123]>", written["html"].read_text())
    assert [heading for heading in page if heading not in ("Runs counted", "Metrics per run")] == markdown
    assert {"Figures", "Run inventory", "Excluded runs"} <= set(markdown)


def _level2_headings(markdown: str) -> list[str]:
    return [line[3:] for line in markdown.splitlines() if line.startswith("## ")]


def test_the_report_opens_with_the_verdict_on_each_claim_in_each_group(hand_made) -> None:
    _, written = hand_made
    markdown = written["md"].read_text()
    assert _level2_headings(markdown)[:2] == ["Summary: the paper's claims", "Contents"]
    summary = markdown[markdown.index("## Summary: the paper's claims") : markdown.index("## Contents")]
    rows = [line.strip("|").split(" | ") for line in summary.splitlines() if line.startswith("| ")]
    header, cells = (
        [cell.strip() for cell in rows[0]],
        {row[0].strip(): [c.strip() for c in row[1:]] for row in rows[1:]},
    )
    assert header == ["claim", "paper/sb3", "paper-modern/sb3"]
    # CartPole: 500 + seed for every schedule, so no difference under any of the three readings; Pendulum:
    # exponential's seeds lie above linear's under each of them
    assert (
        cells["linear is best over the entire training on each classic-control task"]
        == ["3 contradicted, 3 not distinguishable"] * 2
    )
    assert cells["exponential is best over the last 100 episodes on Pendulum"] == ["supported"] * 2
    assert cells["all schedules reach the maximum score 500 over the last 100 episodes on CartPole"] == [
        "supported",
        "contradicted",  # paper-modern returns 510
    ]
    # every cell counts the group's verdicts of that claim in verdicts.csv
    verdicts = pd.read_csv(written["verdicts_csv"])
    statements = dict(zip(verdicts["statement"], verdicts["claim"], strict=False))
    assert set(cells) == set(statements)
    for statement, row in cells.items():
        for group, cell in zip(header[1:], row, strict=True):
            found = verdicts[(verdicts["claim"] == statements[statement]) & (verdicts["group"] == group)]
            counted = sum(int(part.split(" ", 1)[0]) for part in cell.split(", ")) if cell[0].isdigit() else 1
            assert counted == len(found), (statement, group)
    page = written["html"].read_text()
    assert page.index("Summary: the paper") < page.index('<ul class="contents">') < page.index('<h2 id="papersb3">')


@pytest.mark.slow
def test_the_groups_come_in_the_studys_order_after_a_table_of_contents(tmp_path: Path) -> None:
    groups = ["mujoco/jax", "zoo/rl-zoo3", "paper-modern/jax", "schedules/jax", "paper/sb3", "mujoco/sb3",
              "paper/jax", "quick/sb3"]  # fmt: skip
    for group in groups:
        suite, engine = group.split("/")
        for seed in (0, 1):
            write_run_dir(tmp_path / "runs", "CartPole-v1", "constant", seed, [400.0 + seed] * 20, suite=suite,
                          engine=engine, total_timesteps=200)  # fmt: skip
    written = build_report(tmp_path / "runs", tmp_path / "report", formats=["md", "html"], reps=100)
    study = ["paper/jax", "paper/sb3", "paper-modern/jax", "schedules/jax", "mujoco/jax", "mujoco/sb3",
             "quick/sb3", "zoo/rl-zoo3"]  # fmt: skip
    markdown = written["md"].read_text()
    headings = _level2_headings(markdown)
    assert headings[:2] == ["Summary: the paper's claims", "Contents"]
    assert headings[2:] == [*study, "Differences between groups", "Run inventory"]
    links = re.findall(r"^- \[(.*?)\]\(#(.*?)\)$", markdown, flags=re.MULTILINE)
    assert [text for text, _ in links] == headings[2:]
    assert dict(links)["paper-modern/jax"] == "paper-modernjax"  # GitHub's anchor of that heading
    page = written["html"].read_text()
    ids = re.findall(r'<h2 id="(.*?)">(.*?)</h2>', page)
    assert [text for _, text in ids] == [headings[0], *headings[2:]]
    assert [f"#{anchor}" for anchor, _ in ids[1:]] == re.findall(r'<li><a href="(.*?)">', page)
    # the one claim on these runs' task, judged in every group, in the same order as the sections
    summary = markdown[markdown.index("## Summary") : markdown.index("## Contents")]
    assert summary.count("| claim | " + " | ".join(study) + " |") == 1


def test_report_html_is_self_contained(hand_made) -> None:
    _, written = hand_made
    page = written["html"].read_text()
    assert page.count("data:image/png;base64,") == 8
    assert 'src="figures/' not in page and "http://" not in page and "https://" not in page


@pytest.mark.slow
def test_report_is_reproducible(hand_made, tmp_path: Path) -> None:
    root, written = hand_made
    again = build_report(root, tmp_path / "again", formats=["csv"])
    for kind in ("csv", "aggregates_csv", "differences_csv"):
        assert again[kind].read_text() == written[kind].read_text(), kind
    # the tables alone: no figure is drawn (md and html show them)
    assert "figures" not in again and not (tmp_path / "again" / "figures").exists()


# --- the authors' runs and a reference table1.csv ----------------------------------------------------

# Our Pendulum-v0 seeds k = 0, 1, 2 return PENDULUM[schedule] + k in every episode; the authors' single
# run per schedule returns AUTHORS[schedule]: below all our seeds, tied with the middle one, above all.
PENDULUM = BASES["Pendulum-v0"]
# config.yml's clip_range for constant and linear; rl-zoo has no exponential string (it trains any
# "<name>_<x>" as linear), so that run says its schedule the way the authors' fork did, in args.yml
AUTHORS = {"constant": ("0.2", -300.0), "linear": ("lin_0.2", -189.0), "exponential": ("0.2", -100.0)}


@pytest.fixture(scope="module")
def with_authors(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """Our runs, the authors' folder, and the report written by the CLI with --authors and --reference."""
    root = tmp_path_factory.mktemp("small")
    runs, authors = root / "runs", root / "authors" / "ppo"
    for schedule, base in PENDULUM.items():
        for seed in SEEDS:
            write_run_dir(
                runs,
                "Pendulum-v0",
                schedule,
                seed,
                [base + seed] * 120,
                update_timesteps=[600, 1200],
                total_timesteps=1200,
                evaluations=[(600, base), (1200, base + 1)],
            )
    for run_id, (schedule, (clip_range, value)) in enumerate(AUTHORS.items(), start=1):
        episodes = [(value, 10, 0.1 * (k + 1)) for k in range(120)]
        folder = write_zoo_run(authors, "Pendulum-v0", run_id, [(1000.0, episodes)], clip_range=clip_range)
        if schedule == "exponential":
            (folder / "Pendulum-v0" / "args.yml").write_text("schedule: exp\n")
    write_zoo_run(authors, "CartPole-v1", 1, [(1000.0, [(500.0, 500, 1.0)])])  # a task we did not run
    broken = write_zoo_run(authors, "CartPole-v1", 2, [(1000.0, [(500.0, 500, 1.0)])])
    (broken / "0.monitor.csv").write_text("r\n")  # no header line: unreadable, listed as excluded
    # the reference: this very report's table1.csv with three cells changed
    build_report(runs, root / "first", formats=["csv"], reps=2_000, aggregate_reps=100)
    reference = pd.read_csv(root / "first" / "table1.csv")
    key = reference.set_index(["metric", "schedule"]).index
    reference.loc[key == ("last100", "linear"), ["ci_low", "ci_high"]] = [-100.0, -90.0]
    reference.loc[key == ("curve_mean", "exponential"), ["ci_low", "ci_high"]] = np.nan
    reference = reference[key != ("mean_all", "constant")]
    reference.to_csv(root / "reference.csv", index=False)
    out = root / "report"
    arguments = ["--authors", str(root / "authors"), "--reference", str(root / "reference.csv")]
    assert cli.main(["report", str(runs), "--out", str(out), *arguments]) == 0
    return runs, root / "authors", out


def test_authors_runs_are_placed_among_our_seeds(with_authors) -> None:
    _, _, out = with_authors
    placed = pd.read_csv(out / "authors_percentiles.csv")
    assert set(placed["env_id"]) == {"Pendulum-v0"}  # the authors' CartPole run: no task of ours
    assert len(placed) == 3 * 2 and set(placed["metric"]) == {"mean_all", "last100"}
    by_schedule = placed.groupby("schedule")
    assert by_schedule["percentile"].unique().map(list).to_dict() == {
        "constant": [0.0],
        "linear": [50.0],
        "exponential": [100.0],
    }
    assert by_schedule["run"].first().to_dict() == {
        "constant": "Pendulum-v0_1",
        "linear": "Pendulum-v0_2",
        "exponential": "Pendulum-v0_3",
    }
    assert (placed["n"] == 3).all() and (placed["group"] == "paper/sb3").all()
    linear = placed[placed["schedule"] == "linear"].iloc[0]
    assert (linear["value"], linear["below"], linear["tied"]) == (-189.0, 1, 1)
    markdown = (out / "table.md").read_text()
    assert "### The authors' runs" in markdown and "| -189.0: 50% (1 below, 1 tied) |" in markdown
    assert "](figures/authors_paper_sb3_Pendulum-v0.png)" in markdown
    assert "Of the authors' runs:" in markdown and "CartPole-v1_2" in markdown  # the broken one, excluded
    page = (out / "report.html").read_text()
    assert "<h3>The authors' runs</h3>" in page and "-189.0: 50% (1 below, 1 tied)" in page
    assert page.count("data:image/png;base64,") == 5  # the group's four figures and the authors' one


def test_authors_figure_has_a_panel_per_schedule(with_authors) -> None:
    _, _, out = with_authors
    figures = sorted(path.name for path in (out / "figures").glob("authors_*"))
    assert figures == ["authors_paper_sb3_Pendulum-v0.png", "authors_paper_sb3_Pendulum-v0.svg"]
    svg = (out / "figures" / "authors_paper_sb3_Pendulum-v0.svg").read_text()
    for schedule in PENDULUM:
        assert f">{schedule}<" in svg  # a panel title per schedule
    assert svg.count("authors Pendulum-v0_") == 3  # one legend entry per authors' run


def test_reference_check_says_which_cells_lie_outside(with_authors) -> None:
    _, _, out = with_authors
    check = pd.read_csv(out / "reference_check.csv").set_index(["metric", "schedule"])
    assert len(check) == 5 * 3  # every cell of ours
    assert check.loc[("last100", "linear"), "status"] == "below"
    assert check.loc[("last100", "linear"), "outside_by"] == pytest.approx(-189.0 - -100.0)
    assert check.loc[("curve_mean", "exponential"), "status"] == "no interval"
    assert check.loc[("mean_all", "constant"), "status"] == "not in reference"
    inside = check[check["status"] == "inside"]
    assert len(inside) == 12 and (inside["outside_by"] == 0).all()
    summary = "12 of 15 cells inside the reference interval; 1 below, 1 no interval, 1 not in reference."
    for page in ((out / "table.md").read_text(), (out / "report.html").read_text()):
        assert "Check against the reference" in page and summary in page
    assert "below by 89.0" in (out / "table.md").read_text()


@pytest.mark.parametrize(
    ("option", "name", "message"),
    [
        ("--reference", "paper_table1.csv", "not a table1.csv of clipdecay report: no column group"),
        ("--reference", "missing.csv", "no such file"),
        ("--authors", "missing", "no such directory"),
        ("--authors", "empty", "no readable runs"),
    ],
)
def test_cli_report_refuses_bad_authors_and_reference(with_authors, tmp_path: Path, capsys, option, name, message):
    runs, _, _ = with_authors
    path, out = tmp_path / name, tmp_path / "report"
    if name == "paper_table1.csv":  # the paper's own table, not a report's
        path.write_text("metric,schedule,CartPole-v1\nall_training,constant,419.85\n")
    elif name == "empty":
        path.mkdir()
    assert cli.main(["report", str(runs), "--out", str(out), option, str(path)]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith(f"clipdecay: error: {option} {path}: {message}") and len(error.splitlines()) == 1
    assert not out.exists()  # nothing written


def test_makefile_reproduce_classic_runs_valid_commands(tmp_path: Path) -> None:
    if shutil.which("make") is None:
        pytest.skip("no make on PATH")
    root = Path(__file__).parent.parent
    command = ["make", "-n", "-C", str(root), "reproduce-classic", f"OUT={tmp_path}"]
    dry = subprocess.run(command, capture_output=True, text=True, check=True)
    commands = [line.split()[1:] for line in dry.stdout.splitlines() if line.startswith(".venv/bin/clipdecay ")]
    parsed = [cli._parser().parse_args(arguments) for arguments in commands]
    assert [(a.command, getattr(a, "suite", None)) for a in parsed] == [
        ("run", "paper"),
        ("run", "paper-modern"),
        ("report", None),
    ]
    for run in parsed[:2]:
        assert run.envs == ["CartPole-v1", "Acrobot-v1", "Pendulum-v0"]
        assert (run.seeds, run.engine, run.out) == (10, "jax", tmp_path)
    report = parsed[2]
    assert (report.runs, report.out) == (tmp_path, tmp_path / "report")
    assert report.reference == Path("results/report/table1.csv")


# --- bad input ------------------------------------------------------------------------------------


def test_build_report_refuses_a_folder_without_runs(tmp_path: Path) -> None:
    write_run_dir(tmp_path, "CartPole-v1", "linear", 0, [1.0], status=None)
    with pytest.raises(ValueError, match=r"no readable runs \(1 excluded: .*incomplete"):
        build_report(tmp_path, tmp_path / "report")


def test_build_report_refuses_an_unknown_format(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown report format 'pdf'; choose from md, html, csv, tex"):
        build_report(tmp_path, tmp_path / "report", formats=["md", "pdf"])


@pytest.mark.parametrize(
    ("arguments", "message"),
    [(["--format", "md,pdf"], "unknown report format 'pdf'"), ([], "no readable runs")],
)
def test_cli_report_bad_input_is_a_one_line_error(tmp_path: Path, capsys, arguments, message) -> None:
    assert cli.main(["report", str(tmp_path), *arguments]) == 2
    error = capsys.readouterr().err.strip()
    assert message in error and len(error.splitlines()) == 1


# --- zoo logs through the CLI ------------------------------------------------------------------------


@pytest.mark.slow
def test_cli_report_on_a_zoo_folder_matches_pandas_on_its_monitor_files(tmp_path: Path) -> None:
    logs = tmp_path / "logs" / "ppo"
    rng = np.random.default_rng(0)
    folders = []
    for run_id, clip_range in ((1, "0.2"), (2, "0.2"), (3, "lin_0.2"), (4, "lin_0.2")):
        monitors = []
        for rank in range(2):  # two env ranks, started 0.3 s apart, 150 episodes each
            times = np.cumsum(rng.uniform(0.01, 0.1, 150))
            monitors.append(
                (
                    1000.0 + 0.3 * rank,
                    [(float(r), 20, float(t)) for r, t in zip(rng.normal(100, 30, 150), times, strict=True)],
                )
            )
        folders.append(
            write_zoo_run(
                logs, "CartPole-v1", run_id, monitors, clip_range=clip_range, evaluations=rng.normal(100, 5, (3, 5))
            )
        )
    out = tmp_path / "report"
    assert cli.main(["report", str(tmp_path / "logs"), "--out", str(out)]) == 0
    runs = pd.read_csv(out / "runs.csv").set_index("seed")
    for run_id, folder in enumerate(folders, start=1):
        direct = zoo_returns_in_time_order(folder)
        assert runs.loc[run_id, "mean_all"] == pytest.approx(direct.mean())
        assert runs.loc[run_id, "last100"] == pytest.approx(direct[-100:].mean())
        assert runs.loc[run_id, "episodes"] == 300
    assert runs["schedule"].to_dict() == {1: "constant", 2: "constant", 3: "linear", 4: "linear"}
    assert set(runs["group"]) == {"zoo/rl-zoo3"}
    for text in ((out / "report.html").read_text(), (out / "table.md").read_text()):
        assert "no clip-fraction or clip-range curve" in text
    assert not (out / "figures" / "zoo_rl-zoo3_clipping.png").exists()


def test_cli_schedule_label_names_a_zoo_run(tmp_path: Path, capsys) -> None:
    logs = tmp_path / "logs" / "ppo"
    rng = np.random.default_rng(1)
    for run_id in (1, 2):  # no clip_range in the config, no schedule in the folder name
        monitors = [(1000.0, [(float(r), 20, 0.05 * (k + 1)) for k, r in enumerate(rng.normal(50, 5, 120))])]
        write_zoo_run(logs, "CartPole-v1", run_id, monitors, clip_range=None)
    out = tmp_path / "report"
    arguments = ["report", str(tmp_path / "logs"), "--out", str(out), "--format", "csv"]
    assert cli.main([*arguments, "--schedule-label", "CartPole-v1_2=exponential"]) == 0
    runs = pd.read_csv(out / "runs.csv").set_index("seed")
    assert runs.loc[2, "schedule"] == "exponential" and runs.loc[1, "schedule"] != "exponential"
    capsys.readouterr()
    assert cli.main([*arguments, "--schedule-label", "CartPole-v1_2"]) == 2
    assert "expected FOLDER=SCHEDULE" in capsys.readouterr().err


# --- report.html in a browser --------------------------------------------------------------------------


def _chromium() -> str | None:
    return next(
        (shutil.which(name) for name in ("chromium", "chromium-browser", "google-chrome") if shutil.which(name)), None
    )


def _headless(browser: str, profile: Path, *arguments: str) -> subprocess.CompletedProcess:
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
    ]
    return subprocess.run([browser, *flags, *arguments], capture_output=True, text=True, timeout=120, check=False)


# Injected into a copy of report.html: measures every table and the box it lies in (its nearest
# .table-scroll wrapper, else its parent) and writes the numbers into <body data-measured>.
MEASURE_SCRIPT = """<script>
const viewport = document.documentElement.clientWidth;
const tables = Array.from(document.querySelectorAll("table"), (table) => {
  const box = table.closest(".table-scroll") || table.parentElement;
  const edges = box.getBoundingClientRect();
  return {
    head: table.innerText.slice(0, 40),
    box_left: edges.left, box_right: edges.right, box_width: box.clientWidth,
    table_width: table.getBoundingClientRect().width,
    box_scrolls: ["auto", "scroll"].includes(getComputedStyle(box).overflowX),
  };
});
document.body.dataset.measured = JSON.stringify(
  {viewport: viewport, page_width: document.documentElement.scrollWidth, tables: tables});
</script>"""


def _layout(browser: str, page: Path, profile: Path, width: int) -> dict:
    """The table measurements of ``page`` laid out in a ``width``-pixel-wide headless window."""
    measured = page.with_name(f"measured_{page.name}")
    measured.write_text(page.read_text().replace("</body>", MEASURE_SCRIPT + "</body>"))
    dom = _headless(browser, profile, f"--window-size={width},2000", "--dump-dom", measured.resolve().as_uri()).stdout
    found = re.search(r'data-measured="([^"]*)"', dom)
    assert found, dom[-2000:]
    return json.loads(html.unescape(found[1]))


@pytest.mark.skipif(
    _chromium() is None, reason="no chromium / google-chrome on PATH: report.html not opened in a browser"
)
@pytest.mark.parametrize("width", [1280, 800])
@pytest.mark.slow
def test_report_html_renders_and_fits_the_window_in_headless_chromium(hand_made, tmp_path: Path, width: int) -> None:
    _, written = hand_made
    browser, url = _chromium(), written["html"].resolve().as_uri()
    shot = tmp_path / f"report_{width}.png"
    _headless(browser, tmp_path / "profile-1", f"--screenshot={shot}", f"--window-size={width},2000", url)
    pixels = mpimg.imread(shot)[..., :3]
    assert pixels.shape[:2] == (2000, width)
    assert pixels.std() > 0.05  # not blank, not one color
    assert (pixels.min(axis=2) < 0.5).mean() > 0.01  # some dark ink: text and lines
    dom = _headless(browser, tmp_path / "profile-2", f"--window-size={width},2000", "--dump-dom", url).stdout
    assert '<table class="table1">' in dom and "paper <b>-170.76</b>" in dom
    assert dom.count("<img") == 8
    layout = _layout(browser, written["html"], tmp_path / "profile-3", width)
    viewport = layout["viewport"]  # the window's width less its vertical scroll bar
    assert width - 20 <= viewport <= width and len(layout["tables"]) >= 10
    assert layout["page_width"] <= viewport  # the page never scrolls sideways: nothing sticks out of it
    for table in layout["tables"]:
        assert 0 <= table["box_left"] and table["box_right"] <= viewport, table  # every box lies in the window
    too_wide = [table for table in layout["tables"] if table["table_width"] > table["box_width"] + 1]
    if width == 800:  # the metrics of every run are wider than 800 px: the check below has work to do
        assert too_wide, "no table is wider than its box at 800 px"
    for table in too_wide:
        assert table["box_scrolls"], table  # a table wider than its box scrolls inside it, never cut off


# --- a small real run ------------------------------------------------------------------------------------


@pytest.mark.slow
def test_report_on_a_small_real_run(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    for schedule in ("constant", "linear"):
        assert (
            cli.main(
                [
                    "train",
                    "--env",
                    "CartPole-v1",
                    "--schedule",
                    schedule,
                    "--seed",
                    "0",
                    "--suite",
                    "quick",
                    "--timesteps",
                    "2048",
                    "--out",
                    str(runs),
                    "--quiet",
                ]
            )
            == 0
        )
    assert cli.main(["report", str(runs), "--out", str(tmp_path / "report")]) == 0
    table = pd.read_csv(tmp_path / "report" / "runs.csv").set_index("schedule")
    for schedule in ("constant", "linear"):
        result = rundir.read_result(runs / "quick" / "sb3" / "CartPole-v1" / schedule / "seed_0")
        assert table.loc[schedule, "last100"] == pytest.approx(result["last100"])
        assert table.loc[schedule, "mean_all"] == pytest.approx(result["mean_all"])
        assert table.loc[schedule, "episodes"] == result["episodes"]
    assert (tmp_path / "report" / "figures" / "quick_sb3_clipping.png").stat().st_size > 1000
    assert '<table class="table1">' in (tmp_path / "report" / "report.html").read_text()


@pytest.mark.slow
def test_the_report_compares_whatever_schedules_the_runs_have_with_constant(tmp_path: Path) -> None:
    from clipdecay.analysis.figures import schedule_colors

    bases = {"constant": 0.0, "cosine": 5.0, "kl-adaptive": -5.0}  # added to each task's return
    for env_id, task_base in (("CartPole-v1", 400.0), ("Pendulum-v0", -200.0)):
        for schedule, shift in bases.items():
            for seed in SEEDS:
                write_run_dir(tmp_path, env_id, schedule, seed, [task_base + shift + seed] * 120, suite="schedules",
                              engine="jax", update_timesteps=[300, 600, 900, 1200], total_timesteps=1200)  # fmt: skip
    written = build_report(tmp_path, tmp_path / "report")
    aggregates = pd.read_csv(written["aggregates_csv"])
    poi = aggregates[aggregates["statistic"] == "probability_of_improvement"]
    pairs = set(zip(poi["schedule"], poi["versus"], strict=True))
    assert pairs == {("cosine", "constant"), ("kl-adaptive", "constant")}
    last100 = poi[poi["metric"] == "last100"].set_index("schedule")["estimate"]
    assert last100["cosine"] == pytest.approx(1.0) and last100["kl-adaptive"] == pytest.approx(0.0)  # 5 apart
    assert set(aggregates[aggregates["statistic"] == "iqm"]["schedule"]) == set(bases)
    cells = pd.read_csv(written["csv"])
    assert set(cells[cells["group"] == "schedules/jax"]["schedule"]) == set(bases)
    versus = pd.read_csv(written["versus_csv"])  # seeds 0..2 apart by 5: every interval clear of 0
    assert set(zip(versus["env_id"], versus["schedule"], strict=True)) == {
        (env_id, schedule) for env_id in ("CartPole-v1", "Pendulum-v0") for schedule in ("cosine", "kl-adaptive")
    }
    last = versus[versus["metric"] == "last100"].set_index(["env_id", "schedule"])
    assert last.loc[("Pendulum-v0", "cosine"), "difference"] == pytest.approx(5.0)
    assert set(last.xs("cosine", level="schedule")["verdict"]) == {"better"}
    assert set(last.xs("kl-adaptive", level="schedule")["verdict"]) == {"worse"}
    assert "### Each schedule against constant" in written["md"].read_text()
    for name in ("learning_curves", "clipping", "iqm", "improvement"):
        assert (written["figures"] / f"schedules_jax_{name}.png").stat().st_size > 1000
    names = ["constant", "linear", "exponential", "exponential-0.95", "exponential-0.999", "cosine", "step",
             "kl-adaptive", "linear-to-0.1"]  # fmt: skip
    colors = schedule_colors(names)
    assert len(set(colors.values())) == len(names) and colors["constant"] == schedule_colors(["constant"])["constant"]


@pytest.mark.slow
def test_a_report_over_summarized_and_full_runs_has_the_numbers_of_the_full_one(tmp_path: Path) -> None:
    """Committed runs (CartPole 100k steps, Acrobot 1M), some with their episodes summarized per update
    (rundir.summarize_episodes): the same Table 1 to float rounding, figures and authors' overlays drawn."""
    repo = Path(__file__).resolve().parents[1]
    full, mixed = tmp_path / "full", tmp_path / "mixed"
    for env_id in ("CartPole-v1", "Acrobot-v1"):
        for schedule in ("constant", "linear"):
            for seed in range(3):
                relative = Path("paper-modern/jax", env_id, schedule, f"seed_{seed}")
                shutil.copytree(repo / "results" / relative, full / relative)
                shutil.copytree(repo / "results" / relative, mixed / relative)
                if (seed + (schedule == "linear")) % 2:  # half of the runs of each task, both schedules
                    rundir.summarize_episodes(mixed / relative)
    authors = tmp_path / "authors"
    write_zoo_run(authors, "CartPole-v1", 1, [(1000.0, [(float(r), 10, 0.1 * r) for r in range(1, 60)])])
    options = {"authors": authors, "reps": 1_000, "aggregate_reps": 100}
    build_report(full, tmp_path / "full_report", formats=["csv"], **options)
    written = build_report(mixed, tmp_path / "mixed_report", formats=["csv", "md"], **options)
    ours, theirs = (pd.read_csv(tmp_path / name / "table1.csv") for name in ("full_report", "mixed_report"))
    numbers = ours.select_dtypes("number").columns
    assert len(ours) == 2 * 2 * 5 and list(numbers) == list(theirs.select_dtypes("number").columns)
    pd.testing.assert_frame_equal(ours.drop(columns=numbers), theirs.drop(columns=numbers))
    np.testing.assert_allclose(theirs[numbers], ours[numbers], rtol=1e-9, atol=0)
    runs = pd.read_csv(written["runs_csv"])
    assert runs["notes"].fillna("").str.contains("episodes_by_update.csv").sum() == 6
    assert "6 of these 12 runs keep their episodes summarized per update" in written["md"].read_text()
    for name in ("learning_curves", "authors_paper-modern_jax_CartPole-v1"):
        stem = name if name.startswith("authors") else f"paper-modern_jax_{name}"
        assert (written["figures"] / f"{stem}.png").stat().st_size > 1000, stem
