"""The paper's "exponential is best on Walker and Half-Cheetah", 3 seeds per schedule: how small
can a p-value be, and how small is it?

Why: with 3 runs against 3, the report's percentile-bootstrap interval of a difference of means has
no width when the two groups do not overlap (every resample keeps the order), so "supported" there
says less than it seems. An exact permutation test says how often a split of the same 6 numbers
into 3 + 3 gives a difference of means at least as large as the one observed; with 3 + 3 the
smallest one-sided p it can give is 1/20 = 0.05: the observed split is one of C(6, 3) = 20.

    .venv/bin/python checks/exponential-permutation/permutation.py > checks/exponential-permutation/output.md
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import scipy.stats

from clipdecay.analysis.report import markdown_table

ENVS = ["Walker2DBulletEnv-v0", "HalfCheetahBulletEnv-v0"]
READINGS = ["mean_all", "curve_mean", "eval_mean", "last100", "eval_last"]
PAIRS = [("exponential", "constant"), ("exponential", "linear"), ("constant", "linear")]
RUNS = Path(__file__).resolve().parents[2] / "results" / "report" / "runs.csv"


def permutation_p(a: list[float], b: list[float]) -> tuple[int, int]:
    """Splits of a + b into groups of len(a) and len(b) whose mean(first) - mean(second) is at
    least the observed one, and the number of splits (one-sided, exact: scipy enumerates every split)."""
    result = scipy.stats.permutation_test(
        (a, b), lambda x, y: np.mean(x) - np.mean(y), permutation_type="independent",
        n_resamples=np.inf, alternative="greater",
    )
    splits = len(result.null_distribution)
    return round(result.pvalue * splits), splits


def main() -> None:
    runs = pd.read_csv(RUNS)
    print("# Exact one-sided permutation test of the difference of means, paper/jax\n")
    print(f"From `{RUNS.relative_to(RUNS.parents[2])}` (the report's per-run readings).")
    columns = ["reading", "difference", "mean difference", "runs", "p (one-sided)"]
    for env_id in ENVS:
        env_runs = runs[(runs["group"] == "paper/jax") & (runs["env_id"] == env_id)]
        rows = []
        for reading in READINGS:
            for x, y in PAIRS:
                a = env_runs.loc[env_runs["schedule"] == x, reading].tolist()
                b = env_runs.loc[env_runs["schedule"] == y, reading].tolist()
                at_least, splits = permutation_p(a, b)
                rows.append([reading, f"{x} − {y}", f"{sum(a) / len(a) - sum(b) / len(b):+.1f}",
                             f"{len(a)} v {len(b)}", f"{at_least}/{splits} = {at_least / splits:.2f}"])
        print(f"\n## {env_id}\n")
        print(markdown_table(pd.DataFrame(rows, columns=columns)))

if __name__ == "__main__":
    main()
