"""The SB3 engine end to end: the run directory, schedules as logged, determinism, every paper task."""

import json

import numpy as np
import pandas as pd
import pytest

from clipdecay import rundir
from clipdecay.cli import main
from clipdecay.engines.sb3 import train
from clipdecay.spec import load_suite


def cli_train(tmp_path, *extra: str, schedule: str = "exponential", seed: int = 0) -> int:
    return main(
        [
            "train",
            "--env",
            "CartPole-v1",
            "--schedule",
            schedule,
            "--seed",
            str(seed),
            "--suite",
            "quick",
            "--out",
            str(tmp_path),
            "--quiet",
            *extra,
        ]
    )


def run_dir(tmp_path, schedule: str = "exponential", seed: int = 0, suite: str = "quick"):
    return tmp_path / suite / "sb3" / "CartPole-v1" / schedule / f"seed_{seed}"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("schedule", "formula", "end"),
    [
        ("exponential", lambda p: max(0.2 * 0.99 ** (100 * (1 - p)), 0), 0.2 * 0.99**100),
        ("linear", lambda p: max(0.2 * p, 0), 0.0),
        ("constant", lambda p: 0.2, 0.2),
    ],
)
def test_train_writes_the_run_directory(tmp_path, schedule, formula, end) -> None:
    assert cli_train(tmp_path, "--timesteps", "4096", schedule=schedule) == 0
    directory = run_dir(tmp_path, schedule)
    updates = rundir.read_updates(directory)
    assert tuple(updates.columns) == rundir.UPDATE_COLUMNS
    # every update is logged, the last included: 4096 / (8 envs * 32 steps) = 16 updates
    assert list(updates["update"]) == list(range(1, 17))
    assert list(updates["timestep"]) == [256 * k for k in range(1, 17)]
    # SB3's progress semantics: evaluated after the rollout, so the first update sees p = 1 - 256/4096
    np.testing.assert_allclose(updates["progress_remaining"], 1 - updates["timestep"] / 4096)
    np.testing.assert_allclose(updates["clip_range"], [formula(p) for p in updates["progress_remaining"]], rtol=1e-12)
    assert updates["clip_range"].iloc[-1] == pytest.approx(end, abs=1e-12)
    np.testing.assert_allclose(updates["learning_rate"], 1e-3 * updates["progress_remaining"].clip(lower=0), rtol=1e-9)
    assert updates["clip_fraction"].between(0, 1).all() and (updates["entropy"] > 0).all()

    monitor = rundir.read_monitor(directory)
    assert list(monitor.columns) == ["r", "l", "t", "timestep", "env"]
    assert (monitor["r"] == monitor["l"]).all()  # CartPole: +1 per step, raw
    assert monitor["timestep"].is_monotonic_increasing and monitor["timestep"].max() <= 4096
    assert set(monitor["env"]) <= set(range(8))

    result = json.loads((directory / "result.json").read_text())
    assert result["status"] == "done" and result["total_timesteps"] == 4096
    assert result["episodes"] == len(monitor)
    assert result["mean_all"] == pytest.approx(monitor["r"].mean())
    assert result["last100"] == pytest.approx(monitor["r"].iloc[-100:].mean())

    stored = json.loads((directory / "spec.json").read_text())
    assert stored["spec"]["total_timesteps"] == 4096 and stored["spec"]["clip_range"]["type"] == schedule
    assert {"python", "clipdecay", "stable-baselines3", "torch", "gymnasium", "pybullet"} <= set(stored["versions"])
    assert (directory / "model.zip").exists()


@pytest.mark.slow
def test_the_paper_budget_ends_near_0_0732(tmp_path) -> None:
    # 1e5 steps at 256 per update: 391 updates, the last at p = 1 - 100096/1e5 < 0
    assert cli_train(tmp_path, "--set", "n_epochs=1", "--set", "eval_freq=0") == 0
    updates = rundir.read_updates(run_dir(tmp_path))
    assert len(updates) == 391 and updates["progress_remaining"].iloc[-1] < 0
    np.testing.assert_allclose(
        updates["clip_range"], 0.2 * 0.99 ** (100 * (1 - updates["progress_remaining"])), rtol=1e-12
    )
    assert updates["clip_range"].iloc[-1] == pytest.approx(0.0732, abs=1e-4)


def episode_table(directory):
    return rundir.read_monitor(directory)[["r", "l", "timestep", "env"]]


@pytest.mark.slow
def test_same_seed_same_numbers(tmp_path) -> None:
    spec = load_suite("quick").spec("CartPole-v1", "linear", 3, {"total_timesteps": 3072})
    train(spec, tmp_path / "a")
    train(spec, tmp_path / "b")
    pd.testing.assert_frame_equal(episode_table(tmp_path / "a"), episode_table(tmp_path / "b"))
    columns = [c for c in rundir.UPDATE_COLUMNS if c != "fps"]
    pd.testing.assert_frame_equal(
        rundir.read_updates(tmp_path / "a")[columns], rundir.read_updates(tmp_path / "b")[columns]
    )
    other = spec.model_copy(update={"seed": 4})
    train(other, tmp_path / "c")
    assert not episode_table(tmp_path / "a").equals(episode_table(tmp_path / "c"))


@pytest.mark.slow
def test_evaluation_is_logged_and_never_changes_training(tmp_path) -> None:
    quick = load_suite("quick")
    with_eval = quick.spec(
        "CartPole-v1", "constant", 1, {"total_timesteps": 3072, "eval_freq": 1024, "eval_episodes": 3}
    )
    without = with_eval.with_overrides({"eval_freq": 0})
    train(with_eval, tmp_path / "eval")
    train(without, tmp_path / "plain")
    evaluations = rundir.read_evaluations(tmp_path / "eval")
    assert list(evaluations.columns) == list(rundir.EVALUATION_COLUMNS)
    assert list(evaluations["timestep"]) == [1024] * 3 + [2048] * 3 + [3072] * 3
    assert (evaluations["return"] == evaluations["length"]).all()
    zoo = np.load(tmp_path / "eval" / "evaluations.npz")  # rl-zoo3's file, for its plotting scripts
    np.testing.assert_array_equal(zoo["results"].ravel(), evaluations["return"])
    assert rundir.read_evaluations(tmp_path / "plain") is None
    pd.testing.assert_frame_equal(episode_table(tmp_path / "eval"), episode_table(tmp_path / "plain"))


# A few thousand steps of every paper task, with rollouts made small enough for two updates.
SMOKE = {
    "CartPole-v1": {},
    "Pendulum-v0": {"n_steps": 128},
    "Acrobot-v1": {"n_steps": 64},
    "HopperBulletEnv-v0": {"n_steps": 64, "n_epochs": 2},
    "Walker2DBulletEnv-v0": {"n_steps": 64, "n_epochs": 2},
    "HalfCheetahBulletEnv-v0": {"n_steps": 64, "n_epochs": 2},
}


@pytest.mark.parametrize("env_id", list(SMOKE))
@pytest.mark.slow
def test_smoke_every_paper_task(tmp_path, env_id) -> None:
    suite = load_suite("paper")
    overrides = {
        "total_timesteps": 2 * suite.spec(env_id, "linear", 0, SMOKE[env_id]).n_envs * SMOKE[env_id].get("n_steps", 32),
        "eval_freq": 512,
        "eval_episodes": 1,
        **SMOKE[env_id],
    }
    spec = suite.spec(env_id, "exponential", 0, overrides)
    directory = spec.run_dir(tmp_path)
    train(spec, directory)
    assert rundir.read_result(directory)["status"] == "done"
    updates = rundir.read_updates(directory)
    assert len(updates) == 2 and np.isfinite(updates.drop(columns="explained_variance").to_numpy()).all()
    assert (directory / "monitor.csv").exists() and rundir.read_evaluations(directory) is not None
    if spec.normalize_obs:
        assert (directory / "vecnormalize.pkl").exists()


def test_a_failing_run_records_its_error(tmp_path) -> None:
    import grid_envs  # registers a CartPole whose simulator raises after 300 steps

    args = ["train", "--env", grid_envs.EXPLODING, "--schedule", "linear", "--seed", "0", "--suite", "quick"]
    assert main([*args, "--timesteps", "2048", "--out", str(tmp_path), "--quiet"]) == 1
    result = rundir.read_result(tmp_path / "quick" / "sb3" / grid_envs.EXPLODING / "linear" / "seed_0")
    assert result["status"] == "failed" and "blew up" in result["error"] and "Traceback" in result["error"]


def test_a_spec_sb3_cannot_run_is_refused_before_the_run_directory_is_made(tmp_path) -> None:
    spec = load_suite("quick").spec("CartPole-v1", "linear", 0, {"use_sde": True})
    with pytest.raises(ValueError, match="use_sde: gSDE needs a continuous"):
        train(spec, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_rerun_skips_done_and_refuses_another_spec(tmp_path, capsys) -> None:
    assert cli_train(tmp_path, "--timesteps", "1024") == 0
    before = (run_dir(tmp_path) / "monitor.csv").read_bytes()
    assert cli_train(tmp_path, "--timesteps", "1024") == 0
    assert "already done" in capsys.readouterr().out
    assert (run_dir(tmp_path) / "monitor.csv").read_bytes() == before
    assert cli_train(tmp_path, "--timesteps", "2048") == 2
    err = capsys.readouterr().err
    assert "total_timesteps: 1024 -> 2048" in err and err.count("\n") == 1


@pytest.mark.slow
def test_an_incomplete_run_is_redone_from_scratch(tmp_path) -> None:
    assert cli_train(tmp_path, "--timesteps", "1024") == 0
    directory = run_dir(tmp_path)
    (directory / "result.json").unlink()
    (directory / "stale.txt").write_text("left by a killed run")
    assert cli_train(tmp_path, "--timesteps", "1024") == 0
    assert rundir.is_done(directory) and not (directory / "stale.txt").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--env", "CartPol-v1", "--schedule", "linear"], "unknown Gymnasium environment 'CartPol-v1'"),
        (["--env", "CartPole-v1", "--schedule", "cosine"], "unknown schedule 'cosine'"),
        (
            ["--env", "CartPole-v1", "--schedule", "linear", "--set", "n_epochs=0"],
            "--set n_epochs: Input should be greater than 0",
        ),
        (["--env", "CartPole-v1", "--schedule", "linear", "--set", "n_epochs"], "expected key=value"),
        (["--env", "CartPole-v1", "--schedule", "linear", "--timesteps", "-5"], "--timesteps: expected a positive"),
        (["--env", "CartPole-v1", "--schedule", "linear", "--engine", "tf"], "engine: expected one of"),
        (["--env", "CartPole-v1", "--schedule", "linear", "--suite", "nosuch"], "unknown suite 'nosuch'"),
    ],
)
def test_bad_input_fails_before_training(tmp_path, capsys, args, message) -> None:
    assert main(["train", "--seed", "0", "--out", str(tmp_path), "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("clipdecay: error:") and err.count("\n") == 1
    assert not any(tmp_path.iterdir())  # nothing was created


def test_tensorboard_logs(tmp_path) -> None:
    pytest.importorskip("tensorboard", reason="tensorboard is installed by `make` (the tensorboard extra)")
    assert cli_train(tmp_path / "runs", "--timesteps", "1024", "--tensorboard", str(tmp_path / "tb")) == 0
    events = list((tmp_path / "tb").rglob("events.out.tfevents.*"))
    assert events and events[0].stat().st_size > 0


def test_list_shows_status(tmp_path, capsys) -> None:
    """``list`` takes each run's status from ``rundir.status``: a run of another budget is no done run of
    the suite's spec, and the line says which field differs."""
    assert cli_train(tmp_path, "--timesteps", "512", schedule="linear", seed=2) == 0
    capsys.readouterr()
    assert main(["list", "quick", "--out", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 15
    mismatched = [line for line in lines if line.startswith("mismatch")]
    assert len(mismatched) == 1 and sum(line.startswith("pending") for line in lines) == 14
    assert "seed_2" in mismatched[0] and "total_timesteps: 512 -> 100000" in mismatched[0]
    assert main(["list", "quick", "--as-train-args"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "--suite quick --env CartPole-v1 --schedule constant --seed 0"


def test_a_user_schedule_class_trains(tmp_path) -> None:
    import user_schedules

    args = ["train", "--env", "CartPole-v1", "--schedule", "linear", "--seed", "0", "--timesteps", "768"]
    setting = "clip_range.type=user_schedules:SquareRootClip"  # over linear's {initial: 0.2}
    assert main([*args, "--set", setting, "--set", "eval_freq=0", "--out", str(tmp_path), "--quiet"]) == 0
    updates = rundir.read_updates(tmp_path / "paper/sb3/CartPole-v1/linear/seed_0")
    schedule = user_schedules.SquareRootClip(0.2)
    assert list(updates["clip_range"]) == pytest.approx([schedule(p) for p in updates["progress_remaining"]])
