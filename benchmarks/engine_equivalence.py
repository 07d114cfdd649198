"""Does the jax engine learn as the sb3 engine does? The same paper specs, many seeds, on both engines.

For each task (the ``paper`` suite's spec of one schedule, seeds 0..n-1):

* sb3: ``clipdecay.runner.run_grid`` (what ``clipdecay run`` uses), one run per worker process,
  ``--workers`` at a time, each on one torch thread;
* jax: the same runner, which trains all seeds of a task as one ``train_group`` program, one task
  at a time, after the sb3 runs (the two engines never share the cores).

Then, per engine and task, ``last100`` and ``mean_all`` (from each run's ``result.json``): the mean over
seeds with its 95% percentile bootstrap interval (``clipdecay.analysis.stats.bootstrap_mean_ci``), and
the two-sample tests of "same distribution": Welch's t-test (means) and the Mann-Whitney U test (ranks),
two-sided p-values. A large p-value says the seeds cannot tell the engines apart, not that they are the
same; read it with the intervals and n.

Run directories are kept under ``--out`` (``<out>/paper/<engine>/<env>/<schedule>/seed_<k>``) and a run
already done with the same spec is not trained again: an interrupted benchmark resumes where it
stopped, and runs made beforehand with ``clipdecay run paper --schedules constant --set eval_freq=0``
into the same ``--out`` count (they are the same specs). Evaluation is off (``eval_freq=0``; it
changes no training metric) unless ``--set eval_freq=10000`` asks for it.

    .venv/bin/python benchmarks/engine_equivalence.py                          # 10 seeds, suite budgets (hours)
    .venv/bin/python benchmarks/engine_equivalence.py --envs CartPole-v1 --seeds 20
    .venv/bin/python benchmarks/engine_equivalence.py --timesteps Acrobot-v1=300000 Pendulum-v0=300000
    .venv/bin/python benchmarks/engine_equivalence.py --seeds 2 --timesteps 2048 --out /tmp/eq   # smoke test
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import scipy.stats

from clipdecay import rundir, runner
from clipdecay.analysis.stats import bootstrap_mean_ci
from clipdecay.spec import RunSpec, load_suite, parse_overrides

ENGINES = ("sb3", "jax")
METRICS = ("last100", "mean_all")
DEFAULT_ENVS = ("CartPole-v1", "Acrobot-v1", "Pendulum-v0")
HEADER = (
    "task",
    "metric",
    "sb3: mean [95% CI] (n)",
    "jax: mean [95% CI] (n)",
    "jax - sb3",
    "Welch t p",
    "Mann-Whitney U p",
)


def run_engine(specs: list[RunSpec], out: Path, workers: int) -> list[str]:
    """Train ``specs`` with ``clipdecay run``'s runner (done runs are skipped); the failures, as lines."""
    summary = runner.run_grid(specs, out, workers=workers, quiet=True)
    print(summary.describe(), flush=True)
    return [f"{run_dir}: {error}" for run_dir, error in summary.failed.items()]


def budget_overrides(values: list[str], envs: list[str]) -> dict[str, dict[str, int]]:
    """``{env: {"total_timesteps": n}}`` from ``["N"]`` (every task) or ``["ENV=N", ...]``."""
    budgets: dict[str, dict[str, int]] = {}
    for value in values:
        env_id, sep, number = value.rpartition("=")
        for target in [env_id] if sep else envs:
            budgets[target] = {"total_timesteps": int(number)}
    return budgets


def metric_values(specs: list[RunSpec], out: Path, metric: str) -> np.ndarray:
    """The metric of every done run of ``specs`` (failed and incomplete runs are left out)."""
    results = [rundir.read_result(spec.run_dir(out)) for spec in specs]
    return np.array([r[metric] for r in results if r is not None and r["status"] == "done" and r[metric] is not None])


def cell(values: np.ndarray) -> str:
    if values.size == 0:
        return "none (n=0)"
    low, high = bootstrap_mean_ci(values)
    interval = f" [{low:.1f}, {high:.1f}]" if not math.isnan(low) else ""
    return f"{values.mean():.1f}{interval} (n={values.size})"


def p_values(a: np.ndarray, b: np.ndarray) -> tuple[str, str]:
    """Welch's t-test and Mann-Whitney U, two-sided; "n/a" where a test is undefined (n < 2, or no spread)."""
    if a.size < 2 or b.size < 2:
        return "n/a", "n/a"
    welch = float(scipy.stats.ttest_ind(a, b, equal_var=False).pvalue)
    mann_whitney = float(scipy.stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
    return tuple("n/a" if math.isnan(p) else f"{p:.3f}" for p in (welch, mann_whitney))


def row(cells: tuple[str, ...]) -> str:
    return "| " + " | ".join(cells) + " |"


def table(groups: dict[tuple[str, str], list[RunSpec]], envs: list[str], out: Path) -> str:
    lines = [row(HEADER), row(("---",) * len(HEADER))]
    for env_id in envs:
        for metric in METRICS:
            sb3, jax = (metric_values(groups[engine, env_id], out, metric) for engine in ENGINES)
            difference = f"{jax.mean() - sb3.mean():+.1f}" if sb3.size and jax.size else "n/a"
            welch, mann_whitney = p_values(sb3, jax)
            lines.append(row((env_id, metric, cell(sb3), cell(jax), difference, welch, mann_whitney)))
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=list(DEFAULT_ENVS), help="tasks of the paper suite")
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 per engine and task")
    parser.add_argument("--schedule", default="constant", help="one of the paper suite's schedules")
    parser.add_argument(
        "--timesteps",
        nargs="+",
        default=[],
        metavar="[ENV=]N",
        help="budget per run: N for every task, or ENV=N per task (default: the suite's)",
    )
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="any other spec field, as clipdecay train --set (repeatable)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("runs/engine-equivalence"), help="run directories, kept")
    parser.add_argument("--workers", type=int, default=2, help="sb3 runs at a time (one core each)")
    args = parser.parse_args()

    suite = load_suite("paper")
    overrides = {"eval_freq": 0, **parse_overrides(args.overrides)}
    budgets = budget_overrides(args.timesteps, args.envs)
    groups = {
        (engine, env_id): [
            suite.spec(env_id, args.schedule, seed, {**overrides, **budgets.get(env_id, {})}, engine)
            for seed in range(args.seeds)
        ]
        for env_id in args.envs
        for engine in ENGINES
    }
    errors = run_engine([spec for env_id in args.envs for spec in groups["sb3", env_id]], args.out, args.workers)
    errors += run_engine([spec for env_id in args.envs for spec in groups["jax", env_id]], args.out, 1)

    budgets = ", ".join(f"{env_id} {groups['sb3', env_id][0].total_timesteps:,}" for env_id in args.envs)
    markdown = (
        f"# Engine equivalence: sb3 against jax\n\n"
        f"paper suite, schedule {args.schedule}, seeds 0..{args.seeds - 1} per engine; steps per run: {budgets}; "
        f"overrides {overrides}. Cells: mean over seeds, 95% percentile bootstrap interval, n (done runs with an "
        f"episode); p-values two-sided.\n\n{table(groups, args.envs, args.out)}\n"
    )
    if errors:
        markdown += "\nFailed runs (left out):\n\n" + "\n".join(f"- {error}" for error in errors) + "\n"
    print("\n" + markdown)
    (args.out / "equivalence.md").write_text(markdown)
    print(f"written: {args.out / 'equivalence.md'}")


if __name__ == "__main__":
    main()
