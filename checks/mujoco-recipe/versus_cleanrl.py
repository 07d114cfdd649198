"""Our constant clip on the `mujoco` grid's 10 seeds against CleanRL's own script run on this machine.

    .venv/bin/python checks/mujoco-recipe/versus_cleanrl.py > checks/mujoco-recipe/versus-cleanrl.csv

Ours: the constant runs of ``mujoco/jax`` in the committed report's ``runs.csv`` (Gymnasium v5 tasks).
CleanRL's: ``cleanrl-<task>-v4.csv`` beside this file (``cleanrl_returns.py`` over its logs; v4 tasks,
as in its benchmark). For each task and reading, the difference of means (ours minus CleanRL's) with
Welch's two-sided 95% interval and two-sided p (``scipy.stats.ttest_ind``, ``equal_var=False``).
"""

import csv
import sys
from pathlib import Path

import pandas as pd
import scipy.stats

HERE = Path(__file__).resolve().parent
TASKS = {"Hopper-v5": "cleanrl-hopper-v4.csv", "HalfCheetah-v5": "cleanrl-halfcheetah-v4.csv"}
READINGS = ("last100", "mean_all")

runs = pd.read_csv(HERE.parent.parent / "results" / "report" / "runs.csv")
ours_all = runs[(runs["group"] == "mujoco/jax") & (runs["schedule"] == "constant")]
writer = csv.writer(sys.stdout, lineterminator="\n")
writer.writerow(["env_id", "metric", "n", "mean", "sd", "n_cleanrl", "mean_cleanrl", "sd_cleanrl",
                 "difference", "ci_low", "ci_high", "p"])  # fmt: skip
for env_id, cleanrl_file in TASKS.items():
    ours = ours_all[ours_all["env_id"] == env_id]
    cleanrl = pd.read_csv(HERE / cleanrl_file)
    for metric in READINGS:
        a, b = ours[metric].to_numpy(float), cleanrl[metric].to_numpy(float)
        test = scipy.stats.ttest_ind(a, b, equal_var=False)
        interval = test.confidence_interval(0.95)
        writer.writerow([env_id, metric, len(a), f"{a.mean():.2f}", f"{a.std(ddof=1):.2f}", len(b), f"{b.mean():.2f}",
                         f"{b.std(ddof=1):.2f}", f"{a.mean() - b.mean():.2f}", f"{interval.low:.2f}",
                         f"{interval.high:.2f}", f"{test.pvalue:.4f}"])  # fmt: skip
