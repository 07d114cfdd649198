"""The confirmatory round's tables: the pre-registered hypotheses tested on their runs (``docs/preregistration.md``).

Each function takes the ``Preregistration`` (``preregistration.read_preregistration``) and per-run
tables (the columns of ``results/report/runs.csv``: suite, engine, env_id, schedule, seed and the
readings ``mean_all``, ``last100``); the tests themselves are ``stats``' one-sided tests and Holm's
correction, the power ``power``'s:

* ``confirmatory_table``: one row per hypothesis, its one-sided test (Welch, one-sample t or Fisher),
  the estimate with its two-sided 95% interval, the raw and Holm-adjusted p, and the verdict;
* ``claim_verdicts``: one row per claim;
* ``failure_rates``: every schedule's failure rate with its Wilson interval (description, not a test);
* ``power_table``: from the exploratory runs, the smallest effect the round detects and the seeds the
  exploratory effect would need;
* ``stability_table``: the estimate on the first n fresh seeds (``figures.stability_figure`` draws it);
* ``other_readings_table``: the prereg's other readings of each two-arm hypothesis, as differences
  of means with their Welch intervals: exploratory, never a verdict;
* ``confirmatory_tables``: all six.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from clipdecay.analysis.power import (
    FISHER_SEEDS_CAP,
    SEEDS_CAP,
    fisher_power,
    one_sample_power,
    seeds_needed,
    smallest_detectable,
    welch_power,
)
from clipdecay.analysis.preregistration import Hypothesis, Preregistration
from clipdecay.analysis.stats import (
    OneSidedResult,
    fisher_test,
    holm_adjust,
    one_sample_test,
    welch_test,
    wilson_interval,
)

MIN_RUNS_PER_ARM = 2
# The exploratory draw the power analysis reads: seeds 0-9 of the exploratory root (the prereg's "Power").
EXPLORATORY_SEEDS = (0, 9)
STABILITY_SIZES = (5, 10, 20, 40)
# The prereg's "Readings": reported beside the confirmatory table as exploratory, never deciding a verdict.
OTHER_READINGS = ("curve_mean", "eval_mean", "eval_last")
MIN_STABILITY_SIZE = 3
RUN_COLUMNS = ("suite", "engine", "env_id", "schedule", "seed")
P_COLUMNS = ("p", "p_holm", "alpha_strict")  # p-values and levels: written with 3 significant digits, others 4

HOLDS = "holds"
CONTRADICTED = "contradicted"
UNRESOLVED = "cannot be told apart"
NOT_TESTED = "not tested"


# --- Selecting the runs ---------------------------------------------------------------------------


def _require_columns(runs: pd.DataFrame, columns: Sequence[str]) -> None:
    missing = [c for c in columns if c not in runs.columns]
    if missing:
        raise ValueError(f"runs: column '{missing[0]}' is missing; expected the columns of results/report/runs.csv")


_Cells = dict[tuple[str, str, str, str], pd.DataFrame]


def _cells(runs: pd.DataFrame, prereg: Preregistration) -> _Cells:
    """The runs by (suite, engine, task, schedule), each indexed by seed in seed order."""
    _require_columns(runs, (*RUN_COLUMNS, *sorted({h.reading for h in prereg.hypotheses})))
    grouped = runs.groupby(["suite", "engine", "env_id", "schedule"], sort=False)
    return {key: frame.set_index("seed").sort_index() for key, frame in grouped}


def _arm(
    cells: _Cells, hypothesis: Hypothesis, suite: str, schedule: str, engine: str, seeds: tuple[int, int]
) -> pd.Series:
    """One arm's readings indexed by seed, runs without the reading left out."""
    frame = cells.get((suite, engine, hypothesis.env, schedule))
    if frame is None:
        return pd.Series(dtype=float)
    chosen = frame.loc[seeds[0] : seeds[1], hypothesis.reading]
    repeated = chosen.index[chosen.index.duplicated()].unique()
    if repeated.size:
        raise ValueError(
            f"hypothesis {hypothesis.id}: runs hold seed(s) {sorted(repeated.tolist())} of {suite}/{engine}/"
            f"{hypothesis.env}/{schedule} more than once; expected one run per seed"
        )
    return chosen.dropna()


def _arm_name(suite: str, engine: str, hypothesis: Hypothesis, schedule: str) -> str:
    return f"{suite}/{engine}/{hypothesis.env}/{schedule}"


@dataclass(frozen=True)
class _Arms:
    schedule: pd.Series
    versus: pd.Series | None
    missing: str  # why the hypothesis cannot be tested on these runs, "" when it can


def _arms(cells: _Cells, hypothesis: Hypothesis, engine: str, seeds: tuple[int, int]) -> _Arms:
    arms = {"schedule": _arm(cells, hypothesis, hypothesis.suite, hypothesis.schedule, engine, seeds)}
    names = {"schedule": _arm_name(hypothesis.suite, engine, hypothesis, hypothesis.schedule)}
    if hypothesis.versus is not None:
        arms["versus"] = _arm(cells, hypothesis, hypothesis.versus_suite, hypothesis.versus, engine, seeds)
        names["versus"] = _arm_name(hypothesis.versus_suite, engine, hypothesis, hypothesis.versus)
    short = [
        f"{len(arm)} run(s) of {names[key]} with {hypothesis.reading} at seeds {seeds[0]}-{seeds[1]}"
        for key, arm in arms.items()
        if len(arm) < MIN_RUNS_PER_ARM
    ]
    missing = "; ".join(short) + f" (at least {MIN_RUNS_PER_ARM} per arm needed)" if short else ""
    return _Arms(arms["schedule"], arms.get("versus"), missing)


def _failed(readings: pd.Series, threshold: float) -> int:
    return int((readings < threshold).sum())


def _test(hypothesis: Hypothesis, arms: _Arms) -> OneSidedResult:
    x, y = arms.schedule.to_numpy(), None if arms.versus is None else arms.versus.to_numpy()
    if hypothesis.test == "welch":
        return welch_test(x, y, hypothesis.direction)
    if hypothesis.test == "one-sample":
        return one_sample_test(x, hypothesis.value, hypothesis.direction)
    threshold = hypothesis.threshold
    return fisher_test(
        _failed(arms.schedule, threshold), len(x), _failed(arms.versus, threshold), len(y), hypothesis.direction
    )


def _arm_mean(hypothesis: Hypothesis, arm: pd.Series | None) -> float:
    """An arm's mean reading, or for a Fisher test its failure rate."""
    if arm is None or arm.empty:
        return float("nan")
    if hypothesis.test == "fisher":
        return _failed(arm, hypothesis.threshold) / len(arm)
    return float(arm.mean())


def _tested_row(hypothesis: Hypothesis, cells: _Cells, engine: str, seeds: tuple[int, int]) -> dict[str, Any]:
    """The test's numbers on the runs of ``seeds``; nan where the hypothesis cannot be tested, with the reason."""
    arms = _arms(cells, hypothesis, engine, seeds)
    result = OneSidedResult(*(4 * [float("nan")])) if arms.missing else _test(hypothesis, arms)
    return {
        "n_schedule": len(arms.schedule),
        "n_versus": pd.NA if arms.versus is None else len(arms.versus),
        "schedule_mean": _arm_mean(hypothesis, arms.schedule),
        "versus_mean": hypothesis.value if hypothesis.test == "one-sample" else _arm_mean(hypothesis, arms.versus),
        "estimate": result.estimate,
        "ci_low": result.ci_low,
        "ci_high": result.ci_high,
        "p": result.p,
        "reason": arms.missing,
    }


def _describe(hypothesis: Hypothesis) -> dict[str, Any]:
    return {
        "id": hypothesis.id,
        "claim": hypothesis.claim,
        "suite": hypothesis.suite,
        "versus_suite": hypothesis.versus_suite,
        "env": hypothesis.env,
        "reading": hypothesis.reading,
        "test": hypothesis.test,
        "schedule": hypothesis.schedule,
        "versus": hypothesis.versus,
        "value": hypothesis.value,
        "threshold": hypothesis.threshold,
        "direction": hypothesis.direction,
        "against_claim": hypothesis.against_claim,
    }


# --- The confirmatory table and the verdicts ------------------------------------------------------


def _verdict(row: pd.Series, alpha: float) -> str:
    if row["reason"]:
        return NOT_TESTED
    if row["p_holm"] <= alpha:
        return HOLDS
    other_side = row["ci_high"] < 0 if row["direction"] == "greater" else row["ci_low"] > 0
    return CONTRADICTED if other_side else UNRESOLVED


def confirmatory_table(prereg: Preregistration, runs: pd.DataFrame) -> pd.DataFrame:
    """One row per hypothesis: its test on the runs of its seed range, Holm's adjusted p and the verdict.

    Each arm is the runs of the hypothesis's suite (``versus_suite`` for the comparison arm), task,
    schedule, the prereg's engine and the seed range. Welch's test is unpaired, so a seed in one arm
    but not the other is used; ``n_schedule`` and ``n_versus`` count each arm. ``estimate`` is
    ``schedule - versus`` (means, or failure rates for Fisher), or ``mean - value`` for a one-sample test.

    Verdicts: ``holds`` when ``p_holm <= alpha``; ``contradicted`` (descriptive, unadjusted) when the
    95% interval lies entirely on the other side of 0; ``cannot be told apart`` otherwise. A hypothesis
    with fewer than 2 runs in an arm is ``not tested`` with the reason in ``reason``; it stays in Holm's
    family with p = 1, since the prereg counts every row of the family.

    :param prereg: the pre-registration.
    :param runs: the confirmatory runs, one row per run (the columns of ``results/report/runs.csv``).
    """
    cells = _cells(runs, prereg)
    rows = []
    for hypothesis in prereg.hypotheses:
        seeds = (hypothesis.first_seed, hypothesis.last_seed)
        rows.append({**_describe(hypothesis), **_tested_row(hypothesis, cells, prereg.engine, seeds)})
    table = pd.DataFrame(rows)
    table["n_versus"] = table["n_versus"].astype("Int64")
    table["p"] = table["p"].where(table["reason"] == "", 1.0)
    table["p_holm"] = holm_adjust(table["p"].to_numpy())
    table["holds"] = table["p_holm"] <= prereg.alpha
    table["verdict"] = table.apply(_verdict, axis=1, alpha=prereg.alpha)
    order = [c for c in table.columns if c != "reason"] + ["reason"]
    return table[order]


def _ids(rows: pd.DataFrame) -> str:
    return ", ".join(rows["id"])


def _claim_verdict(rows: pd.DataFrame) -> tuple[str, str]:
    supporting, against = rows[~rows["against_claim"]], rows[rows["against_claim"]]
    refuting = pd.concat([supporting[supporting["verdict"] == CONTRADICTED], against[against["verdict"] == HOLDS]])
    if not refuting.empty:
        return CONTRADICTED, f"against the claim: {_ids(refuting)}"
    untested = rows[rows["verdict"] == NOT_TESTED]
    if not untested.empty:
        return NOT_TESTED, f"not tested: {_ids(untested)}"
    if against.empty and (supporting["verdict"] == HOLDS).all():
        return HOLDS, f"all hold: {_ids(rows)}"
    unresolved = pd.concat([supporting[supporting["verdict"] != HOLDS], against])
    return UNRESOLVED, f"not held: {_ids(unresolved)}"


def claim_verdicts(table: pd.DataFrame) -> pd.DataFrame:
    """One row per claim (in the family's order), from ``confirmatory_table``'s rows.

    A hypothesis either states its claim's direction (``against_claim`` false: its holding supports
    the claim) or the claim's negation (``against_claim`` true: its holding refutes the claim). A claim

    * is ``contradicted`` when a hypothesis against it holds, or one for it is contradicted;
    * else ``not tested`` when one of its hypotheses was not tested;
    * else ``holds`` when every hypothesis is for it and holds (a claim with a hypothesis against it
      can be refuted, never confirmed);
    * else ``cannot be told apart`` (at this power: see the power table).

    :param table: ``confirmatory_table``'s result.
    """
    rows = []
    for claim, group in table.groupby("claim", sort=False):
        verdict, reason = _claim_verdict(group)
        rows.append(
            {
                "claim": claim,
                "hypotheses": _ids(group),
                "hold": int(group["holds"].sum()),
                "of": len(group),
                "verdict": verdict,
                "reason": reason,
            }
        )
    return pd.DataFrame(rows)


FAILURE_COLUMNS = (
    "env",
    "reading",
    "threshold",
    "seeds",
    "suite",
    "schedule",
    "n",
    "failed",
    "rate",
    "ci_low",
    "ci_high",
)


def failure_rates(prereg: Preregistration, runs: pd.DataFrame) -> pd.DataFrame:
    """Every schedule's failure rate with its 95% Wilson interval, for each Fisher hypothesis's failure
    reading (task, reading, threshold, seed range), in every suite the family tests on that task: a
    description, not a test.

    :param prereg: the pre-registration.
    :param runs: one row per run (the columns of ``results/report/runs.csv``).
    """
    cells = _cells(runs, prereg)
    readings = {
        (h.env, h.reading, h.threshold, h.first_seed, h.last_seed): h for h in prereg.hypotheses if h.test == "fisher"
    }
    rows = []
    for (env, reading, threshold, first, last), hypothesis in readings.items():
        suites = dict.fromkeys(s for h in prereg.hypotheses if h.env == env for s in (h.suite, h.versus_suite))
        for suite, schedule in (
            (key[0], key[3]) for key in cells if key[1:3] == (prereg.engine, env) and key[0] in suites
        ):
            arm = _arm(cells, hypothesis, suite, schedule, prereg.engine, (first, last))
            if arm.empty:
                continue
            failed, n = _failed(arm, threshold), len(arm)
            row = (
                env,
                reading,
                threshold,
                f"{first}-{last}",
                suite,
                schedule,
                n,
                failed,
                failed / n,
                *wilson_interval(failed, n),
            )
            rows.append(dict(zip(FAILURE_COLUMNS, row, strict=True)))
    return pd.DataFrame(rows, columns=list(FAILURE_COLUMNS)).sort_values(
        ["env", "suite", "schedule"], ignore_index=True
    )


# --- Power ----------------------------------------------------------------------------------------


def _toward_test(hypothesis: Hypothesis, estimate: float) -> float:
    """An effect signed so that positive lies on the tested side."""
    return estimate if hypothesis.direction == "greater" else -estimate


def _power_functions(hypothesis: Hypothesis, arms: _Arms, estimate: float, alpha: float):
    """Power as a function of the effect (at the planned n) and of n (at the exploratory ``estimate``),
    and the largest effect considered."""
    planned = hypothesis.seed_count
    if hypothesis.test == "fisher":
        rate_x = _arm_mean(hypothesis, arms.schedule)
        rate_y = _arm_mean(hypothesis, arms.versus)
        less = hypothesis.direction == "less"

        def power(rate_schedule: float, n: int) -> float:  # the tested arm first for "less", second for "greater"
            pair = (rate_schedule, rate_y) if less else (rate_y, rate_schedule)
            return fisher_power(*pair, n, n, alpha)

        # the effect moves the schedule's rate away from the comparison's, toward the tested side
        return (
            lambda effect: power(rate_y - effect if less else rate_y + effect, planned),
            lambda n: power(rate_x, n),
            rate_y if less else 1.0 - rate_y,
        )
    sd_x = float(arms.schedule.std(ddof=1))
    effect = _toward_test(hypothesis, estimate)
    if hypothesis.test == "one-sample":
        return (
            lambda d: float(one_sample_power(d, sd_x, planned, alpha)),
            lambda n: float(one_sample_power(effect, sd_x, n, alpha)),
            1000 * sd_x / math.sqrt(planned),
        )
    sd_y = float(arms.versus.std(ddof=1))
    return (
        lambda d: float(welch_power(d, sd_x, sd_y, planned, planned, alpha)),
        lambda n: float(welch_power(effect, sd_x, sd_y, n, n, alpha)),
        1000 * math.hypot(sd_x, sd_y) / math.sqrt(planned),
    )


def _seeds_text(n: int | None, cap: int) -> str:
    return f"> {cap}" if n is None else str(n)


def power_table(prereg: Preregistration, exploratory_runs: pd.DataFrame, cap: int = SEEDS_CAP) -> pd.DataFrame:
    """For each hypothesis, what the round could detect, from the exploratory draw (the prereg's "Power").

    ``detectable_strict`` and ``detectable_alpha`` are the smallest effects (toward the tested side,
    in the reading's units, or in failure rate for Fisher) that the planned seeds per arm (the seed
    range's length) detect with the target power, at ``alpha / len(family)`` (Holm's first step) and at
    ``alpha`` (its last); nan when no effect in range reaches the power (a Fisher rate cannot pass 0 or 1).
    ``seeds_strict`` and ``seeds_alpha`` are the seeds per arm the exploratory effect would need at the
    same levels, ``> cap`` when more (always so when the exploratory effect is not on the tested side).
    Welch and one-sample rows use the noncentral t from the exploratory standard deviations; Fisher rows
    the exact power (``clipdecay.analysis.power.fisher_power``) from the exploratory failure rates
    (``schedule_mean`` and ``versus_mean``, the arms' means for the other tests), their seeds searched
    up to ``FISHER_SEEDS_CAP`` at most.

    :param prereg: the pre-registration.
    :param exploratory_runs: the exploratory runs, one row per run (seeds 0-9 are used).
    :param cap: the largest n per arm searched.
    """
    strict = prereg.alpha / len(prereg.hypotheses)
    cells = _cells(exploratory_runs, prereg)
    rows = []
    for hypothesis in prereg.hypotheses:
        arms = _arms(cells, hypothesis, prereg.engine, EXPLORATORY_SEEDS)
        row: dict[str, Any] = {
            "id": hypothesis.id,
            "test": hypothesis.test,
            "n_planned": hypothesis.seed_count,
            "n_exploratory_schedule": len(arms.schedule),
            "n_exploratory_versus": pd.NA if arms.versus is None else len(arms.versus),
            "sd_schedule": float(arms.schedule.std(ddof=1)) if hypothesis.test != "fisher" else float("nan"),
            "sd_versus": float(arms.versus.std(ddof=1)) if hypothesis.test == "welch" else float("nan"),
            "schedule_mean": _arm_mean(hypothesis, arms.schedule),
            "versus_mean": hypothesis.value if hypothesis.test == "one-sample" else _arm_mean(hypothesis, arms.versus),
            "exploratory_estimate": float("nan"),
            "alpha_strict": strict,
            "detectable_strict": float("nan"),
            "detectable_alpha": float("nan"),
            "seeds_strict": "",
            "seeds_alpha": "",
            "note": arms.missing,
        }
        if not arms.missing:
            row["exploratory_estimate"] = _test(hypothesis, arms).estimate
            for level, alpha in (("strict", strict), ("alpha", prereg.alpha)):
                power_at_effect, power_at_n, largest = _power_functions(
                    hypothesis, arms, row["exploratory_estimate"], alpha
                )
                if largest == 0 and hypothesis.test != "fisher":  # no spread: any effect on the tested side is seen
                    row[f"detectable_{level}"] = 0.0
                    row["note"] = "no spread in the exploratory draw"
                else:
                    row[f"detectable_{level}"] = smallest_detectable(power_at_effect, prereg.power, largest)
                    if math.isnan(row[f"detectable_{level}"]):
                        row["note"] = "no effect in range (a rate stays within 0 and 1) reaches the power"
                search = min(cap, FISHER_SEEDS_CAP) if hypothesis.test == "fisher" else cap
                row[f"seeds_{level}"] = _seeds_text(seeds_needed(power_at_n, prereg.power, search), search)
        rows.append(row)
    table = pd.DataFrame(rows)
    table["n_exploratory_versus"] = table["n_exploratory_versus"].astype("Int64")
    return table


# --- Verdict stability ----------------------------------------------------------------------------


def stability_sizes(seed_count: int, sizes: Sequence[int] = STABILITY_SIZES) -> tuple[int, ...]:
    """The first-n sizes drawn for a seed range: the given sizes below its length, then its length;
    a range too short for three of them gets three sizes evenly spaced from 3 seeds to its length
    (40 seeds: 5, 10, 20, 40; 7 seeds: 3, 5, 7).

    :param seed_count: the seed range's length.
    :param sizes: the sizes for a range that holds them.
    """
    chosen = sorted({s for s in sizes if s < seed_count} | {seed_count})
    if len(chosen) < 3 and seed_count >= MIN_STABILITY_SIZE + 2:
        chosen = sorted({int(round(s)) for s in np.linspace(MIN_STABILITY_SIZE, seed_count, 3)})
    return tuple(chosen)


def stability_table(
    prereg: Preregistration,
    runs: pd.DataFrame,
    exploratory_runs: pd.DataFrame,
    sizes: Sequence[int] = STABILITY_SIZES,
) -> pd.DataFrame:
    """Each hypothesis's estimate and 95% interval on the first n seeds of its range, and on the exploratory draw.

    Rows with ``draw`` = ``confirmatory`` use seeds ``first_seed`` to ``first_seed + n - 1``, for n in
    ``stability_sizes`` of the range; the ``exploratory`` row uses seeds 0-9 of ``exploratory_runs``.
    Estimates are nan where an arm has fewer than 2 runs.

    :param prereg: the pre-registration.
    :param runs: the confirmatory runs.
    :param exploratory_runs: the exploratory runs.
    :param sizes: the sizes for a 40-seed range (see ``stability_sizes``).
    """
    confirmatory_cells, exploratory_cells = _cells(runs, prereg), _cells(exploratory_runs, prereg)
    rows = []
    for hypothesis in prereg.hypotheses:
        draws = [("exploratory", EXPLORATORY_SEEDS[1] - EXPLORATORY_SEEDS[0] + 1, exploratory_cells, EXPLORATORY_SEEDS)]
        draws += [
            ("confirmatory", n, confirmatory_cells, (hypothesis.first_seed, hypothesis.first_seed + n - 1))
            for n in stability_sizes(hypothesis.seed_count, sizes)
        ]
        for draw, size, cells, seeds in draws:
            numbers = _tested_row(hypothesis, cells, prereg.engine, seeds)
            rows.append(
                {
                    **_describe(hypothesis),
                    "draw": draw,
                    "size": size,
                    "seeds": f"{seeds[0]}-{seeds[1]}",
                    **{k: numbers[k] for k in ("n_schedule", "n_versus", "estimate", "ci_low", "ci_high")},
                }
            )
    table = pd.DataFrame(rows)
    table["n_versus"] = table["n_versus"].astype("Int64")
    return table


def other_readings_table(prereg: Preregistration, runs: pd.DataFrame) -> pd.DataFrame:
    """For each hypothesis with two arms and each of ``OTHER_READINGS`` that ``runs`` has: the difference
    of the arms' mean readings on the hypothesis's seed range, with its two-sided 95% Welch interval.
    Exploratory, as the prereg's "Readings" says: no p-value and no verdict. The estimate is nan where
    an arm has fewer than 2 runs with the reading, and ``reason`` says which.

    :param prereg: the pre-registration.
    :param runs: the confirmatory runs, one row per run.
    """
    cells = _cells(runs, prereg)
    rows = []
    for hypothesis in prereg.hypotheses:
        if hypothesis.versus is None:
            continue
        for reading in (r for r in OTHER_READINGS if r in runs.columns):
            other = dataclasses.replace(hypothesis, reading=reading, test="welch")
            numbers = _tested_row(other, cells, prereg.engine, (other.first_seed, other.last_seed))
            rows.append(
                {
                    **{k: v for k, v in _describe(hypothesis).items() if k not in ("value", "threshold")},
                    "tested_reading": hypothesis.reading,
                    "reading": reading,
                    **{k: numbers[k] for k in ("n_schedule", "n_versus", "schedule_mean", "versus_mean")},
                    **{k: numbers[k] for k in ("estimate", "ci_low", "ci_high", "reason")},
                }
            )
    return pd.DataFrame(rows)


def confirmatory_tables(
    prereg: Preregistration, runs: pd.DataFrame, exploratory_runs: pd.DataFrame
) -> dict[str, pd.DataFrame]:
    """Every confirmatory table, by the name of its CSV file: ``confirmatory``, ``claims``, ``power``,
    ``stability``, ``failure_rates``, ``other_readings``.

    :param prereg: the pre-registration.
    :param runs: the confirmatory runs, one row per run.
    :param exploratory_runs: the exploratory runs, one row per run.
    """
    table = confirmatory_table(prereg, runs)
    return {
        "confirmatory": table,
        "claims": claim_verdicts(table),
        "power": power_table(prereg, exploratory_runs),
        "stability": stability_table(prereg, runs, exploratory_runs),
        "failure_rates": failure_rates(prereg, runs),
        "other_readings": other_readings_table(prereg, runs),
    }
