"""The paper's claims about Table 1, and a verdict on each from our runs (``docs/analysis.md``).

A claim that a schedule X is best on a task is judged from the 95% bootstrap interval of the
difference of means, X minus each other schedule (``comparisons.compare_schedules``): *supported* when
every such interval lies above 0, *contradicted* when one lies entirely below 0 (X is worse than
that schedule), otherwise *not distinguishable*. The probability of improvement of X over
each other schedule, with its interval, stands beside the verdict. Fewer than two seeds give no
interval: *not testable*. Claims about the "entire training" column are judged under each of its
readings.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from clipdecay.analysis.comparisons import BASELINE, MIN_SEEDS_FOR_VERDICT, aggregate_estimates, compare_schedules
from clipdecay.analysis.metrics import ALL_TRAINING, LAST_100, METRICS
from clipdecay.analysis.stats import AGGREGATE_REPS, BOOTSTRAP_REPS, DEFAULT_SEED, intervals_overlap

CLASSIC_CONTROL = ("CartPole-v1", "Pendulum-v0", "Acrobot-v1")
PYBULLET = ("HopperBulletEnv-v0", "Walker2DBulletEnv-v0", "HalfCheetahBulletEnv-v0")
PAPER_SCHEDULES = ("constant", "linear", "exponential")

SUPPORTED = "supported"
CONTRADICTED = "contradicted"
NOT_DISTINGUISHABLE = "not distinguishable"
NOT_TESTABLE = "not testable"
NO_DATA = "no data"


@dataclass(frozen=True)
class Claim:
    """One claim of the paper about its results.

    ``kind`` is ``best`` (``schedule`` has the highest value), ``equal`` (all schedules reach the
    same value, ``target`` when given) or ``improves`` (each of ``schedules`` has a probability of
    improvement over constant above 0.5 across ``tasks``).
    """

    claim_id: str
    statement: str
    quote: str
    kind: str
    paper_metrics: tuple[str, ...]
    tasks: tuple[str, ...]
    schedules: tuple[str, ...] = ()
    target: float | None = None


PAPER_CLAIMS: tuple[Claim, ...] = (
    Claim(
        "linear-best-all-training-classic",
        "linear is best over the entire training on each classic-control task",
        (
            "We found that the linear decaying clipping range gives the best performance during the whole training in "
            "each task."
        ),
        "best",
        (ALL_TRAINING,),
        CLASSIC_CONTROL,
        ("linear",),
    ),
    Claim(
        "exponential-best-last100-pendulum",
        "exponential is best over the last 100 episodes on Pendulum",
        (
            "if we look at only the last 100 episodes, the exponentially decreasing strategy gives better results in "
            "the case of the Pendulum problem"
        ),
        "best",
        (LAST_100,),
        ("Pendulum-v0",),
        ("exponential",),
    ),
    Claim(
        "linear-best-last100-acrobot",
        "linear is best over the last 100 episodes on Acrobot (results close)",
        "and the linear one with the Acrobot. In the latter, the results are close to each other",
        "best",
        (LAST_100,),
        ("Acrobot-v1",),
        ("linear",),
    ),
    Claim(
        "all-equal-500-last100-cartpole",
        "all schedules reach the maximum score 500 over the last 100 episodes on CartPole",
        "each algorithm got the same results in the Cart-Pole task, where they archived the maximum possible score",
        "equal",
        (LAST_100,),
        ("CartPole-v1",),
        PAPER_SCHEDULES,
        500.0,
    ),
    Claim(
        "linear-best-hopper",
        "linear is (slightly) best on Hopper, in both columns",
        (
            "The training of the hopping robot reported similar performance with each clipping approach and the linear "
            "one was only slightly better than the others."
        ),
        "best",
        (ALL_TRAINING, LAST_100),
        ("HopperBulletEnv-v0",),
        ("linear",),
    ),
    Claim(
        "exponential-best-walker-halfcheetah",
        "exponential is best on Walker and Half-Cheetah, over the entire training and the last 100 episodes",
        (
            "They not only exceed the other clipping strategies throughout the whole training but affect especially "
            "significantly the final performance."
        ),
        "best",
        (ALL_TRAINING, LAST_100),
        ("Walker2DBulletEnv-v0", "HalfCheetahBulletEnv-v0"),
        ("exponential",),
    ),
    Claim(
        "decay-improves-final-pybullet",
        "decaying the clip range improves the final performance on the PyBullet tasks",
        (
            "varying the clipping range can be beneficial, especially for more complex problems to achieve "
            "considerable improvement in the final performance."
        ),
        "improves",
        (LAST_100,),
        PYBULLET,
        ("linear", "exponential"),
    ),
)

VERDICT_COLUMNS: tuple[str, ...] = (
    "group",
    "claim",
    "statement",
    "quote",
    "env_id",
    "metric",
    "verdict",
    "differences",
    "improvement",
    "evidence",
)


@dataclass(frozen=True)
class Verdict:
    """A verdict on one claim, task and reading, with what it rests on (all as text for tables).

    ``differences``: each difference of means with its interval (``best`` claims);
    ``improvement``: each probability of improvement with its interval (``best`` and ``improves``);
    ``evidence``: the schedules' means, intervals and n, or the runs and tasks behind an estimate.
    """

    verdict: str
    evidence: str
    differences: str = ""
    improvement: str = ""


def readings_of(paper_metric: str) -> tuple[str, ...]:
    """Our metrics that read one paper column (``all_training``: three readings).

    :param paper_metric: ``all_training`` or ``last_100_episodes``.
    """
    if paper_metric == LAST_100:
        return ("last100",)
    return tuple(m.name for m in METRICS if m.paper_metric == paper_metric)


def describe_cell(row: pd.Series) -> str:
    """``linear 435.1 [420.3, 449.8] n=5``: a schedule's mean, interval and seed count.

    :param row: a ``comparisons.summarize`` row.
    """
    interval = "no interval" if np.isnan(row["ci_low"]) else f"[{row['ci_low']:.1f}, {row['ci_high']:.1f}]"
    return f"{row['schedule']} {row['mean']:.1f} {interval} n={int(row['n'])}"


def describe_comparison(row: pd.Series) -> tuple[str, str]:
    """``linear − constant +5.0 [+2.0, +8.0]`` and ``P(linear > constant) 0.89 [0.56, 1.00]``:
    a difference of means and a probability of improvement, each with its interval.

    :param row: a ``comparisons.compare_schedules`` row.
    """
    if np.isnan(row["ci_low"]):
        difference, improvement = "no interval", "no interval"
    else:
        difference = f"[{row['ci_low']:+.1f}, {row['ci_high']:+.1f}]"
        improvement = f"[{row['improvement_low']:.2f}, {row['improvement_high']:.2f}]"
    return (
        f"{row['schedule']} − {row['versus']} {row['difference']:+.1f} {difference}",
        f"P({row['schedule']} > {row['versus']}) {row['improvement']:.2f} {improvement}",
    )


def judge_best(cells: pd.DataFrame, comparisons: pd.DataFrame, schedule: str) -> Verdict:
    """Verdict on "``schedule`` is best" on one task and metric, from the intervals of the
    difference of means between ``schedule`` and each other schedule.

    Supported when every difference's interval lies above 0; contradicted when some difference's
    interval lies below 0 (``schedule`` is worse than that one); otherwise not distinguishable.
    Intervals are closed: one that reaches 0 contains it.

    :param cells: ``comparisons.summarize`` rows of one group, task and metric (one per schedule).
    :param comparisons: ``comparisons.compare_schedules`` rows of ``schedule`` against the others of
        ``cells`` on the same task and metric.
    :param schedule: the schedule claimed best.
    """
    cells = _in_schedule_order(cells)
    if schedule not in set(cells["schedule"]) or len(cells) < 2:
        return Verdict(NO_DATA, "needs the claimed schedule and at least one other: " + _present(cells))
    evidence = "; ".join(describe_cell(row) for _, row in cells.iterrows())
    described = [describe_comparison(row) for _, row in comparisons.iterrows()]
    differences, improvement = "; ".join(d for d, _ in described), "; ".join(p for _, p in described)
    leader = cells.loc[cells["mean"].idxmax(), "schedule"]
    if (cells["n"] < MIN_SEEDS_FOR_VERDICT).any():
        evidence = f"fewer than {MIN_SEEDS_FOR_VERDICT} seeds (highest mean: {leader}): {evidence}"
        return Verdict(NOT_TESTABLE, evidence, differences, improvement)
    better = comparisons[comparisons["ci_high"] < 0]["versus"].tolist()
    if better:
        return Verdict(CONTRADICTED, f"below {', '.join(better)}: {evidence}", differences, improvement)
    if (comparisons["ci_low"] > 0).all():
        return Verdict(SUPPORTED, evidence, differences, improvement)
    unresolved = comparisons[comparisons["ci_low"] <= 0]["versus"].tolist()
    return Verdict(
        NOT_DISTINGUISHABLE,
        f"the difference from {', '.join(unresolved)} may be 0 (highest mean: {leader}): {evidence}",
        differences,
        improvement,
    )


def judge_equal(cells: pd.DataFrame, target: float | None) -> Verdict:
    """Verdict and evidence on "all schedules score the same (``target``)".

    Supported when every pair of intervals overlaps and each contains ``target``.

    :param cells: ``comparisons.summarize`` rows of one group, task and metric.
    :param target: the value every schedule is claimed to reach, or None.
    """
    cells = _in_schedule_order(cells)
    if len(cells) < 2:
        return Verdict(NO_DATA, "needs at least two schedules: " + _present(cells))
    evidence = "; ".join(describe_cell(row) for _, row in cells.iterrows())
    if (cells["n"] < MIN_SEEDS_FOR_VERDICT).any():
        return Verdict(NOT_TESTABLE, f"fewer than {MIN_SEEDS_FOR_VERDICT} seeds: {evidence}")
    intervals = [(row["ci_low"], row["ci_high"]) for _, row in cells.iterrows()]
    overlapping = all(intervals_overlap(a, b) for a in intervals for b in intervals)
    on_target = target is None or all(low <= target <= high for low, high in intervals)
    return Verdict(SUPPORTED if overlapping and on_target else CONTRADICTED, evidence)


def judge_improvement(row: pd.Series | None) -> Verdict:
    """Verdict on "P(schedule > constant) > 0.5" across tasks from an aggregate-estimate row.

    :param row: a ``comparisons.aggregate_estimates`` row of statistic ``probability_of_improvement``,
        or None when it could not be computed.
    """
    if row is None:
        return Verdict(NO_DATA, "no task has runs of both schedules")
    improvement = (
        f"P({row['schedule']} > {row['versus']}) {row['estimate']:.2f} [{row['ci_low']:.2f}, {row['ci_high']:.2f}]"
    )
    evidence = f"{row['n_runs_per_task']} runs per task; tasks: {row['tasks']}"
    if row["n_runs_per_task"] < MIN_SEEDS_FOR_VERDICT:
        return Verdict(
            NOT_TESTABLE, f"fewer than {MIN_SEEDS_FOR_VERDICT} seeds per task: {evidence}", improvement=improvement
        )
    if row["ci_low"] > 0.5:
        return Verdict(SUPPORTED, evidence, improvement=improvement)
    if row["ci_high"] < 0.5:
        return Verdict(CONTRADICTED, evidence, improvement=improvement)
    return Verdict(NOT_DISTINGUISHABLE, f"interval contains 0.5: {evidence}", improvement=improvement)


def _in_schedule_order(cells: pd.DataFrame) -> pd.DataFrame:
    rank = {name: i for i, name in enumerate(PAPER_SCHEDULES)}
    return cells[cells["schedule"].isin(PAPER_SCHEDULES)].sort_values("schedule", key=lambda c: c.map(rank))


def _present(cells: pd.DataFrame) -> str:
    return ", ".join(sorted(cells["schedule"])) or "no runs"


def judge_claims(
    summary: pd.DataFrame,
    runs_table: pd.DataFrame,
    improvement: dict[tuple[str, str], pd.Series | None],
    claims: Sequence[Claim] = PAPER_CLAIMS,
    *,
    reps: int = BOOTSTRAP_REPS,
    aggregate_reps: int = AGGREGATE_REPS,
    seed: int = DEFAULT_SEED,
) -> pd.DataFrame:
    """One verdict per claim, task (or task set) and reading, for one group's runs.

    :param summary: ``comparisons.summarize`` rows of one group.
    :param runs_table: the group's runs (``metrics.metrics_table`` rows), whose seeds the
        difference intervals of ``best`` claims resample.
    :param improvement: for ``improves`` claims, the probability-of-improvement row per
        (claim id, schedule), computed on the claim's tasks (None where it could not be); a claim
        with no entry at all (none of its tasks ran) is not judged.
    :param claims: the claims to judge (the paper's, by default).
    :param reps: resamples of the difference intervals.
    :param aggregate_reps: resamples of the probability-of-improvement intervals.
    :param seed: seed of every bootstrap.
    :returns: rows of ``VERDICT_COLUMNS``.
    """
    group = str(summary["group"].iloc[0]) if len(summary) else ""
    rows = []
    for claim in claims:
        base = {"group": group, "claim": claim.claim_id, "statement": claim.statement, "quote": claim.quote}
        if claim.kind == "improves":
            if not any(claim_id == claim.claim_id for claim_id, _ in improvement):
                continue
            for schedule in claim.schedules:
                estimate = improvement.get((claim.claim_id, schedule))
                verdict = judge_improvement(estimate)
                tasks = ", ".join(claim.tasks) if estimate is None else estimate["tasks"]
                rows.append(
                    {
                        **base,
                        "env_id": tasks,
                        "metric": "last100",
                        **asdict(verdict),
                        "verdict": f"{verdict.verdict} ({schedule})",
                    }
                )
            continue
        for paper_metric in claim.paper_metrics:
            for reading in readings_of(paper_metric):
                for task in claim.tasks:
                    cells = summary[(summary["metric"] == reading) & (summary["env_id"] == task)]
                    if cells.empty:
                        continue
                    if claim.kind == "best":
                        values = _seed_values(runs_table, task, reading)
                        comparisons = compare_schedules(
                            values, claim.schedules[0], reps=reps, aggregate_reps=aggregate_reps, seed=seed
                        )
                        verdict = judge_best(cells, comparisons, claim.schedules[0])
                    else:
                        verdict = judge_equal(cells, claim.target)
                    rows.append({**base, "env_id": task, "metric": reading, **asdict(verdict)})
    return pd.DataFrame(rows, columns=list(VERDICT_COLUMNS))


def _seed_values(runs_table: pd.DataFrame, task: str, metric: str) -> dict[str, np.ndarray]:
    """Per paper schedule with a reading on ``task``, its seeds' values of ``metric``."""
    cell = runs_table[runs_table["env_id"] == task].dropna(subset=[metric])
    return {
        schedule: cell[cell["schedule"] == schedule][metric].to_numpy(dtype=float)
        for schedule in PAPER_SCHEDULES
        if (cell["schedule"] == schedule).any()
    }


def improvement_claims(claims: Sequence[Claim] = PAPER_CLAIMS) -> list[Claim]:
    """The claims judged by probability of improvement over constant (``kind == 'improves'``).

    :param claims: the claims considered.
    """
    return [claim for claim in claims if claim.kind == "improves"]


def improvement_estimates(
    runs_table: pd.DataFrame,
    claims: Sequence[Claim] = PAPER_CLAIMS,
    *,
    aggregate_reps: int = AGGREGATE_REPS,
    seed: int = DEFAULT_SEED,
) -> dict[tuple[str, str], pd.Series | None]:
    """For each ``improves`` claim with a task in ``runs_table``, the probability that a run of
    each of its schedules beats one of constant over the last 100 episodes, on the claim's tasks: the
    ``improvement`` argument of ``judge_claims``.

    :param runs_table: one group's runs (``metrics.metrics_table`` rows).
    :param claims: the claims considered (the paper's, by default).
    :param aggregate_reps: resamples of the stratified bootstrap (``stats.interval_estimates``).
    :param seed: seed of the bootstrap.
    :returns: the estimate's row (``comparisons.AGGREGATE_COLUMNS``) per (claim id, schedule); None where the
        schedule has no runs.
    """
    improvement: dict[tuple[str, str], pd.Series | None] = {}
    for claim in improvement_claims(claims):
        claim_runs = runs_table[runs_table["env_id"].isin(claim.tasks)]
        if claim_runs.empty:
            continue
        compared = [BASELINE, *[s for s in claim.schedules if s in set(claim_runs["schedule"])]]
        estimates, _ = aggregate_estimates(claim_runs, "last100", compared, reps=aggregate_reps, seed=seed)
        poi = estimates[estimates["statistic"] == "probability_of_improvement"]
        for schedule in claim.schedules:
            rows = poi[poi["schedule"] == schedule]
            improvement[(claim.claim_id, schedule)] = rows.iloc[0] if len(rows) else None
    return improvement
