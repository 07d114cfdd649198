"""Walker2DBulletEnv-v0: the authors' three runs beside ours, update by update and at the end.

Why: the authors' constant-clip Walker2D run is far below every one of our constant seeds
(``results/report/authors_percentiles.csv``). A setup difference would show from the first updates
on; a run that settles on a poor gait shows only later. Both are read here through
``clipdecay.analysis.load`` (the report's loader; the authors' per-update values come from their
TensorBoard events, ours from ``updates.csv.gz``):

    .venv/bin/python checks/walker-authors-constant/compare.py > checks/walker-authors-constant/output.md
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from clipdecay.analysis.load import Run, load_runs
from clipdecay.analysis.metrics import run_metrics
from clipdecay.analysis.report import markdown_table

ENV = "Walker2DBulletEnv-v0"
UPDATES = [1, 2, 5, 10, 25, 50, 100, 150, 200, 244]  # the authors' events hold 244 updates
COLUMNS = ["clip_range", "clip_fraction", "approx_kl", "explained_variance", "entropy"]
REPO = Path(__file__).resolve().parents[2]


def walker_runs(root: Path, who: str) -> list[tuple[str, Run]]:
    runs = [run for run in load_runs(root).runs if run.env_id == ENV]
    runs.sort(key=lambda run: (run.schedule, run.path.name))
    return [(f"{who} {run.schedule} ({run.path.name})", run) for run in runs]


def per_update(run: Run) -> pd.DataFrame:
    updates = run.updates.set_index("update").loc[UPDATES]
    frame = updates[COLUMNS].copy()
    frame.insert(0, "last100", run.last100_at(updates["timestep"].to_numpy()))
    frame.insert(0, "timestep", updates["timestep"])
    return frame


def at_the_end(label: str, run: Run) -> dict[str, object]:
    """The report's mean_all, last100 and eval_last (``run_metrics``), and the last evaluation's pace."""
    metrics = run_metrics(run)
    evaluations = run.evaluations
    last = evaluations[evaluations["timestep"] == evaluations["timestep"].max()]
    return {
        "run": label,
        "mean_all": round(metrics["mean_all"], 1),
        "last100": round(metrics["last100"], 1),
        "last eval: mean return": round(metrics["eval_last"], 1),
        "last eval: mean length": round(float(last["length"].mean()), 1),
        "last eval: return per step": round(float(last["return"].sum() / last["length"].sum()), 2),
        "best eval mean over the run": round(float(evaluations.groupby("timestep")["return"].mean().max()), 1),
    }


def main() -> None:
    runs = walker_runs(REPO.parent / "shared/paper/authors-logs/ppo", "authors'")
    runs += walker_runs(REPO / "results/paper/jax", "ours,")
    print(f"# {ENV}: the authors' runs beside ours\n")
    print("From `checks/walker-authors-constant/compare.py`. `last100` is the mean return of the last 100")
    print("training episodes finished when the update ran (after its rollout); `entropy` is SB3's (minus")
    print("`train/entropy_loss` for the authors'). The authors' folders are named by rl-zoo's run counter.\n")
    print(markdown_table(pd.DataFrame([at_the_end(label, run) for label, run in runs])))
    for label, run in runs:
        print(f"\n## {label}\n")
        print(markdown_table(per_update(run).round(3).reset_index()))


if __name__ == "__main__":
    main()
