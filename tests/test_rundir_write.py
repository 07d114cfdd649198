"""rundir.write: a run written through ``start`` reads back, SB3 reads its monitor, and the writer refuses
rows off the schema and returns that are not finite."""

import pytest
from stable_baselines3.common.monitor import load_results

from clipdecay import rundir

SPEC = {"env_id": "CartPole-v1", "seed": 0}


def update_row(update: int, timestep: int) -> dict:
    return {"update": update, "timestep": timestep, **dict.fromkeys(rundir.UPDATE_METRICS, 0.5), "fps": 100}


def test_a_written_run_reads_back_and_sb3_reads_its_monitor(tmp_path) -> None:
    (tmp_path / "run").mkdir()
    rundir.write_result(tmp_path / "run", {"status": "failed"})  # stale: start removes it
    writer = rundir.start(tmp_path / "run", SPEC, {"python": "3"}, evaluations=True)
    assert rundir.read_result(writer.run_dir) is None and rundir.read_spec(writer.run_dir) == SPEC
    writer.write_episode(9.0, 9, 72, 0)
    writer.write_episode(12.0, 12, 96, 1)
    writer.write_update(update_row(1, 128))
    writer.write_evaluation(128, [500.0, 499.0], [500, 499])
    saved = []
    writer.write_done(128, saved.append)
    assert saved == [writer.run_dir] and writer.finished
    result = rundir.read_result(writer.run_dir)
    assert result["status"] == "done" and result["total_timesteps"] == 128
    assert (result["episodes"], result["mean_all"], result["last100"]) == (2, 10.5, 10.5)
    assert list(rundir.read_updates(writer.run_dir).columns) == list(rundir.UPDATE_COLUMNS)
    assert rundir.read_evaluations(writer.run_dir)["return"].tolist() == [500.0, 499.0]
    assert load_results(str(writer.run_dir))["r"].tolist() == [9.0, 12.0]


def test_an_update_row_must_have_exactly_the_schema(tmp_path) -> None:
    writer = rundir.start(tmp_path / "run", SPEC, {})
    row = update_row(1, 128)
    del row["clip_fraction"]
    with pytest.raises(ValueError, match=r"missing \['clip_fraction'\], unknown \[\]"):
        writer.write_update({**row})
    with pytest.raises(ValueError, match=r"unknown \['loss'\]"):
        writer.write_update({**update_row(1, 128), "loss": 0.1})


def test_a_run_with_a_return_that_is_not_finite_is_not_done(tmp_path) -> None:
    writer = rundir.start(tmp_path / "run", SPEC, {})
    writer.write_episode(float("nan"), 9, 72, 0)
    writer.write_update(update_row(1, 128))
    with pytest.raises(FloatingPointError, match="1 episode return"):
        writer.write_done(128)
    assert rundir.read_result(writer.run_dir) is None  # the caller records the failure
    writer.write_failed(FloatingPointError("1 episode return(s) are not finite"))
    result = rundir.read_result(writer.run_dir)
    assert result["status"] == "failed" and result["total_timesteps"] == 128  # the last update's
    assert result["error"].startswith("FloatingPointError: 1 episode return(s) are not finite")


