"""clipdecay.analysis.load on hand-made and committed run directories: summarized episodes, excluded runs."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis_inputs import write_run_dir
from clipdecay import rundir
from clipdecay.analysis import load, metrics

REPO = Path(__file__).resolve().parents[1]
# committed runs (gzipped CSVs): CartPole 100k steps, Acrobot 1M, Pendulum 2M (~10,000 episodes each)
COMMITTED_RUNS = (
    "paper-modern/jax/CartPole-v1/constant/seed_0",
    "paper/jax/Acrobot-v1/linear/seed_3",
    "paper-modern/jax/Pendulum-v0/exponential/seed_2",
    "paper/jax/Pendulum-v0/constant/seed_5",
)


def assert_same_metrics(full: dict, summarized: dict) -> None:
    """``episodes`` and ``curve_mean`` exactly (the same floats), ``mean_all`` and ``last100`` to float
    rounding (a sum over the count; the last row's running-sum mean), the evaluations exactly."""
    assert summarized["episodes"] == full["episodes"] and summarized["curve_mean"] == full["curve_mean"]
    assert summarized["mean_all"] == pytest.approx(full["mean_all"], rel=1e-12, abs=0)
    assert summarized["last100"] == pytest.approx(full["last100"], rel=1e-12, abs=0)
    assert (summarized["eval_mean"], summarized["eval_last"]) == (full["eval_mean"], full["eval_last"])


def test_a_summarized_hand_made_run_loads_with_the_same_metrics(tmp_path: Path) -> None:
    # episodes 1, 2, 4, 8, 16 ending at 40, 100, 250, 260, 300; updates at 30, 100, 200, 300
    run_dir = write_run_dir(
        tmp_path, "CartPole-v1", "linear", 0, [1.0, 2.0, 4.0, 8.0, 16.0],
        timesteps=[40, 100, 250, 260, 300], update_timesteps=[30, 100, 200, 300], total_timesteps=300,
    )  # fmt: skip
    full = load.load_run_dir(run_dir)
    rundir.summarize_episodes(run_dir)
    (summarized,) = load.load_runs(tmp_path).runs
    assert not full.summarized and summarized.summarized and summarized.episodes is None
    assert summarized.episode_count == 5 and any("episodes_by_update.csv" in note for note in summarized.notes)
    values = metrics.run_metrics(summarized)
    assert values == metrics.run_metrics(full)
    assert (values["episodes"], values["mean_all"], values["last100"]) == (5, 6.2, 6.2)
    assert values["curve_mean"] == pytest.approx((1.5 + 1.5 + 6.2) / 3)  # step 30: no episode yet, skipped
    # equal at the updates, a step function between them: at 250 the full run has 3 episodes, the summary 2
    at = [30, 100, 250, 300, 400]
    np.testing.assert_array_equal(full.last100_at(at), [np.nan, 1.5, 7 / 3, 6.2, 6.2])
    np.testing.assert_array_equal(summarized.last100_at(at), [np.nan, 1.5, 1.5, 6.2, 6.2])


@pytest.mark.parametrize("relative", COMMITTED_RUNS)
def test_a_summarized_committed_run_has_the_metrics_of_its_episodes(tmp_path: Path, relative: str) -> None:
    run_dir = tmp_path / relative
    shutil.copytree(REPO / "results" / relative, run_dir)
    full = load.load_run_dir(run_dir)
    kept = {name: (run_dir / name).read_bytes() for name in ("updates.csv.gz", "evaluations.csv.gz", "result.json")}
    assert rundir.summarize_episodes(run_dir) == run_dir / "episodes_by_update.csv.gz"
    summarized = load.load_run_dir(run_dir)
    assert not (run_dir / "monitor.csv.gz").exists() and summarized.summarized
    assert {name: (run_dir / name).read_bytes() for name in kept} == kept
    pd.testing.assert_frame_equal(summarized.updates, full.updates)
    pd.testing.assert_frame_equal(summarized.evaluations, full.evaluations)
    np.testing.assert_array_equal(summarized.curve_grid, full.curve_grid)
    np.testing.assert_array_equal(summarized.last100_at(full.curve_grid), full.last100_at(full.curve_grid))
    assert_same_metrics(metrics.run_metrics(full), metrics.run_metrics(summarized))
    result = rundir.read_result(run_dir)  # written by the engine from the monitor, as headline_metrics
    assert summarized.returns_summary()["episodes"] == result["episodes"]
    assert summarized.returns_summary()["last100"] == pytest.approx(result["last100"], rel=1e-12)


def test_a_summary_that_does_not_match_its_updates_is_unreadable(tmp_path: Path) -> None:
    run_dir = write_run_dir(tmp_path, "CartPole-v1", "linear", 0, [1.0, 2.0], update_timesteps=[10, 20])
    rundir.summarize_episodes(run_dir)
    updates = (run_dir / rundir.UPDATES_FILE).read_text().splitlines()
    (run_dir / rundir.UPDATES_FILE).write_text("\n".join(updates[:2]) + "\n")  # one update fewer
    (excluded,) = load.load_runs(tmp_path).excluded
    assert excluded.status == "unreadable" and "its timesteps are not those of updates.csv" in excluded.reason
    (run_dir / rundir.UPDATES_FILE).unlink()
    (excluded,) = load.load_runs(tmp_path).excluded
    assert "updates.csv is missing" in excluded.reason


def test_incomplete_failed_and_unreadable_runs_are_listed_and_not_counted(tmp_path: Path) -> None:
    write_run_dir(tmp_path, "CartPole-v1", "constant", 0, [1.0, 2.0])
    write_run_dir(tmp_path, "CartPole-v1", "constant", 1, [1.0, 2.0], status=None)
    write_run_dir(tmp_path, "CartPole-v1", "constant", 2, [1.0, 2.0], status="failed")
    broken = write_run_dir(tmp_path, "CartPole-v1", "constant", 3, [1.0, 2.0])
    (broken / rundir.MONITOR_FILE).write_text('#{"t_start": 0}\nwhat,ever\n1,2\n')
    orphan = write_run_dir(tmp_path, "CartPole-v1", "constant", 4, [1.0, 2.0])
    (orphan / rundir.SPEC_FILE).unlink()
    empty = write_run_dir(tmp_path, "CartPole-v1", "constant", 5, [])
    loaded = load.load_runs(tmp_path)
    assert [run.seed for run in loaded.runs] == [0]
    by_seed = {item.path.name: item for item in loaded.excluded}
    assert by_seed["seed_1"].status == "incomplete" and "result.json" in by_seed["seed_1"].reason
    assert by_seed["seed_2"].status == "failed" and "RuntimeError: boom" in by_seed["seed_2"].reason
    assert by_seed["seed_3"].status == "unreadable" and "timestep" in by_seed["seed_3"].reason
    assert by_seed["seed_4"].status == "unreadable" and "spec.json" in by_seed["seed_4"].reason
    assert by_seed[empty.name].reason == "no training episode finished"
    assert len(loaded.excluded) == 5
