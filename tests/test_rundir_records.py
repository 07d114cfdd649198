"""rundir.records: spec.json and result.json, and a run's status read from them."""

import pytest

from clipdecay import rundir

SPEC = {"env_id": "CartPole-v1", "seed": 0, "total_timesteps": 4096}


def test_the_one_failed_record(tmp_path) -> None:
    try:
        raise RuntimeError("boom")
    except RuntimeError as err:
        rundir.write_failed(tmp_path, err, wall_seconds=1.5)
    result = rundir.read_result(tmp_path)
    assert set(result) == {"status", "error", "wall_seconds", "total_timesteps"}
    assert result["error"].startswith("RuntimeError: boom\nTraceback") and result["total_timesteps"] == 0
    rundir.write_failed(tmp_path, "WorkerDied: the worker process ended (killed by signal SIGKILL)")
    assert rundir.read_result(tmp_path)["error"] == "WorkerDied: the worker process ended (killed by signal SIGKILL)"
    assert rundir.read_result(tmp_path)["wall_seconds"] is None


# --- episodes_by_update.csv: a done run's episodes summarized per update ----------------------------

# 5 episodes (return, end step, env) and 4 updates at steps 30, 100, 200, 300: none has ended by


def test_a_runs_status_follows_its_records(tmp_path) -> None:
    run = tmp_path / "run"
    assert rundir.status(run, SPEC) == "pending"
    assert rundir.prepare(run, SPEC) is False and run.is_dir()
    rundir.write_spec(run, SPEC, {"python": "3.11"})
    assert rundir.status(run, SPEC) == "incomplete"
    rundir.write_failed(run, "WorkerDied")
    assert rundir.status(run, SPEC) == "failed" and not rundir.is_done(run)
    rundir.write_result(run, {"status": "done", "total_timesteps": 4096})
    assert rundir.status(run, SPEC) == "done" and rundir.is_done(run)
    assert rundir.prepare(run, SPEC) is True  # a done run is kept


def test_an_incomplete_run_is_cleared_and_another_spec_is_refused(tmp_path) -> None:
    run = tmp_path / "run"
    rundir.prepare(run, SPEC)
    rundir.write_spec(run, SPEC, {})
    (run / rundir.UPDATES_FILE).write_text("partial")
    assert rundir.prepare(run, SPEC) is False and list(run.iterdir()) == []
    rundir.write_spec(run, SPEC, {})
    with pytest.raises(rundir.RunDirMismatch, match=r"total_timesteps: 4096 -> 8192"):
        rundir.status(run, {**SPEC, "total_timesteps": 8192})
    assert (run / rundir.SPEC_FILE).exists()  # refused, nothing removed


def test_the_headline_metrics_are_the_mean_of_all_and_of_the_last_100() -> None:
    returns = [0.0] * 50 + [1.0] * 100
    assert rundir.headline_metrics(returns) == {"episodes": 150, "mean_all": 100 / 150, "last100": 1.0}
    assert rundir.headline_metrics([]) == {"episodes": 0, "mean_all": None, "last100": None}
