"""The paper's claims about Table 1, and a verdict on each from our runs (``docs/analysis.md``).

A claim that a schedule is best on a task is *supported* when its interval lies above every
other schedule's interval, *contradicted* when another schedule's interval lies above its own,
and *not distinguishable* when the intervals overlap. Fewer than two seeds give no interval:
*not testable*. Claims about the "entire training" column are judged under each of its readings.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from clipdecay.analysis.metrics import ALL_TRAINING, LAST_100, METRICS
from clipdecay.analysis.stats import intervals_overlap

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

VERDICT_COLUMNS: tuple[str, ...] = ("group", "claim", "statement", "quote", "env_id", "metric", "verdict", "evidence")


def readings_of(paper_metric: str) -> tuple[str, ...]:
    """Our metrics that read one paper column (``all_training``: three readings).

    :param paper_metric: ``all_training`` or ``last_100_episodes``.
    """
    if paper_metric == LAST_100:
        return ("last100",)
    return tuple(m.name for m in METRICS if m.paper_metric == paper_metric)


def describe_cell(row: pd.Series) -> str:
    """``linear 435.1 [420.3, 449.8] n=5``: a schedule's mean, interval and seed count.

    :param row: a ``stats.summarize`` row.
    """
    interval = "no interval" if np.isnan(row["ci_low"]) else f"[{row['ci_low']:.1f}, {row['ci_high']:.1f}]"
    return f"{row['schedule']} {row['mean']:.1f} {interval} n={int(row['n'])}"


def judge_best(cells: pd.DataFrame, schedule: str) -> tuple[str, str]:
    """Verdict and evidence on "``schedule`` is best" from the cells of one task and metric.

    :param cells: ``stats.summarize`` rows of one group, task and metric (one per schedule).
    :param schedule: the schedule claimed best.
    """
    cells = _in_schedule_order(cells)
    if schedule not in set(cells["schedule"]) or len(cells) < 2:
        return NO_DATA, "needs the claimed schedule and at least one other: " + _present(cells)
    evidence = "; ".join(describe_cell(row) for _, row in cells.iterrows())
    leader = cells.loc[cells["mean"].idxmax(), "schedule"]
    if (cells["n"] < 2).any():
        return NOT_TESTABLE, f"fewer than 2 seeds, no interval (highest mean: {leader}): {evidence}"
    claimed = cells[cells["schedule"] == schedule].iloc[0]
    claimed_interval = (claimed["ci_low"], claimed["ci_high"])
    rivals = cells[cells["schedule"] != schedule]
    if any(row["ci_low"] > claimed_interval[1] for _, row in rivals.iterrows()):
        return CONTRADICTED, evidence
    if all(claimed_interval[0] > row["ci_high"] for _, row in rivals.iterrows()):
        return SUPPORTED, evidence
    return NOT_DISTINGUISHABLE, f"intervals overlap (highest mean: {leader}): {evidence}"


def judge_equal(cells: pd.DataFrame, target: float | None) -> tuple[str, str]:
    """Verdict and evidence on "all schedules score the same (``target``)".

    Supported when every pair of intervals overlaps and each contains ``target``.

    :param cells: ``stats.summarize`` rows of one group, task and metric.
    :param target: the value every schedule is claimed to reach, or None.
    """
    cells = _in_schedule_order(cells)
    if len(cells) < 2:
        return NO_DATA, "needs at least two schedules: " + _present(cells)
    evidence = "; ".join(describe_cell(row) for _, row in cells.iterrows())
    if (cells["n"] < 2).any():
        return NOT_TESTABLE, f"fewer than 2 seeds, no interval: {evidence}"
    intervals = [(row["ci_low"], row["ci_high"]) for _, row in cells.iterrows()]
    overlapping = all(intervals_overlap(a, b) for a in intervals for b in intervals)
    on_target = target is None or all(low <= target <= high for low, high in intervals)
    return (SUPPORTED if overlapping and on_target else CONTRADICTED), evidence


def judge_improvement(row: pd.Series | None) -> tuple[str, str]:
    """Verdict and evidence on "P(schedule > constant) > 0.5" from an aggregate-estimate row.

    :param row: a ``stats.aggregate_estimates`` row of statistic ``probability_of_improvement``,
        or None when it could not be computed.
    """
    if row is None:
        return NO_DATA, "no task has runs of both schedules"
    evidence = (
        f"P({row['schedule']} > {row['versus']}) = {row['estimate']:.2f} "
        f"[{row['ci_low']:.2f}, {row['ci_high']:.2f}], {row['n_runs_per_task']} runs per task; tasks: {row['tasks']}"
    )
    if row["n_runs_per_task"] < 2:
        return NOT_TESTABLE, f"fewer than 2 seeds per task: {evidence}"
    if row["ci_low"] > 0.5:
        return SUPPORTED, evidence
    if row["ci_high"] < 0.5:
        return CONTRADICTED, evidence
    return NOT_DISTINGUISHABLE, f"interval contains 0.5: {evidence}"


def _in_schedule_order(cells: pd.DataFrame) -> pd.DataFrame:
    rank = {name: i for i, name in enumerate(PAPER_SCHEDULES)}
    return cells[cells["schedule"].isin(PAPER_SCHEDULES)].sort_values("schedule", key=lambda c: c.map(rank))


def _present(cells: pd.DataFrame) -> str:
    return ", ".join(sorted(cells["schedule"])) or "no runs"


def judge_claims(
    summary: pd.DataFrame,
    improvement: dict[tuple[str, str], pd.Series | None],
    claims: Sequence[Claim] = PAPER_CLAIMS,
) -> pd.DataFrame:
    """One verdict per claim, task (or task set) and reading, for one group's runs.

    :param summary: ``stats.summarize`` rows of one group.
    :param improvement: for ``improves`` claims, the probability-of-improvement row per
        (claim id, schedule), computed on the claim's tasks (None where it could not be); a claim
        with no entry at all (none of its tasks ran) is not judged.
    :param claims: the claims to judge (the paper's, by default).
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
                verdict, evidence = judge_improvement(estimate)
                tasks = ", ".join(claim.tasks) if estimate is None else estimate["tasks"]
                rows.append(
                    {
                        **base,
                        "env_id": tasks,
                        "metric": "last100",
                        "verdict": f"{verdict} ({schedule})",
                        "evidence": evidence,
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
                        verdict, evidence = judge_best(cells, claim.schedules[0])
                    else:
                        verdict, evidence = judge_equal(cells, claim.target)
                    rows.append({**base, "env_id": task, "metric": reading, "verdict": verdict, "evidence": evidence})
    return pd.DataFrame(rows, columns=list(VERDICT_COLUMNS))


def improvement_claims(claims: Sequence[Claim] = PAPER_CLAIMS) -> list[Claim]:
    """The claims judged by probability of improvement over constant (``kind == 'improves'``).

    :param claims: the claims considered.
    """
    return [claim for claim in claims if claim.kind == "improves"]
