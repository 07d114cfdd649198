"""The training-episode returns of CleanRL's ``ppo_continuous_action.py`` runs, read from what the script
prints (``global_step=..., episodic_return=[...]``), summarized as clipdecay summarizes its runs:
``mean_all`` over every episode, ``last100`` over the last 100 (``rundir.headline_metrics``).

    python checks/mujoco-recipe/cleanrl_returns.py halfcheetah_seed1.log ... > checks/mujoco-recipe/cleanrl-halfcheetah-v4.csv

Each log is one run's standard output; its seed is read from the file name (``..._seed<k>.log``).
"""

import csv
import re
import sys
from pathlib import Path

from clipdecay.rundir import headline_metrics

LINE = re.compile(r"global_step=(\d+), episodic_return=\[([-0-9.eE+]+)\]")

writer = csv.writer(sys.stdout, lineterminator="\n")
writer.writerow(["seed", "episodes", "last_global_step", "mean_all", "last100"])
for path in map(Path, sys.argv[1:]):
    seed = int(re.search(r"seed(\d+)", path.name).group(1))
    steps, returns = zip(*((int(m[1]), float(m[2])) for m in LINE.finditer(path.read_text())), strict=True)
    metrics = headline_metrics(returns)
    writer.writerow([seed, metrics["episodes"], steps[-1], f"{metrics['mean_all']:.4f}", f"{metrics['last100']:.4f}"])
