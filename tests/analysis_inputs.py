"""Inputs of the analysis tests: hand-made clipdecay run directories, zoo log folders, tiny score
tables with known answers, and pre-registrations with per-run tables for the confirmatory round
(shared by the test files of the analysis modules)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from clipdecay import rundir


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


def score_table(rows: list[tuple[str, str, int, float]]) -> pd.DataFrame:
    """One row per run: group g, task, schedule, seed and last100 (tiny score tables of known answers)."""
    return pd.DataFrame([{"group": "g", "env_id": e, "schedule": s, "seed": k, "last100": v} for e, s, k, v in rows])


# Three seeds each, so every resampled mean is hand-computable: with k of the 3 draws on the odd value
# out (k ~ Binomial(3, 1/3)), linear [4, 10, 10] resamples to 10, 8, 6, 4 and constant [0, 0, 6] to 0, 2,
# 4, 6, with probabilities 8/27, 12/27, 6/27, 1/27. Separately, 1/27 = 3.7% > 2.5% puts each interval at
# its extremes, [4, 10] and [0, 6]: they overlap. Their difference is <= 0 with probability
# (1/27)(7/27) + (6/27)(1/27) = 13/729 = 1.8% < 2.5% and <= 2 with 73/729 = 10%, so its interval starts
# at 2 (and ends at 10 - 0, probability 64/729 = 8.8%): it excludes 0.
LINEAR_SEEDS, CONSTANT_SEEDS = [4.0, 10.0, 10.0], [0.0, 0.0, 6.0]


def pendulum_summary() -> pd.DataFrame:
    """``comparisons.summarize`` rows of one Pendulum-v0 cell per schedule, linear the best."""
    return pd.DataFrame(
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


# The header of a pre-registration's yaml block: two seed ranges, the hypotheses to follow.
PREREG_HEADER = """runs: confirmatory
exploratory: results
engine: jax
alpha: 0.05
correction: holm
power: 0.8
seeds:
  fresh: [100, 104]
  short: [100, 102]
hypotheses:
"""


def write_prereg(tmp_path: Path, hypotheses: str, header: str = PREREG_HEADER) -> Path:
    """A pre-registration document in ``tmp_path`` (another fenced block before its yaml block)."""
    path = tmp_path / "prereg.md"
    path.write_text(
        f"# A pre-registration\n\n```sh\necho not yaml\n```\n\n```yaml\n{header}{hypotheses}```\n\nAfter.\n"
    )
    return path


def flow(**fields: object) -> str:
    """One hypothesis as a line of the yaml block, its fields in the order given."""
    return "  - {" + ", ".join(f"{key}: {value}" for key, value in fields.items()) + "}\n"


WELCH_FIELDS = {"claim": "lin-best", "suite": "s", "env": "E", "reading": "mean_all", "test": "welch"}
WELCH = flow(id="A1", **WELCH_FIELDS, schedule="lin", versus="con", direction="greater", seeds="fresh")


def runs_table(
    cells: dict[tuple[str, str, str], list[float]], first_seed: int = 100, engine: str = "jax"
) -> pd.DataFrame:
    """A per-run table: ``cells`` maps (suite, env, schedule) to one reading per seed from ``first_seed``;
    mean_all and last100 both take the reading."""
    rows = [
        {
            "group": f"{suite}/{engine}",
            "suite": suite,
            "engine": engine,
            "env_id": env,
            "schedule": schedule,
            "seed": first_seed + i,
            "mean_all": value,
            "last100": value,
        }
        for (suite, env, schedule), values in cells.items()
        for i, value in enumerate(values)
    ]
    return pd.DataFrame(rows)


LAST100_ON_E = {"suite": "s", "env": "E", "reading": "last100"}
# fmt: off
# Five hypotheses of every test on the runs of family_runs: B4 has one run in an arm, B5 compares suites.
CONFIRMATORY_FAMILY = "".join(
    [
        flow(id="B1", **WELCH_FIELDS, schedule="lin", versus="con", direction="greater", seeds="fresh"),
        flow(id="B2", claim="at-ten", **LAST100_ON_E, test="one-sample", schedule="con", value=10, direction="less",
             seeds="fresh"),
        flow(id="B3", claim="lin-fails-less", **LAST100_ON_E, test="fisher", schedule="lin", versus="con", threshold=5,
             direction="less", seeds="fresh"),
        flow(id="B4", **{**WELCH_FIELDS, "env": "F"}, schedule="lin", versus="con", direction="greater", seeds="fresh"),
        flow(id="B5", **{**WELCH_FIELDS, "claim": "other-suite", "suite": "t"}, versus_suite="s", schedule="kl",
             versus="con", direction="greater", seeds="short"),
    ]
)
# fmt: on


def family_runs() -> pd.DataFrame:
    """The runs of ``CONFIRMATORY_FAMILY`` at seeds 100-105, with runs of another engine and a run without a reading."""
    runs = runs_table(
        {
            ("s", "E", "lin"): [20.0, 21.0, 22.0, 23.0, 24.0],
            ("s", "E", "con"): [1.0, 2.0, 3.0, 9.0, 10.0, 99.0],  # seed 105 lies outside the range
            ("s", "F", "lin"): [5.0],  # one run: B4 cannot be tested
            ("s", "F", "con"): [1.0, 2.0],
            ("t", "E", "kl"): [30.0, 31.0, 32.0],
        }
    )
    other_engine = runs_table({("s", "E", "lin"): [-1e6, -1e6, -1e6]}, engine="sb3")
    no_reading = runs_table({("t", "E", "kl"): [np.nan]}, first_seed=103)
    return pd.concat([runs, other_engine, no_reading], ignore_index=True)
