"""clipdecay.analysis on hand-made run directories and zoo log folders with known answers."""

from __future__ import annotations

import json
import math
import re
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from clipdecay import rundir
from clipdecay.analysis import claims, load, metrics, stats, table

# --- builders of hand-made run directories (also used by test_report.py) ------------------------


def write_run_dir(
    root: Path,
    env_id: str,
    schedule: str,
    seed: int,
    returns: Sequence[float],
    *,
    suite: str = "paper",
    engine: str = "sb3",
    timesteps: Sequence[int] | None = None,
    update_timesteps: Sequence[int] | None = None,
    evaluations: Sequence[tuple[int, float]] | None = None,
    status: str | None = "done",
    total_timesteps: int | None = None,
    shuffle_monitor: bool = False,
) -> Path:
    """A run directory in the rundir format. Episode i ends at ``timesteps[i]`` (default 10*(i+1));
    ``status`` None leaves out result.json (an incomplete run)."""
    timesteps = list(timesteps) if timesteps is not None else [10 * (i + 1) for i in range(len(returns))]
    total = total_timesteps or (timesteps[-1] if timesteps else 100)
    run_dir = root / suite / engine / env_id / schedule / f"seed_{seed}"
    run_dir.mkdir(parents=True)
    spec = {
        "suite": suite,
        "engine": engine,
        "env_id": env_id,
        "schedule": schedule,
        "seed": seed,
        "total_timesteps": total,
        "bootstrap_timeouts": suite != "paper",
        "clip_range": {"type": schedule, "initial": 0.2},
    }
    rundir.write_spec(run_dir, spec, {"python": "3.11", "stable_baselines3": "2.9.2"})
    rows = [(float(r), 10, 0.1 * i, int(t), i % 2) for i, (r, t) in enumerate(zip(returns, timesteps, strict=True))]
    if shuffle_monitor:
        rows = [rows[i] for i in np.random.default_rng(1).permutation(len(rows))]
    lines = ['#{"t_start": 1000.0, "env_id": "' + env_id + '"}', "r,l,t,timestep,env"]
    lines += [f"{r},{length},{t},{step},{env}" for r, length, t, step, env in rows]
    (run_dir / rundir.MONITOR_FILE).write_text("\n".join(lines) + "\n")
    updates = rundir.CsvLog(run_dir / rundir.UPDATES_FILE, rundir.UPDATE_COLUMNS)
    for k, step in enumerate(update_timesteps if update_timesteps is not None else [total // 2, total]):
        progress = 1 - step / total
        clip = {"constant": 0.2, "linear": 0.2 * progress, "exponential": 0.2 * 0.99 ** (100 * (1 - progress))}.get(
            schedule, 0.2
        )
        updates.write(
            {
                "update": k + 1,
                "timestep": step,
                "progress_remaining": progress,
                "clip_range": clip,
                "clip_fraction": 0.1 + 0.01 * k,
                "approx_kl": 0.01,
                "entropy": 0.5,
                "policy_loss": -0.01,
                "value_loss": 1.0,
                "learning_rate": 3e-4,
                "explained_variance": 0.5,
                "fps": 1000,
            }
        )
    updates.close()
    if evaluations is not None:
        eval_log = rundir.CsvLog(run_dir / rundir.EVALUATIONS_FILE, rundir.EVALUATION_COLUMNS)
        for episode, (step, value) in enumerate(evaluations):
            eval_log.write({"timestep": step, "episode": episode, "return": value, "length": 10})
        eval_log.close()
    if status is not None:
        result = {
            "status": status,
            "error": "RuntimeError: boom\ntraceback" if status == "failed" else None,
            "wall_seconds": 12.5,
            "total_timesteps": total,
            **rundir.headline_metrics(returns),
        }
        rundir.write_result(run_dir, result)
    return run_dir


ORDERED_DICT_CONFIG = """!!python/object/apply:collections.OrderedDict
- - - batch_size
    - 256
  - - clip_range
    - {clip_range}
  - - n_envs
    - 2
  - - n_steps
    - 8
  - - n_timesteps
    - 1000.0
  - - policy
    - MlpPolicy
"""


def write_zoo_run(
    logs: Path,
    env_id: str,
    run_id: int,
    monitors: Sequence[tuple[float, Sequence[tuple[float, int, float]]]],
    *,
    clip_range: str | None = "lin_0.2",
    evaluations: np.ndarray | None = None,
) -> Path:
    """An rl-zoo3 run folder ``<logs>/<env_id>_<run_id>/``: one ``<rank>.monitor.csv`` per
    (t_start, [(r, l, t), ...]), ``<env_id>/config.yml`` (when ``clip_range``), ``evaluations.npz``."""
    folder = logs / f"{env_id}_{run_id}"
    folder.mkdir(parents=True)
    for rank, (t_start, episodes) in enumerate(monitors):
        lines = [json.dumps({"t_start": t_start, "env_id": env_id}).join(["#", ""]), "r,l,t"]
        lines += [f"{r},{length},{t}" for r, length, t in episodes]
        (folder / f"{rank}.monitor.csv").write_text("\n".join(lines) + "\n")
    if clip_range is not None:
        (folder / env_id).mkdir()
        (folder / env_id / "config.yml").write_text(ORDERED_DICT_CONFIG.format(clip_range=clip_range))
    if evaluations is not None:
        n_eval, n_episodes = evaluations.shape
        np.savez(
            folder / "evaluations.npz",
            timesteps=np.arange(1, n_eval + 1) * 100,
            results=evaluations,
            ep_lengths=np.full((n_eval, n_episodes), 200),
        )
    return folder


def zoo_returns_in_time_order(folder: Path) -> np.ndarray:
    """The returns of a zoo folder merged by absolute time, computed directly with pandas."""
    frames = []
    for path in sorted(folder.glob("*.monitor.csv")):
        t_start = json.loads(path.read_text().splitlines()[0][1:])["t_start"]
        frame = pd.read_csv(path, skiprows=1)
        frames.append(frame.assign(absolute=frame["t"] + t_start))
    return pd.concat(frames).sort_values("absolute", kind="stable")["r"].to_numpy()


# --- metrics ------------------------------------------------------------------------------------


def test_metrics_of_a_hand_made_run_have_known_values(tmp_path: Path) -> None:
    # 150 episodes with returns 1..150 ending at steps 10, 20, ..., 1500, written in shuffled order
    write_run_dir(
        tmp_path,
        "CartPole-v1",
        "linear",
        0,
        list(range(1, 151)),
        shuffle_monitor=True,
        update_timesteps=[5, 100, 1000, 1500],
        total_timesteps=1500,
        evaluations=[(100, 1.0), (100, 3.0), (200, 5.0), (200, 7.0)],
    )
    loaded = load.load_runs(tmp_path)
    assert [r.env_id for r in loaded.runs] == ["CartPole-v1"] and loaded.excluded == []
    row = metrics.metrics_table(loaded.runs).iloc[0]
    assert row["episodes"] == 150
    assert row["mean_all"] == pytest.approx(75.5)
    assert row["last100"] == pytest.approx(100.5)  # episodes 51..150, in timestep order
    # curve read at the updates: step 5 has no episode yet (skipped), 100 -> 1..10, 1000 -> 1..100, 1500 -> 51..150
    assert row["curve_mean"] == pytest.approx((5.5 + 50.5 + 100.5) / 3)
    assert row["eval_mean"] == pytest.approx(4.0)  # evaluations average 2 and 6
    assert row["eval_last"] == pytest.approx(6.0)


@pytest.mark.parametrize(
    ("returns", "ends", "at", "window", "expected"),
    [
        ([1, 2, 3], [10, 20, 30], [5, 10, 25, 30, 99], 100, [math.nan, 1.0, 1.5, 2.0, 2.0]),
        ([1, 2, 3, 10], [10, 20, 30, 40], [40], 2, [6.5]),
        ([4, 8], [10, 10], [10], 100, [6.0]),  # two episodes ending at the same step both count
    ],
)
def test_last_episodes_mean_at(returns, ends, at, window, expected) -> None:
    got = metrics.last_episodes_mean_at(returns, ends, at, window=window)
    np.testing.assert_allclose(got, expected, equal_nan=True)


def test_metrics_without_evaluations_are_missing_not_zero(tmp_path: Path) -> None:
    write_run_dir(tmp_path, "CartPole-v1", "constant", 0, [1.0, 2.0])
    row = metrics.metrics_table(load.load_runs(tmp_path).runs).iloc[0]
    assert np.isnan(row["eval_mean"]) and np.isnan(row["eval_last"])
    assert metrics.evaluation_metrics(None) == {"eval_mean": None, "eval_last": None}


# --- runs whose episodes are summarized per update (rundir.summarize_episodes) ---------------------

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


# --- excluded runs ------------------------------------------------------------------------------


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


# --- bootstrap and aggregate statistics on tiny inputs ------------------------------------------


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        ([3.0], (math.nan, math.nan)),  # one seed: no interval
        ([500.0, 500.0, 500.0], (500.0, 500.0)),  # all equal: a point
        ([1.0, 2.0], (1.0, 2.0)),  # resampled means 1, 1.5, 2 with mass 1/4, 1/2, 1/4
    ],
)
def test_bootstrap_mean_ci_on_tiny_inputs(values, expected) -> None:
    np.testing.assert_allclose(stats.bootstrap_mean_ci(values), expected, equal_nan=True)


def test_bootstrap_mean_ci_is_seeded_and_brackets_the_mean() -> None:
    values = [1.0, 2.0, 3.0, 4.0, 10.0]
    low, high = stats.bootstrap_mean_ci(values, seed=3)
    assert (low, high) == stats.bootstrap_mean_ci(values, seed=3)
    assert min(values) <= low < np.mean(values) < high <= max(values)
    assert stats.bootstrap_mean_ci(values, seed=4) != (low, high)


def test_bootstrap_difference_ci_on_tiny_inputs() -> None:
    assert stats.bootstrap_difference_ci([11.0, 11.0], [1.0, 1.0]) == (10.0, 10.0)
    low, high = stats.bootstrap_difference_ci([1.0, 2.0], [0.0, 1.0])  # differences -1..2
    assert -1.0 <= low < 1.0 < high <= 2.0
    assert all(math.isnan(v) for v in stats.bootstrap_difference_ci([1.0], [0.0, 1.0]))


def _table(rows: list[tuple[str, str, int, float]]) -> pd.DataFrame:
    return pd.DataFrame([{"group": "g", "env_id": e, "schedule": s, "seed": k, "last100": v} for e, s, k, v in rows])


def test_score_matrices_keep_common_tasks_and_the_smallest_seed_count() -> None:
    runs_table = _table(
        [
            ("A", "constant", 0, 1.0),
            ("A", "constant", 1, 2.0),
            ("A", "constant", 2, 3.0),
            ("A", "linear", 5, 4.0),
            ("A", "linear", 6, 5.0),
            ("B", "constant", 0, 7.0),
        ]
    )  # B has no linear run: dropped
    scores, tasks, n_runs = stats.score_matrices(runs_table, "last100", ["constant", "linear"])
    assert tasks == ["A"] and n_runs == 2
    np.testing.assert_array_equal(scores["constant"], [[1.0], [2.0]])
    np.testing.assert_array_equal(scores["linear"], [[4.0], [5.0]])


def test_minmax_normalize_spans_each_task_and_ties_to_one_half() -> None:
    scores = {"constant": np.array([[0.0, 500.0], [10.0, 500.0]]), "linear": np.array([[20.0, 500.0], [5.0, 500.0]])}
    normalized, bounds = stats.minmax_normalize(scores, ["A", "B"])
    np.testing.assert_allclose(normalized["constant"], [[0.0, 0.5], [0.5, 0.5]])
    np.testing.assert_allclose(normalized["linear"], [[1.0, 0.5], [0.25, 0.5]])
    assert bounds.to_dict("list") == {"env_id": ["A", "B"], "low": [0.0, 500.0], "high": [20.0, 500.0]}


def test_probability_of_improvement_and_iqm_with_rliable() -> None:
    rows = []
    for task, offset in (("A", 0.0), ("B", 100.0)):
        for seed in range(3):
            rows += [
                (task, "constant", seed, offset + seed),
                (task, "linear", seed, offset + 10 + seed),
                (task, "exponential", seed, offset + seed),
            ]
    estimates, bounds = stats.aggregate_estimates(
        _table(rows), "last100", ["constant", "linear", "exponential"], reps=200
    )
    poi = estimates[estimates["statistic"] == "probability_of_improvement"].set_index("schedule")
    assert poi.loc["linear", ["estimate", "ci_low", "ci_high"]].tolist() == [1.0, 1.0, 1.0]  # every linear run wins
    assert poi.loc["exponential", "estimate"] == pytest.approx(0.5)  # same scores as constant
    iqm = estimates[estimates["statistic"] == "iqm"].set_index("schedule")
    # per task, scores 0,1,2 (constant, exponential) and 10,11,12 (linear) normalized by [0, 12]
    assert iqm.loc["linear", "estimate"] == pytest.approx(11 / 12)
    assert iqm.loc["constant", "estimate"] == pytest.approx(1 / 12)
    assert iqm.loc["constant", "ci_low"] <= 1 / 12 <= iqm.loc["constant", "ci_high"]
    assert set(bounds["env_id"]) == {"A", "B"} and (estimates["n_runs_per_task"] == 3).all()
    again, _ = stats.aggregate_estimates(_table(rows), "last100", ["constant", "linear", "exponential"], reps=200)
    pd.testing.assert_frame_equal(estimates, again)  # seeded: the same report twice


def test_summarize_counts_seeds_and_skips_missing_readings() -> None:
    runs_table = _table([("A", "constant", 0, 1.0), ("A", "constant", 1, 3.0), ("A", "linear", 0, 2.0)])
    runs_table["mean_all"] = [1.0, np.nan, 5.0]
    summary = stats.summarize(runs_table, metrics=["last100", "mean_all"]).set_index(["metric", "schedule"])
    assert summary.loc[("last100", "constant"), ["mean", "n"]].tolist() == [2.0, 2]
    assert summary.loc[("last100", "constant"), "std"] == pytest.approx(math.sqrt(2.0))
    assert summary.loc[("mean_all", "constant"), "n"] == 1  # the NaN reading is not counted
    assert np.isnan(summary.loc[("last100", "linear"), "ci_low"])


# --- verdicts -------------------------------------------------------------------------------------


def _cells(values: dict[str, tuple[float, float, float, int]]) -> pd.DataFrame:
    return pd.DataFrame(
        [{"schedule": s, "mean": m, "ci_low": lo, "ci_high": hi, "n": n} for s, (m, lo, hi, n) in values.items()]
    )


# Three seeds each, so every resampled mean is hand-computable: with k of the 3 draws on the odd value
# out (k ~ Binomial(3, 1/3)), linear [4, 10, 10] resamples to 10, 8, 6, 4 and constant [0, 0, 6] to 0, 2,
# 4, 6, with probabilities 8/27, 12/27, 6/27, 1/27. Separately, 1/27 = 3.7% > 2.5% puts each interval at
# its extremes, [4, 10] and [0, 6]: they overlap. Their difference is <= 0 with probability
# (1/27)(7/27) + (6/27)(1/27) = 13/729 = 1.8% < 2.5% and <= 2 with 73/729 = 10%, so its interval starts
# at 2 (and ends at 10 - 0, probability 64/729 = 8.8%): it excludes 0.
LINEAR_SEEDS, CONSTANT_SEEDS = [4.0, 10.0, 10.0], [0.0, 0.0, 6.0]


@pytest.mark.parametrize(
    ("ours", "theirs", "difference", "interval", "improvement"),
    [
        (LINEAR_SEEDS, CONSTANT_SEEDS, 6.0, (2.0, 10.0), 8 / 9),  # 8 of the 9 seed pairs won by linear
        ([11.0, 11.0], [1.0, 1.0], 10.0, (10.0, 10.0), 1.0),
        ([1.0, 2.0], [1.0, 2.0], 0.0, (-1.0, 1.0), 0.5),  # 1 win, 1 loss, 2 ties of 4 pairs
        ([3.0], [1.0, 2.0], 1.5, (math.nan, math.nan), 1.0),  # one seed: no interval
    ],
)
def test_compare_schedules_on_tiny_inputs(ours, theirs, difference, interval, improvement) -> None:
    rows = stats.compare_schedules({"constant": theirs, "linear": ours}, "linear", reps=10_000, aggregate_reps=500)
    assert len(rows) == 1
    row = rows.iloc[0]
    assert (row["schedule"], row["versus"], row["n"], row["n_versus"]) == ("linear", "constant", len(ours), len(theirs))
    assert row["difference"] == pytest.approx(difference)
    np.testing.assert_allclose((row["ci_low"], row["ci_high"]), interval, equal_nan=True)
    assert row["improvement"] == pytest.approx(improvement)
    if math.isnan(interval[0]):
        assert math.isnan(row["improvement_low"]) and math.isnan(row["improvement_high"])
    else:
        assert 0.0 <= row["improvement_low"] <= improvement <= row["improvement_high"] <= 1.0


def test_versus_baseline_compares_each_schedule_with_constant_per_task_and_metric() -> None:
    rows = [("T", "constant", seed, value) for seed, value in enumerate(CONSTANT_SEEDS)]
    rows += [("T", "linear", seed, value) for seed, value in enumerate(LINEAR_SEEDS)]  # +6 [2, 10], above 0
    rows += [("T", "cosine", seed, value) for seed, value in enumerate([-8.0, -8.0, -2.0])]  # -8 [-12, -4]
    rows += [("T", "step", seed, value) for seed, value in enumerate(CONSTANT_SEEDS)]  # the same seeds: 0
    rows += [("U", "constant", 0, 1.0), ("U", "step", 0, 2.0)]  # one seed each: no interval
    table = _table(rows).assign(group="schedules/jax")
    versus = stats.versus_baseline(table, metrics=["last100"], reps=10_000, aggregate_reps=500)
    got = versus.set_index(["env_id", "schedule"])
    assert set(got.index) == {("T", "linear"), ("T", "cosine"), ("T", "step"), ("U", "step")}
    assert set(versus["versus"]) == {"constant"} and set(versus["metric"]) == {"last100"}
    assert got.loc[("T", "linear"), ["difference", "ci_low", "ci_high"]].tolist() == pytest.approx([6.0, 2.0, 10.0])
    assert got.loc[("T", "cosine"), ["difference", "ci_low", "ci_high"]].tolist() == pytest.approx([-8.0, -12.0, -4.0])
    assert got.loc[("T", "linear"), "improvement"] == pytest.approx(8 / 9)
    assert got.loc[("T", "cosine"), "improvement"] == pytest.approx(0.0)
    assert got["verdict"].to_dict() == {
        ("T", "linear"): "better",
        ("T", "cosine"): "worse",
        ("T", "step"): "not distinguishable",
        ("U", "step"): "not testable",
    }


def test_versus_baseline_without_the_baseline_is_empty() -> None:
    table = _table([("T", "linear", 0, 1.0), ("T", "linear", 1, 2.0)]).assign(group="g")
    assert stats.versus_baseline(table, metrics=["last100"]).empty


def test_compare_schedules_without_the_schedule_is_empty() -> None:
    assert stats.compare_schedules({"constant": [1.0, 2.0]}, "linear").empty


def _comparisons(intervals: dict[str, tuple[float, float]]) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "schedule": "linear",
                "versus": versus,
                "difference": (low + high) / 2,
                "ci_low": low,
                "ci_high": high,
                "improvement": 0.5,
                "improvement_low": 0.25,
                "improvement_high": 0.75,
                "n": 5,
                "n_versus": 5,
            }
            for versus, (low, high) in intervals.items()
        ],
        columns=list(stats.COMPARISON_COLUMNS),
    )


THREE_CELLS = {"linear": (10, 9, 11, 5), "constant": (5, 4, 6, 5), "exponential": (6, 5, 8, 5)}


@pytest.mark.parametrize(
    ("cells", "intervals", "verdict"),
    [
        (THREE_CELLS, {"constant": (1, 3), "exponential": (0.5, 2)}, claims.SUPPORTED),
        (THREE_CELLS, {"constant": (1, 3), "exponential": (0.0, 2)}, claims.NOT_DISTINGUISHABLE),  # reaches 0
        (THREE_CELLS, {"constant": (-1, 3), "exponential": (-2, 2)}, claims.NOT_DISTINGUISHABLE),
        (THREE_CELLS, {"constant": (1, 3), "exponential": (-3, -1)}, claims.CONTRADICTED),  # worse than one
        (THREE_CELLS, {"constant": (-1, 3), "exponential": (-3, -0.5)}, claims.CONTRADICTED),
        (
            {"linear": (10, math.nan, math.nan, 1), "constant": (5, math.nan, math.nan, 1)},
            {"constant": (math.nan, math.nan)},
            claims.NOT_TESTABLE,
        ),
        ({"constant": (5, 4, 6, 5)}, {}, claims.NO_DATA),
    ],
)
def test_judge_best_from_the_difference_intervals(cells, intervals, verdict) -> None:
    assert claims.judge_best(_cells(cells), _comparisons(intervals), "linear").verdict == verdict


def test_best_is_supported_where_the_separate_intervals_overlap_but_the_difference_excludes_0() -> None:
    runs_table = _table(
        [("Acrobot-v1", "linear", k, v) for k, v in enumerate(LINEAR_SEEDS)]
        + [("Acrobot-v1", "constant", k, v) for k, v in enumerate(CONSTANT_SEEDS)]
    )
    summary = stats.summarize(runs_table, metrics=["last100"])
    intervals = summary.set_index("schedule")[["ci_low", "ci_high"]]
    assert intervals.loc["linear"].tolist() == [4.0, 10.0] and intervals.loc["constant"].tolist() == [0.0, 6.0]
    assert stats.intervals_overlap(tuple(intervals.loc["linear"]), tuple(intervals.loc["constant"]))
    acrobot = [claim for claim in claims.PAPER_CLAIMS if claim.claim_id == "linear-best-last100-acrobot"]
    verdicts = claims.judge_claims(summary, runs_table, {}, acrobot, aggregate_reps=500)
    assert len(verdicts) == 1
    row = verdicts.iloc[0]
    assert (row["env_id"], row["metric"], row["verdict"]) == ("Acrobot-v1", "last100", claims.SUPPORTED)
    assert row["differences"] == "linear − constant +6.0 [+2.0, +10.0]"
    assert row["improvement"].startswith("P(linear > constant) 0.89 [")
    assert "linear 8.0 [4.0, 10.0] n=3" in row["evidence"] and "constant 2.0 [0.0, 6.0] n=3" in row["evidence"]
    # the same seeds with the claim turned round: constant is significantly worse than linear
    swapped = runs_table.assign(schedule=runs_table["schedule"].map({"linear": "constant", "constant": "linear"}))
    summary = stats.summarize(swapped, metrics=["last100"])
    turned = claims.judge_claims(summary, swapped, {}, acrobot, aggregate_reps=500)
    assert turned.iloc[0]["verdict"] == claims.CONTRADICTED and "below constant" in turned.iloc[0]["evidence"]


@pytest.mark.parametrize(
    ("values", "verdict"),
    [
        ({"linear": (500, 500, 500, 5), "constant": (500, 500, 500, 5)}, claims.SUPPORTED),
        ({"linear": (499, 498, 500, 5), "constant": (500, 500, 500, 5)}, claims.SUPPORTED),
        ({"linear": (480, 470, 490, 5), "constant": (500, 500, 500, 5)}, claims.CONTRADICTED),
        ({"linear": (480, 470, 490, 5), "constant": (482, 475, 489, 5)}, claims.CONTRADICTED),  # equal, not 500
    ],
)
def test_judge_equal(values, verdict) -> None:
    assert claims.judge_equal(_cells(values), 500.0).verdict == verdict


# --- Table 1 ------------------------------------------------------------------------------------


def test_paper_table_ships_with_its_source() -> None:
    paper = table.paper_table1()
    assert len(paper) == 36
    assert (
        paper.set_index(["paper_metric", "schedule", "env_id"]).loc[
            ("all_training", "linear", "CartPole-v1"), "paper_value"
        ]
        == 435.10
    )
    text = (Path(table.__file__).parent.parent / "data" / table.PAPER_TABLE_RESOURCE).read_text()
    assert "Farsang" in text and "Table 1" in text


def test_table1_marks_the_best_schedule_per_column_and_the_papers_best() -> None:
    summary = pd.DataFrame(
        [
            {
                "group": "g",
                "metric": "last100",
                "env_id": "Pendulum-v0",
                "schedule": s,
                "mean": m,
                "std": 1.0,
                "ci_low": m - 1,
                "ci_high": m + 1,
                "n": 3,
            }
            for s, m in (("constant", -200.0), ("linear", -150.0), ("exponential", -180.0))
        ]
    )
    cells = table.table1_cells(summary).set_index("schedule")
    assert cells["best"].to_dict() == {"constant": False, "linear": True, "exponential": False}
    assert cells["paper_best"].to_dict() == {"constant": False, "linear": False, "exponential": True}
    assert cells.loc["exponential", "paper_value"] == -170.76
    markdown = table.table1_markdown(cells.reset_index())
    assert "**-150.0** [-151.0, -149.0] n=3 · paper -190.14" in markdown
    assert "paper **-170.76**" in markdown
    latex = table.table1_latex(cells.reset_index(), "caption with_underscore & more")
    assert r"\textbf{-150.0}" in latex and r"with\_underscore \& more" in latex


# --- the authors' runs among our seeds ------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "below", "tied", "percentile"),
    [
        (2.5, 2, 0, 50.0),
        (2.0, 1, 1, 37.5),  # a tie counts one half: (1 + 0.5) / 4
        (0.0, 0, 0, 0.0),
        (9.0, 4, 0, 100.0),
        (4.0, 3, 1, 87.5),
    ],
)
def test_run_percentiles_place_a_run_among_our_seeds(value, below, tied, percentile) -> None:
    ours = _table([("A", "linear", k, v) for k, v in enumerate([1.0, 2.0, 3.0, 4.0])])
    theirs = _table([("A", "linear", 1, value)]).assign(path="logs/ppo/A_1")
    row = stats.run_percentiles(ours, theirs, ["last100"]).iloc[0]
    assert (row["run"], row["n"], row["below"], row["tied"]) == ("A_1", 4, below, tied)
    assert row["percentile"] == pytest.approx(percentile)
    assert (row["our_mean"], row["our_min"], row["our_max"]) == (2.5, 1.0, 4.0)


def test_run_percentiles_without_our_seeds_has_no_percentile() -> None:
    ours = _table([("A", "linear", 0, 1.0), ("A", "linear", 1, 2.0)])
    theirs = _table([("A", "unknown", 1, 1.5), ("B", "linear", 1, 1.5)]).assign(path=["A_1", "B_1"])
    rows = stats.run_percentiles(ours, theirs, ["last100"])
    assert rows["n"].tolist() == [0, 0] and rows["percentile"].isna().all()
    assert rows["schedule"].tolist() == ["unknown", "linear"]


# --- a rerun against a reference table1.csv --------------------------------------------------------


def _table1_row(group: str, schedule: str, mean: float, low: float, high: float, n: int = 5) -> dict:
    cell = {"group": group, "metric": "last100", "schedule": schedule, "env_id": "Acrobot-v1"}
    return {**cell, "mean": mean, "ci_low": low, "ci_high": high, "n": n}


@pytest.mark.parametrize(
    ("mean", "low", "high", "status", "outside_by"),
    [
        (-80.0, -82.0, -78.0, table.INSIDE, 0.0),
        (-82.0, -82.0, -78.0, table.INSIDE, 0.0),  # the interval is closed
        (-75.0, -82.0, -78.0, table.ABOVE, 3.0),
        (-90.0, -82.0, -78.0, table.BELOW, -8.0),
        (-80.0, math.nan, math.nan, table.NO_REFERENCE_INTERVAL, math.nan),  # a one-seed reference cell
    ],
)
def test_reference_check_per_cell(mean, low, high, status, outside_by) -> None:
    ours = pd.DataFrame([_table1_row("paper/sb3", "linear", mean, mean - 1, mean + 1)])
    reference = pd.DataFrame([_table1_row("paper/sb3", "linear", -80.0, low, high)])
    row = table.reference_check(ours, reference).iloc[0]
    assert row["status"] == status and row["reference_group"] == "paper/sb3"
    np.testing.assert_allclose(row["outside_by"], outside_by, equal_nan=True)


def test_reference_check_marks_cells_the_reference_lacks() -> None:
    ours = pd.DataFrame(
        [_table1_row("paper/jax", "linear", -80.0, -81.0, -79.0), _table1_row("quick/sb3", "linear", 1.0, 0.0, 2.0)]
    )
    reference = pd.DataFrame([_table1_row("paper/sb3", "constant", -80.0, -82.0, -78.0)])
    check = table.reference_check(ours, reference)
    assert check["status"].tolist() == [table.NOT_IN_REFERENCE] * 2 and check["reference_group"].isna().all()


@pytest.mark.parametrize(
    ("group", "reference_groups", "expected"),
    [
        ("paper/jax", ["paper/jax", "paper/sb3"], "paper/jax"),  # the same suite and engine
        ("paper/jax", ["paper-modern/sb3", "paper/sb3"], "paper/sb3"),  # else the reference engine
        ("paper/jax", ["paper/torch", "paper/cuda"], "paper/cuda"),  # else the first engine by name
        ("quick/sb3", ["paper/sb3"], None),
    ],
)
def test_matching_reference_group(group, reference_groups, expected) -> None:
    assert table.matching_reference_group(group, reference_groups) == expected


PAPER_STYLE_TABLE = "metric,schedule,CartPole-v1\nall_training,constant,419.85\n"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (PAPER_STYLE_TABLE, "not a table1.csv of clipdecay report: no column group, env_id, mean, ci_low, ci_high, n"),
        ("", "not a table1.csv (EmptyDataError"),
        (b"\x89PNG\r\n\x1a\n\x00\xff\xfe", "not a table1.csv ("),
        ("group,metric,schedule,env_id,mean,ci_low,ci_high,n\n", "no cells"),
        ("group,metric,schedule,env_id,mean,ci_low,ci_high,n\ng,best,linear,A,1,0,2,3\n", "unknown metric best"),
        ("group,metric,schedule,env_id,mean,ci_low,ci_high,n\ng,last100,linear,A,1,low,2,3\n", "ci_low is not numeric"),
        (None, "no such file"),
    ],
)
def test_read_table1_csv_refuses_what_is_not_a_table1(tmp_path: Path, content, message) -> None:
    path = tmp_path / "table1.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(ValueError, match=re.escape(message)) as caught:
        table.read_table1_csv(path)
    assert len(str(caught.value).splitlines()) == 1


# --- zoo layout -----------------------------------------------------------------------------------


def test_zoo_folder_import_merges_monitors_in_time_order(tmp_path: Path) -> None:
    logs = tmp_path / "logs" / "ppo"
    evaluations = np.array([[10.0, 20.0], [30.0, 50.0]])
    # rank 0 starts at 100 s, rank 1 at 101 s: absolute end times 101, 101.5, 103, 104, 106
    folder = write_zoo_run(
        logs,
        "CartPole-v1",
        1,
        [(100.0, [(1.0, 10, 1.0), (3.0, 30, 3.0), (5.0, 50, 6.0)]), (101.0, [(2.0, 20, 0.5), (4.0, 40, 3.0)])],
        evaluations=evaluations,
    )
    run = load.load_zoo_run(folder, tmp_path)
    assert run.env_id == "CartPole-v1" and run.seed == 1 and run.schedule == "linear"
    assert run.episodes["r"].tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert run.episodes["timestep"].tolist() == [10, 30, 60, 100, 150]
    assert run.updates is None and any("no clip-fraction" in note for note in run.notes)
    assert run.total_timesteps == 1000 and run.wall_seconds == pytest.approx(6.0)
    np.testing.assert_array_equal(run.curve_grid[:3], [16.0, 32.0, 48.0])  # n_envs 2 x n_steps 8
    values = metrics.run_metrics(run)
    assert values["eval_mean"] == pytest.approx(27.5) and values["eval_last"] == pytest.approx(40.0)
    direct = zoo_returns_in_time_order(folder)
    assert values["mean_all"] == pytest.approx(direct.mean()) and values["last100"] == pytest.approx(
        direct[-100:].mean()
    )


@pytest.mark.parametrize(
    ("clip_range", "expected"),
    [
        (0.2, "constant"),
        ("0.2", "constant"),
        ("lin_0.2", "linear"),
        ("linear_0.4", "linear"),
        ("exp_0.2", "linear"),  # rl-zoo trains every '<name>_<x>' string as a linear schedule
        ("constant_0.2", "linear"),
        ("lin_1e-3", "linear"),
        ("something", None),
        (True, None),
    ],
)
def test_schedule_from_zoo_clip_range(clip_range, expected) -> None:
    assert load.schedule_from_zoo_clip_range(clip_range) == expected


def test_zoo_schedule_from_mapping_then_config_then_folder(tmp_path: Path) -> None:
    episodes = [(100.0, [(1.0, 10, 1.0)])]
    write_zoo_run(tmp_path / "exponential" / "ppo", "Acrobot-v1", 1, episodes, clip_range=None)
    write_zoo_run(tmp_path / "linear" / "ppo", "Acrobot-v1", 2, episodes, clip_range="0.2")
    write_zoo_run(tmp_path / "ppo", "Acrobot-v1", 3, episodes, clip_range=None)
    write_zoo_run(tmp_path / "ppo", "Acrobot-v1", 4, episodes, clip_range=None)
    loaded = load.load_runs(tmp_path, schedule_labels={"Acrobot-v1_4": "linear"})
    schedules = {run.seed: run.schedule for run in loaded.runs}
    assert schedules == {1: "exponential", 2: "constant", 3: "unknown", 4: "linear"}
    assert all(run.suite == load.ZOO_SUITE for run in loaded.runs)


def test_zoo_config_refuses_other_python_tags(tmp_path: Path) -> None:
    path = tmp_path / "config.yml"
    path.write_text("!!python/object/apply:os.system ['echo no']\n")
    with pytest.raises(Exception, match="python/object/apply:os.system"):
        load.read_zoo_config(path)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_aggregates_equal_rliables(seed: int) -> None:
    from rliable import metrics as rly_metrics

    rng = np.random.default_rng(seed)
    x = rng.integers(0, 4, size=(5, 3)).astype(float)  # small integers: many ties
    y = rng.integers(0, 4, size=(4, 3)).astype(float)
    assert stats.probability_of_improvement(x, y) == pytest.approx(rly_metrics.probability_of_improvement(x, y))
    assert stats.probability_of_improvement(x, x) == pytest.approx(0.5)
    assert stats.interquartile_mean(x) == pytest.approx(rly_metrics.aggregate_iqm(x))


def test_zoo_folders_with_broken_files_are_unreadable(tmp_path: Path) -> None:
    episodes = [(100.0, [(1.0, 10, 1.0)])]
    bad_config = write_zoo_run(tmp_path, "Acrobot-v1", 1, episodes)
    (bad_config / "Acrobot-v1" / "config.yml").write_text("clip_range: [unclosed\n")
    bad_npz = write_zoo_run(tmp_path, "Acrobot-v1", 2, episodes)
    (bad_npz / "evaluations.npz").write_bytes(b"not a zip")
    no_header = write_zoo_run(tmp_path, "Acrobot-v1", 3, episodes)
    (no_header / "0.monitor.csv").write_text("r,l,t\n1,10,1\n")
    loaded = load.load_runs(tmp_path)
    assert loaded.runs == []
    assert {item.path.name: item.status for item in loaded.excluded} == {
        "Acrobot-v1_1": "unreadable",
        "Acrobot-v1_2": "unreadable",
        "Acrobot-v1_3": "unreadable",
    }
    assert "monitor header" in next(item.reason for item in loaded.excluded if item.path == no_header)


def test_two_seeds_against_two_give_a_point_interval_and_no_verdict() -> None:
    """2 runs against 2, completely separated (1 of the 6 orders when nothing differs): every bootstrap
    resample agrees, so P(linear > constant) is [1, 1] and the difference lies above 0; with fewer than
    MIN_SEEDS_FOR_VERDICT seeds that is "not testable", and a third seed on each side makes it a test."""
    two = [("T", "constant", 0, 1.0), ("T", "constant", 1, 2.0), ("T", "linear", 0, 3.0), ("T", "linear", 1, 4.0)]
    table = _table(two).assign(group="g")
    (estimate,) = claims.improvement_estimates(
        table, [claims.Claim("c", "s", "q", "improves", ("last_100_episodes",), ("T",), ("linear",))], aggregate_reps=200
    ).values()
    assert (estimate["estimate"], estimate["ci_low"], estimate["ci_high"]) == (1.0, 1.0, 1.0)
    assert claims.judge_improvement(estimate).verdict == claims.NOT_TESTABLE
    versus = stats.versus_baseline(table, metrics=["last100"], reps=1_000, aggregate_reps=200)
    assert versus["ci_low"].iloc[0] > 0 and versus["verdict"].tolist() == ["not testable"]

    three = _table([*two, ("T", "constant", 2, 1.5), ("T", "linear", 2, 3.5)]).assign(group="g")
    versus = stats.versus_baseline(three, metrics=["last100"], reps=1_000, aggregate_reps=200)
    assert versus["verdict"].tolist() == ["better"]
