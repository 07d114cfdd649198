"""The command line as a user reads it: --help and `clipdecay list` in plain text, train's default seed."""

from __future__ import annotations

from pathlib import Path

import pytest

from clipdecay import rundir
from clipdecay.cli import main


@pytest.mark.parametrize("arguments", [["--help"], ["train", "--help"], ["run", "--help"], ["report", "--help"]])
def test_help_is_plain_text(capsys, arguments) -> None:
    with pytest.raises(SystemExit) as exited:
        main(arguments)
    assert exited.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: clipdecay") and "``" not in text and "`" not in text


def test_help_names_the_default_seed(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    assert "the run's seed (default: 0)" in " ".join(capsys.readouterr().out.split())


def test_list_shows_every_schedule_type_with_its_parameters(capsys) -> None:
    from clipdecay.schedules import SCHEDULE_TYPES

    assert main(["list"]) == 0
    text = capsys.readouterr().out
    types = text[text.index("schedule types") :].splitlines()[1:]
    assert [line.strip().partition("(")[0] for line in types[::2]] == list(SCHEDULE_TYPES)
    step = types.index("  step(initial, at=[0.5], values=[0.1])")
    assert types[step + 1].startswith("      Piecewise constant: initial")


def test_list_names_each_suites_tasks_and_schedules(capsys) -> None:
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    assert "1 task x 3 schedules x 5 seeds = 15 runs" in text and "1 tasks" not in text
    assert "6 tasks x 3 schedules x 5 seeds = 90 runs, engine sb3" in text
    quick = text[text.index("quick:") :].splitlines()
    assert quick[2] == "  tasks: CartPole-v1"
    assert quick[4:7] == [
        "    constant     constant, initial 0.2",
        "    linear       linear, initial 0.2",
        "    exponential  exponential, initial 0.2, alpha 0.99",
    ]
    # in the paper suite the initial clip range is per task: 0.2 classic control, 0.4 PyBullet
    assert (
        "                 exponential, initial 0.4, alpha 0.99 on HopperBulletEnv-v0, Walker2DBulletEnv-v0, "
        "HalfCheetahBulletEnv-v0" in text
    )


@pytest.mark.slow
def test_train_without_seed_runs_seed_0(tmp_path: Path) -> None:
    arguments = ["train", "--env", "CartPole-v1", "--schedule", "linear", "--suite", "quick", "--timesteps", "256"]
    assert main([*arguments, "--out", str(tmp_path), "--quiet"]) == 0
    run_dir = tmp_path / "quick" / "sb3" / "CartPole-v1" / "linear" / "seed_0"
    assert rundir.read_result(run_dir)["status"] == "done"
    assert rundir.read_json(run_dir / rundir.SPEC_FILE)["spec"]["seed"] == 0
