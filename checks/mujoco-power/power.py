"""The power of the MuJoCo grid's verdicts: for each decaying schedule against the constant clip, on
each task and reading, the smallest difference its seeds detect with 80% power, and the seeds per arm
the observed difference would need.

    .venv/bin/python checks/mujoco-power/power.py results/report/table1.csv mujoco/jax > checks/mujoco-power/power.csv

A verdict is "better" or "worse" when the 95% bootstrap interval of the difference excludes 0
(``analysis.comparisons.versus_baseline``). Its power is taken as that of the two-sided Welch t-test at
5%, that is the one-sided test at 2.5% on each side (``analysis.power.welch_power``), with each arm's
standard deviation from the grid itself (``table1.csv``'s ``std``, ``n``).
"""

import csv
import sys

from clipdecay.analysis.power import seeds_needed, smallest_detectable, welch_power

TABLE, GROUP = sys.argv[1], sys.argv[2]
METRICS = ("last100", "mean_all", "eval_mean", "eval_last")
ALPHA_EACH_SIDE = 0.025
POWER = 0.8

with open(TABLE, newline="") as handle:
    cells = {
        (row["env_id"], row["metric"], row["schedule"]): row
        for row in csv.DictReader(handle)
        if row["group"] == GROUP and row["metric"] in METRICS
    }


def power_of(sd: float, sd_versus: float, n: int, n_versus: int, difference: float) -> tuple[float, int | None]:
    """The smallest difference ``n`` against ``n_versus`` seeds detect, and the seeds a side ``difference`` needs."""
    detectable = smallest_detectable(
        lambda d: float(welch_power(d, sd, sd_versus, n, n_versus, ALPHA_EACH_SIDE)),
        POWER,
        upper=100 * (sd + sd_versus),
    )
    needed = seeds_needed(lambda k: float(welch_power(abs(difference), sd, sd_versus, k, k, ALPHA_EACH_SIDE)), POWER)
    return detectable, needed


writer = csv.writer(sys.stdout, lineterminator="\n")
writer.writerow(["env_id", "metric", "schedule", "versus", "n", "n_versus", "sd", "sd_versus", "versus_mean",
                 "difference", "detectable", "detectable_share", "seeds_needed"])  # fmt: skip
for (env_id, metric, schedule), row in sorted(cells.items()):
    if schedule == "constant":
        continue
    base = cells[(env_id, metric, "constant")]
    sd, sd_versus, n, n_versus = float(row["std"]), float(base["std"]), int(row["n"]), int(base["n"])
    difference = float(row["mean"]) - float(base["mean"])
    detectable, needed = power_of(sd, sd_versus, n, n_versus, difference)
    writer.writerow([env_id, metric, schedule, "constant", n, n_versus, f"{sd:.2f}", f"{sd_versus:.2f}",
                     f"{float(base['mean']):.2f}", f"{difference:.2f}", f"{detectable:.2f}",
                     f"{detectable / abs(float(base['mean'])):.4f}", "" if needed is None else needed])  # fmt: skip
