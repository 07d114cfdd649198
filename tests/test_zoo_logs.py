"""clipdecay.analysis.zoo on rl-zoo log folders: hand-made ones with known answers, the paper authors' 2020
runs, folders written by rl_zoo3 itself, and real TensorBoard event files; their schedules, clip-range
curves, and SB3's own reading of their monitors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import load_results

import clipdecay
from analysis_inputs import write_zoo_run, zoo_returns_in_time_order
from clipdecay import cli
from clipdecay.analysis import load, metrics, runs, zoo
from clipdecay.analysis.table import PAPER_TASKS
from clipdecay.schedules import ConstantClip, ExponentialClip, LinearClip

# the module's tests share one xdist worker, so that its rl_zoo3 runs (a fixture per worker) are trained once
pytestmark = pytest.mark.xdist_group("rl-zoo3")

# CI keeps a copy of the team's shared/ folder beside the clone
AUTHORS_LOGS = Path(__file__).resolve().parents[1].parent / "shared" / "paper" / "authors-logs" / "ppo"
needs_authors_logs = pytest.mark.skipif(
    not AUTHORS_LOGS.is_dir(), reason=f"the paper authors' logs are not at {AUTHORS_LOGS} (shared/ beside the clone)"
)
# the authors' run counter: _1 const, _2 lin, _3 exp (authors-logs/README.md)
AUTHORS_SCHEDULES = {1: "constant", 2: "linear", 3: "exponential"}
AUTHORS_TASKS = PAPER_TASKS  # the six tasks of the paper's Table 1


# --- hand-made zoo folders ------------------------------------------------------------------------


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
    run = zoo.load_zoo_run(folder, tmp_path)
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
    assert zoo.schedule_from_zoo_clip_range(clip_range) == expected


def test_zoo_schedule_from_mapping_then_config_then_folder(tmp_path: Path) -> None:
    episodes = [(100.0, [(1.0, 10, 1.0)])]
    write_zoo_run(tmp_path / "exponential" / "ppo", "Acrobot-v1", 1, episodes, clip_range=None)
    write_zoo_run(tmp_path / "linear" / "ppo", "Acrobot-v1", 2, episodes, clip_range="0.2")
    write_zoo_run(tmp_path / "ppo", "Acrobot-v1", 3, episodes, clip_range=None)
    write_zoo_run(tmp_path / "ppo", "Acrobot-v1", 4, episodes, clip_range=None)
    loaded = load.load_runs(tmp_path, schedule_labels={"Acrobot-v1_4": "linear"})
    schedules = {run.seed: run.schedule for run in loaded.runs}
    assert schedules == {1: "exponential", 2: "constant", 3: "unknown", 4: "linear"}
    assert all(run.suite == zoo.ZOO_SUITE for run in loaded.runs)


def test_zoo_config_refuses_other_python_tags(tmp_path: Path) -> None:
    path = tmp_path / "config.yml"
    path.write_text("!!python/object/apply:os.system ['echo no']\n")
    with pytest.raises(Exception, match="python/object/apply:os.system"):
        zoo.read_zoo_config(path)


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


# --- real rl-zoo folders --------------------------------------------------------------------------


def assert_metrics_equal_sb3s_reading(run: runs.Run) -> None:
    """mean_all and last100 of a loaded zoo run equal SB3's load_results reading of its monitors."""
    returns = load_results(str(run.path))["r"].to_numpy()
    values = metrics.run_metrics(run)
    assert len(run.episodes) == len(returns)
    assert values["mean_all"] == pytest.approx(returns.mean(), rel=1e-12)
    assert values["last100"] == pytest.approx(returns[-100:].mean(), rel=1e-12)


# --- the paper authors' logs (SB3 0.10/0.11, rl-zoo's 2020 fork) ----------------------------------


@needs_authors_logs
@pytest.mark.slow
def test_the_authors_runs_all_load_with_the_schedule_they_ran() -> None:
    loaded = load.load_runs(AUTHORS_LOGS)
    assert loaded.excluded == []
    assert sorted((run.env_id, run.seed) for run in loaded.runs) == sorted(
        (task, counter) for task in AUTHORS_TASKS for counter in AUTHORS_SCHEDULES
    )
    for run in loaded.runs:
        assert run.schedule == AUTHORS_SCHEDULES[run.seed], run.path.name
        assert_metrics_equal_sb3s_reading(run)
    runs = {run.path.name: run for run in loaded.runs}
    # the logged clip range names the schedule and its initial value (0.2 classic control, 0.4 PyBullet)
    assert "its 390 updates follow LinearClip(0.2)" in " ".join(runs["CartPole-v1_2"].notes)
    assert "follow ExponentialClip(0.4, alpha=0.99)" in " ".join(runs["HopperBulletEnv-v0_3"].notes)
    pendulum = runs["Pendulum-v0_2"].updates
    assert len(pendulum) == 122 and pendulum["timestep"].iloc[0] == 16384  # the first update, after one rollout
    np.testing.assert_allclose(pendulum["clip_range"], 0.2 * pendulum["progress_remaining"], atol=1e-7)
    # CartPole-v1_3's event file ended 20 minutes before its monitors began: another run's, so
    # args.yml names its schedule, and there is no clip-fraction curve
    cartpole_exp = runs["CartPole-v1_3"]
    assert cartpole_exp.updates is None
    assert any("another run's, not used" in note for note in cartpole_exp.notes)
    assert "schedule 'exponential' from args.yml schedule='exp'" in cartpole_exp.notes
    assert sum(run.updates is not None for run in loaded.runs) == 17
    # SB3 0.10 stored evaluation results as [n_eval, n_episodes, 1]
    assert cartpole_exp.evaluations is not None and len(cartpole_exp.evaluations) == 10 * 5
    assert len(runs["Pendulum-v0_1"].evaluations) == 201 * 5


@needs_authors_logs
@pytest.mark.slow
def test_cli_report_on_the_authors_logs_gives_every_run_its_schedule_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "report"
    assert cli.main(["report", str(AUTHORS_LOGS), "--out", str(out)]) == 0
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 18 and pd.read_csv(out / "excluded.csv").empty
    assert {(row.env_id, row.schedule) for row in runs.itertuples()} == {
        (task, schedule) for task in AUTHORS_TASKS for schedule in AUTHORS_SCHEDULES.values()
    }
    cells = pd.read_csv(out / "table1.csv")
    paper_cells = cells[cells["metric"].isin(["mean_all", "last100"])]
    assert len(paper_cells) == 2 * 18 and paper_cells["paper_value"].notna().all()
    for name in ("learning_curves", "clipping"):
        assert (out / "figures" / f"zoo_rl-zoo3_{name}.png").stat().st_size > 10_000


# --- rl-zoo's YAML of 2020 --------------------------------------------------------------------------

ZOO_2020_ARGS = """!!python/object/apply:collections.OrderedDict
- - [algo, ppo]
  - [env, HopperBulletEnv-v0]
  - - gym_packages
    - []
  - - hyperparams
    - {clip_range_initialvalue: 0.4, n_timesteps: 2000000.0}
  - [n_timesteps, -1]
  - [policy_kwargs, 'dict(log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU,
      net_arch=[dict(pi=[256, 256], vf=[256, 256])] )']
  - [schedule, lin]
"""


def test_rl_zoos_2020_yaml_reads_as_a_dict(tmp_path: Path) -> None:
    path = tmp_path / "args.yml"
    path.write_text(ZOO_2020_ARGS)
    args = zoo.read_zoo_config(path)
    assert args["gym_packages"] == [] and args["schedule"] == "lin" and args["n_timesteps"] == -1
    assert args["hyperparams"] == {"clip_range_initialvalue": 0.4, "n_timesteps": 2000000.0}
    assert args["policy_kwargs"].endswith("vf=[256, 256])] )")


# --- fitting the logged clip range ----------------------------------------------------------------

# the progress each update of a 2048-step CartPole run saw (rollout 256): 1 - k/8
PROGRESS = 1.0 - np.arange(1, 8) / 8


@pytest.mark.parametrize("schedule", [ConstantClip(0.2), LinearClip(0.2), ExponentialClip(0.3), LinearClip(1e-3)])
def test_fit_clip_schedule_names_the_schedule_and_its_initial_value(schedule) -> None:
    logged = np.array([schedule(p) for p in PROGRESS], dtype=np.float32)  # TensorBoard keeps float32
    fitted = zoo.fit_clip_schedule(PROGRESS, logged)
    assert type(fitted) is type(schedule) and fitted.initial == pytest.approx(schedule.initial, rel=1e-6)


@pytest.mark.parametrize(
    ("progress", "logged"),
    [
        (PROGRESS, 0.2 * np.cos(np.pi / 2 * (1 - PROGRESS))),  # a cosine schedule is none of the three
        (PROGRESS, 0.2 * PROGRESS + 0.01),  # linear with an offset
        (PROGRESS[:1], 0.2 * PROGRESS[:1]),  # one update: every schedule fits it
    ],
)
def test_fit_clip_schedule_is_none_when_no_single_schedule_fits(progress, logged) -> None:
    assert zoo.fit_clip_schedule(progress, logged) is None


# --- real TensorBoard event files, written by SB3's logger -------------------------------------------


def write_events(event_dir: Path, clip_range: list[tuple[int, float]]) -> None:
    """A TensorBoard run as SB3 writes it: ``train/clip_range`` and ``train/clip_fraction`` per dump."""
    logger = configure(str(event_dir), ["tensorboard"])
    for step, value in clip_range:
        logger.record("train/clip_range", value)
        logger.record("train/clip_fraction", 0.1)
        logger.dump(step)
    logger.close()


def write_zoo_args(folder: Path, env_id: str, **fields: object) -> None:
    """``<folder>/<env_id>/args.yml`` as rl-zoo3 dumps it (an OrderedDict of sorted keys)."""
    args = {"algo": "ppo", "env": env_id, "log_folder": "logs", "n_timesteps": -1, **fields}
    (folder / env_id / "args.yml").write_text(yaml.dump(OrderedDict(sorted(args.items()))))


def test_tensorboard_log_named_in_args_gives_schedule_and_clip_curve(tmp_path: Path) -> None:
    now = time.time()
    episodes = [(now - 1.0, [(float(k), 10, 10.0 * k) for k in range(1, 60)])]  # ends 590 s from now
    folder = write_zoo_run(tmp_path / "logs" / "ppo", "CartPole-v1", 1, episodes)  # config: lin_0.2, rollout 16
    write_zoo_args(folder, "CartPole-v1", tensorboard_log="tb")
    steps = np.arange(32, 1009, 16)  # an update at t is logged at t + rollout; budget 1000
    logged = [(int(step), ExponentialClip(0.3)(1 - (step - 16) / 1000)) for step in steps]
    write_events(tmp_path / "tb" / "CartPole-v1" / "PPO_1", logged)
    run = zoo.load_zoo_run(folder, tmp_path / "logs")
    assert run.schedule == "exponential"
    assert f"its {len(steps)} updates follow ExponentialClip(0.3, alpha=0.99)" in " ".join(run.notes)
    assert run.updates["timestep"].tolist() == (steps - 16).tolist()
    np.testing.assert_allclose(run.updates["clip_fraction"], 0.1, rtol=1e-7)  # TensorBoard keeps float32
    assert run.updates["fps"].isna().all()

    # a second TensorBoard run that started during this one: which is this run's is unknown
    write_events(tmp_path / "tb" / "CartPole-v1" / "PPO_2", [(32, 0.2), (48, 0.2)])
    run = zoo.load_zoo_run(folder, tmp_path / "logs")
    assert run.updates is None and run.schedule == "linear"  # config.yml's lin_0.2
    assert any("2 event folders start during this run" in note for note in run.notes)


# --- folders written by rl_zoo3 itself -------------------------------------------------------------


def rl_zoo3_train(cwd: Path, *arguments: str) -> None:
    """``python -m rl_zoo3.train --algo ppo ...`` in ``cwd``, with this clipdecay importable."""
    source = Path(clipdecay.__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(source), os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--seed", "0", "--num-threads", "1", *arguments]
    done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]


@pytest.fixture(scope="module")
def zoo_logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three rl_zoo3 CartPole-v1 runs of 2048 steps in ``logs/ppo/``: rl_zoo3's hyperparameters
    (``clip_range: lin_0.2``), ``-params clip_range:0.2``, and the defaults with ``-tb tb``."""
    cwd = tmp_path_factory.mktemp("zoo")
    common = ["--env", "CartPole-v1", "-n", "2048", "-f", "logs", "--eval-freq", "1024", "--eval-episodes", "2"]
    rl_zoo3_train(cwd, *common)
    rl_zoo3_train(cwd, *common, "-params", "clip_range:0.2")
    rl_zoo3_train(cwd, *common, "-tb", "tb")
    return cwd


@pytest.mark.slow
def test_rl_zoo3_folders_load_with_their_schedule_and_budget(zoo_logs: Path) -> None:
    loaded = load.load_runs(zoo_logs / "logs")
    assert loaded.excluded == []
    runs = {run.seed: run for run in loaded.runs}
    assert {seed: run.schedule for seed, run in runs.items()} == {1: "linear", 2: "constant", 3: "linear"}
    assert "schedule 'linear' from config.yml clip_range='lin_0.2'" in runs[1].notes
    assert "schedule 'constant' from config.yml clip_range=0.2" in runs[2].notes
    assert "its 7 updates follow LinearClip(0.2)" in " ".join(runs[3].notes)  # 8 updates; SB3 logs the last never
    assert runs[1].updates is None and runs[2].updates is None
    np.testing.assert_allclose(runs[3].updates["progress_remaining"], PROGRESS)
    for run in loaded.runs:
        # -n 2048 in args.yml, not config.yml's 1e5: the curve is read every rollout up to 2048
        assert run.total_timesteps == 2048 and run.curve_grid[-1] == 2048
        assert run.evaluations is not None and len(run.evaluations) == 2 * 2
        assert_metrics_equal_sb3s_reading(run)


@pytest.mark.slow
def test_rl_zoo3_trains_pendulum_v0_from_clipdecay_envs(tmp_path: Path) -> None:
    conf = tmp_path / "pendulum.yml"
    hyperparams = {"n_timesteps": 2048, "policy": "MlpPolicy", "n_steps": 1024, "n_epochs": 1, "clip_range": 0.2}
    conf.write_text(yaml.safe_dump({"Pendulum-v0": hyperparams}))
    rl_zoo3_train(
        tmp_path, "--env", "Pendulum-v0", "--gym-packages", "clipdecay.envs", "-conf", str(conf), "-f", "logs"
    )
    folder = tmp_path / "logs" / "ppo" / "Pendulum-v0_1"
    header = json.loads((folder / "0.monitor.csv").read_text().splitlines()[0][1:])
    assert header["env_id"] == "Pendulum-v0"
    (run,) = load.load_runs(tmp_path / "logs").runs
    assert run.env_id == "Pendulum-v0" and run.schedule == "constant"
    assert len(run.episodes) == 2048 // 200 and run.episodes["l"].eq(200).all()  # Pendulum's 200-step limit
    assert run.episodes["r"].between(-16.3 * 200, 0).all()
