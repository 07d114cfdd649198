"""The confirmatory round: the pre-registered hypotheses, their tests and verdicts (``docs/preregistration.md``).

``read_preregistration`` reads the fenced ``yaml`` block of the pre-registration; the other functions
take it and per-run tables (the columns of ``results/report/runs.csv``: suite, engine, env_id,
schedule, seed and the readings ``mean_all``, ``last100``):

* ``confirmatory_table``: one row per hypothesis, its one-sided test (Welch, one-sample t or Fisher),
  the estimate with its two-sided 95% interval, the raw and Holm-adjusted p, and the verdict;
* ``claim_verdicts``: one row per claim;
* ``failure_rates``: every schedule's failure rate with its Wilson interval (description, not a test);
* ``power_table``: from the exploratory runs, the smallest effect the round detects and the seeds the
  exploratory effect would need (``clipdecay.analysis.power``);
* ``stability_table`` and ``stability_figure``: the estimate on the first n fresh seeds;
* ``write_confirmatory``: all of these as CSV, Markdown and a PNG.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd
import scipy.stats
import yaml
from matplotlib.figure import Figure

from clipdecay.analysis.power import (
    FISHER_SEEDS_CAP,
    SEEDS_CAP,
    fisher_power,
    one_sample_power,
    seeds_needed,
    smallest_detectable,
    welch_power,
)

CONFIDENCE = 0.95
TESTS = ("welch", "one-sample", "fisher")
DIRECTIONS = ("greater", "less")
READINGS = ("mean_all", "last100")  # the prereg's "Readings": only these decide a verdict
CORRECTIONS = ("holm",)
MIN_RUNS_PER_ARM = 2
# The exploratory draw the power analysis reads: seeds 0-9 of the exploratory root (the prereg's "Power").
EXPLORATORY_SEEDS = (0, 9)
STABILITY_SIZES = (5, 10, 20, 40)
MIN_STABILITY_SIZE = 3
RUN_COLUMNS = ("suite", "engine", "env_id", "schedule", "seed")
P_COLUMNS = ("p", "p_holm", "alpha_strict")  # written with 3 significant digits, other numbers with 4

HOLDS = "holds"
CONTRADICTED = "contradicted"
UNRESOLVED = "cannot be told apart"
NOT_TESTED = "not tested"


# --- The pre-registration -------------------------------------------------------------------------


@dataclass(frozen=True)
class Hypothesis:
    """One pre-registered hypothesis.

    :param id: its name (``H01``).
    :param claim: the claim it belongs to.
    :param suite: the suite of the tested schedule's runs.
    :param versus_suite: the suite of the comparison arm's runs (``suite`` when the prereg gives none).
    :param env: the task.
    :param reading: the per-run value tested (``mean_all`` or ``last100``).
    :param test: ``welch``, ``one-sample`` or ``fisher``.
    :param schedule: the tested schedule.
    :param versus: the comparison schedule (``welch``, ``fisher``), else None.
    :param value: the value a ``one-sample`` test compares the mean with, else None.
    :param threshold: a ``fisher`` test's failure threshold (a run fails when its reading is below), else None.
    :param direction: ``greater`` or ``less``: the side of the comparison the test looks for.
    :param seeds: the key of its seed range in the prereg's ``seeds``.
    :param first_seed: the first seed of that range.
    :param last_seed: the last seed of that range (included).
    """

    id: str
    claim: str
    suite: str
    versus_suite: str
    env: str
    reading: str
    test: str
    schedule: str
    versus: str | None
    value: float | None
    threshold: float | None
    direction: str
    seeds: str
    first_seed: int
    last_seed: int

    @property
    def seed_count(self) -> int:
        """The number of seeds in the hypothesis's range."""
        return self.last_seed - self.first_seed + 1

    @property
    def against_claim(self) -> bool:
        """Whether the test is stated against its claim, so that a rejection refutes the claim.

        A one-sample test compares a mean with the value its claim says the mean equals; a one-sided
        test can reject that equality but never confirm it, so a one-sample hypothesis is the claim's
        negation (the prereg's CartPole rows: "tested against the claim, a mean below 500"). Welch and
        Fisher hypotheses state their claim's direction.
        """
        return self.test == "one-sample"


@dataclass(frozen=True)
class Preregistration:
    """The pre-registration's yaml block.

    :param runs: the root of the confirmatory runs.
    :param exploratory: the root of the exploratory runs.
    :param engine: the engine of every run tested.
    :param alpha: the family-wise level.
    :param correction: the multiple-comparison correction (``holm``).
    :param power: the target power of the power analysis.
    :param seeds: seed ranges by key, each ``(first, last)`` with the last included.
    :param hypotheses: the family, in the prereg's order.
    """

    runs: str
    exploratory: str
    engine: str
    alpha: float
    correction: str
    power: float
    seeds: Mapping[str, tuple[int, int]]
    hypotheses: tuple[Hypothesis, ...]


_TOP_FIELDS = ("runs", "exploratory", "engine", "alpha", "correction", "power", "seeds", "hypotheses")
_REQUIRED = ("id", "claim", "suite", "env", "reading", "test", "schedule", "direction", "seeds")
_BY_TEST = {"welch": ("versus",), "one-sample": ("value",), "fisher": ("versus", "threshold")}
_OPTIONAL = ("versus_suite", "versus", "value", "threshold")


def read_preregistration(path: Path) -> Preregistration:
    """Read and check the one fenced ``yaml`` block of a pre-registration document.

    :param path: the Markdown document (``docs/preregistration.md``).
    :raises ValueError: naming the field (and the hypothesis's id) that is missing, unknown or wrong.
    """
    blocks = re.findall(r"^```ya?ml[ \t]*\n(.*?)^```", Path(path).read_text(), flags=re.MULTILINE | re.DOTALL)
    if len(blocks) != 1:
        raise ValueError(f"{path}: expected exactly one fenced ```yaml block, found {len(blocks)}")
    return preregistration_from_mapping(yaml.safe_load(blocks[0]))


def preregistration_from_mapping(data: Any) -> Preregistration:
    """Check a parsed yaml block and build the ``Preregistration``.

    :param data: the block as ``yaml.safe_load`` returns it.
    :raises ValueError: naming the field (and the hypothesis's id) that is missing, unknown or wrong.
    """
    if not isinstance(data, dict):
        raise ValueError(f"preregistration: expected a mapping of {', '.join(_TOP_FIELDS)}, got {type(data).__name__}")
    _check_fields("preregistration", data, required=_TOP_FIELDS, allowed=_TOP_FIELDS)
    for field in ("runs", "exploratory", "engine"):
        _text("preregistration", field, data[field])
    alpha, power = (_number("preregistration", f, data[f]) for f in ("alpha", "power"))
    for field, number in (("alpha", alpha), ("power", power)):
        if not 0 < number < 1:
            raise ValueError(f"preregistration: field '{field}' is {number}; expected a number between 0 and 1")
    if data["correction"] not in CORRECTIONS:
        raise ValueError(
            f"preregistration: field 'correction' is {data['correction']!r}; expected one of {CORRECTIONS}"
        )
    seeds = _seed_ranges(data["seeds"])
    if not isinstance(data["hypotheses"], list) or not data["hypotheses"]:
        raise ValueError("preregistration: field 'hypotheses' must be a non-empty list")
    hypotheses: list[Hypothesis] = []
    for index, entry in enumerate(data["hypotheses"]):
        hypothesis = _hypothesis(entry, index, seeds)
        if any(h.id == hypothesis.id for h in hypotheses):
            raise ValueError(f"hypothesis {hypothesis.id}: field 'id' is used twice; expected unique ids")
        hypotheses.append(hypothesis)
    return Preregistration(
        runs=data["runs"],
        exploratory=data["exploratory"],
        engine=data["engine"],
        alpha=alpha,
        correction=data["correction"],
        power=power,
        seeds=MappingProxyType(seeds),
        hypotheses=tuple(hypotheses),
    )


def _check_fields(where: str, entry: Mapping[str, Any], required: Sequence[str], allowed: Sequence[str]) -> None:
    missing = [f for f in required if f not in entry]
    if missing:
        raise ValueError(f"{where}: field '{missing[0]}' is missing")
    unknown = [f for f in entry if f not in allowed]
    if unknown:
        raise ValueError(f"{where}: field '{unknown[0]}' is unknown; expected only {', '.join(allowed)}")


def _text(where: str, field: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError(f"{where}: field '{field}' is {value!r}; expected a non-empty string")
    return value


def _number(where: str, field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{where}: field '{field}' is {value!r}; expected a finite number")
    return float(value)


def _seed_ranges(value: Any) -> dict[str, tuple[int, int]]:
    if not isinstance(value, dict) or not value:
        raise ValueError(f"preregistration: field 'seeds' is {value!r}; expected a mapping of names to [first, last]")
    ranges = {}
    for key, pair in value.items():
        ok = (
            isinstance(pair, list)
            and len(pair) == 2
            and all(isinstance(s, int) and not isinstance(s, bool) for s in pair)
        )
        if not ok or pair[0] > pair[1] or pair[0] < 0:
            raise ValueError(
                f"preregistration: field 'seeds.{key}' is {pair!r}; expected [first, last] with 0 <= first <= last"
            )
        ranges[str(key)] = (pair[0], pair[1])
    return ranges


def _hypothesis(entry: Any, index: int, seeds: Mapping[str, tuple[int, int]]) -> Hypothesis:
    if not isinstance(entry, dict):
        raise ValueError(f"hypothesis {index + 1}: expected a mapping of fields, got {entry!r}")
    where = f"hypothesis {entry.get('id', index + 1)}"
    _check_fields(where, entry, required=_REQUIRED, allowed=_REQUIRED + _OPTIONAL)
    for field in _REQUIRED:
        _text(where, field, entry[field])
    if entry["test"] not in TESTS:
        raise ValueError(f"{where}: field 'test' is {entry['test']!r}; expected one of {', '.join(TESTS)}")
    if entry["direction"] not in DIRECTIONS:
        raise ValueError(
            f"{where}: field 'direction' is {entry['direction']!r}; expected one of {', '.join(DIRECTIONS)}"
        )
    if entry["reading"] not in READINGS:
        raise ValueError(f"{where}: field 'reading' is {entry['reading']!r}; expected one of {', '.join(READINGS)}")
    if entry["seeds"] not in seeds:
        raise ValueError(f"{where}: field 'seeds' is {entry['seeds']!r}; expected a key of 'seeds': {', '.join(seeds)}")
    needed = _BY_TEST[entry["test"]]
    for field in needed:
        if field not in entry:
            raise ValueError(
                f"{where}: field '{field}' is missing; a {entry['test']} test needs {' and '.join(needed)}"
            )
    for field in ("versus", "value", "threshold"):
        if field in entry and field not in needed:
            raise ValueError(
                f"{where}: field '{field}' is not used by a {entry['test']} test; expected only {' and '.join(needed)}"
            )
    if "versus_suite" in entry and "versus" not in entry:
        raise ValueError(f"{where}: field 'versus_suite' needs a comparison arm; a {entry['test']} test has none")
    first, last = seeds[entry["seeds"]]
    return Hypothesis(
        id=entry["id"],
        claim=entry["claim"],
        suite=entry["suite"],
        versus_suite=_text(where, "versus_suite", entry.get("versus_suite", entry["suite"])),
        env=entry["env"],
        reading=entry["reading"],
        test=entry["test"],
        schedule=entry["schedule"],
        versus=_text(where, "versus", entry["versus"]) if "versus" in entry else None,
        value=_number(where, "value", entry["value"]) if "value" in entry else None,
        threshold=_number(where, "threshold", entry["threshold"]) if "threshold" in entry else None,
        direction=entry["direction"],
        seeds=entry["seeds"],
        first_seed=first,
        last_seed=last,
    )


# --- The tests ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OneSidedResult:
    """A one-sided test's outcome.

    :param estimate: the effect (a difference of means or of failure rates, or a mean minus the tested value).
    :param ci_low: the lower end of its two-sided 95% interval.
    :param ci_high: the upper end.
    :param p: the one-sided p-value.
    """

    estimate: float
    ci_low: float
    ci_high: float
    p: float


def _check_direction(direction: str) -> None:
    if direction not in DIRECTIONS:
        raise ValueError(f"direction is {direction!r}; expected one of {', '.join(DIRECTIONS)}")


def _no_spread_p(estimate: float, direction: str) -> float:
    """The prereg's rule for a sample with no spread: p = 0 strictly on the tested side, else 1."""
    on_tested_side = estimate > 0 if direction == "greater" else estimate < 0
    return 0.0 if on_tested_side else 1.0


def welch_test(
    x: Sequence[float], y: Sequence[float], direction: str, confidence: float = CONFIDENCE
) -> OneSidedResult:
    """Welch's one-sided t-test of ``mean(x) - mean(y)`` (``scipy.stats.ttest_ind``, ``equal_var=False``).

    The estimate is the difference of means with its two-sided Welch interval (Welch-Satterthwaite
    degrees of freedom). When neither arm has any spread, the prereg's one-sample rule is applied to the
    difference: p = 1 when it is 0 or on the other side, 0 when strictly on the tested side.

    :param x: the tested schedule's readings, one per seed (at least 2).
    :param y: the comparison's readings (at least 2).
    :param direction: ``greater`` (x above y) or ``less``.
    :param confidence: coverage of the interval.
    """
    _check_direction(direction)
    a, b = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    estimate = float(a.mean() - b.mean())
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return OneSidedResult(estimate, estimate, estimate, _no_spread_p(estimate, direction))
    interval = scipy.stats.ttest_ind(a, b, equal_var=False).confidence_interval(confidence)
    p = scipy.stats.ttest_ind(a, b, equal_var=False, alternative=direction).pvalue
    return OneSidedResult(estimate, float(interval.low), float(interval.high), float(p))


def one_sample_test(x: Sequence[float], value: float, direction: str, confidence: float = CONFIDENCE) -> OneSidedResult:
    """The one-sided one-sample t-test of ``mean(x)`` against ``value`` (``scipy.stats.ttest_1samp``).

    The estimate is ``mean(x) - value`` with its two-sided t interval. A sample with no spread gives
    p = 1 when its mean equals the value or lies on the other side, 0 when strictly on the tested side
    (the prereg's rule), and an interval of one point.

    :param x: the readings, one per seed (at least 2).
    :param value: the value tested against.
    :param direction: ``greater`` (mean above the value) or ``less``.
    :param confidence: coverage of the interval.
    """
    _check_direction(direction)
    sample = np.asarray(x, dtype=float)
    estimate = float(sample.mean() - value)
    if np.ptp(sample) == 0:
        return OneSidedResult(estimate, estimate, estimate, _no_spread_p(estimate, direction))
    interval = scipy.stats.ttest_1samp(sample, value).confidence_interval(confidence)
    p = scipy.stats.ttest_1samp(sample, value, alternative=direction).pvalue
    return OneSidedResult(estimate, float(interval.low - value), float(interval.high - value), float(p))


def wilson_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval of a proportion ``k / n`` (``scipy.stats.binomtest``, no continuity correction).

    :param k: successes (here: failed runs).
    :param n: trials (runs), at least 1.
    :param confidence: coverage of the interval.
    """
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"wilson_interval: k = {k}, n = {n}; expected 0 <= k <= n and n >= 1")
    interval = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(interval.low), float(interval.high))


def fisher_test(
    failed_x: int, n_x: int, failed_y: int, n_y: int, direction: str, confidence: float = CONFIDENCE
) -> OneSidedResult:
    """Fisher's one-sided exact test of failure rate x against rate y (``scipy.stats.fisher_exact``).

    The table is ``[[failed_x, n_x - failed_x], [failed_y, n_y - failed_y]]``; ``less`` looks for x
    failing less often. The estimate is ``failed_x / n_x - failed_y / n_y``, its interval Newcombe's
    hybrid score interval, built from the two rates' Wilson intervals (Newcombe 1998, method 10).

    :param failed_x: failed runs of the tested schedule.
    :param n_x: its runs.
    :param failed_y: failed runs of the comparison.
    :param n_y: its runs.
    :param direction: ``greater`` (x fails more often) or ``less``.
    :param confidence: coverage of the interval.
    """
    _check_direction(direction)
    (low_x, high_x), (low_y, high_y) = (
        wilson_interval(failed_x, n_x, confidence),
        wilson_interval(failed_y, n_y, confidence),
    )
    rate_x, rate_y = failed_x / n_x, failed_y / n_y
    estimate = rate_x - rate_y
    low = estimate - math.hypot(rate_x - low_x, high_y - rate_y)
    high = estimate + math.hypot(high_x - rate_x, rate_y - low_y)
    table = [[failed_x, n_x - failed_x], [failed_y, n_y - failed_y]]
    p = scipy.stats.fisher_exact(table, alternative=direction).pvalue
    return OneSidedResult(float(estimate), float(low), float(high), float(p))


def holm_adjust(p: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjusted p-values, capped at 1: the i-th smallest of m p-values becomes
    ``max over j <= i of (m - j + 1) p_(j)``.

    :param p: raw p-values of the whole family, each in [0, 1].
    """
    raw = np.asarray(p, dtype=float)
    if raw.ndim != 1 or np.any(~np.isfinite(raw)) or np.any((raw < 0) | (raw > 1)):
        raise ValueError(f"holm_adjust: p is {raw.tolist()}; expected a list of numbers in [0, 1]")
    order = np.argsort(raw, kind="stable")
    steps = raw[order] * (raw.size - np.arange(raw.size))
    adjusted = np.empty_like(raw)
    adjusted[order] = np.minimum(np.maximum.accumulate(steps), 1.0)
    return adjusted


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


def _panel_title(row: pd.Series) -> str:
    versus = row["versus"] if isinstance(row["versus"], str) else f"{row['value']:g}"
    return f"{row['id']} {row['env'].split('-')[0]} {row['suite']}\n{row['schedule']} vs {versus}, {row['reading']}"


def stability_figure(table: pd.DataFrame, path: Path, columns: int = 6) -> Path:
    """Draw ``stability_table`` as one small panel per hypothesis and write it as a PNG.

    Each panel shows the exploratory estimate (grey, left) and the confirmatory estimates at each n
    (blue), with their 95% intervals, and 0 as a dashed line; the arrow in the title is the tested side.

    :param table: ``stability_table``'s result.
    :param path: the PNG to write.
    :param columns: panels per row.
    """
    ids = list(dict.fromkeys(table["id"]))
    rows = math.ceil(len(ids) / columns)
    fig = Figure(figsize=(2.3 * columns, 2.0 * rows))
    width, height = fig.get_size_inches()  # margins in inches: room for the shared axis labels
    fig.subplots_adjust(
        left=0.75 / width, right=0.99, bottom=0.7 / height, top=1 - 0.5 / height, wspace=0.35, hspace=0.75
    )
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    for ax, hypothesis_id in zip(axes, ids, strict=False):
        panel = table[table["id"] == hypothesis_id].reset_index(drop=True)
        positions = np.arange(len(panel))
        for draw, color in (("exploratory", "0.55"), ("confirmatory", "tab:blue")):
            points = panel[(panel["draw"] == draw) & panel["estimate"].notna()]
            ax.errorbar(
                positions[points.index],
                points["estimate"].to_numpy(),
                yerr=[
                    (points["estimate"] - points["ci_low"]).to_numpy(),
                    (points["ci_high"] - points["estimate"]).to_numpy(),
                ],
                fmt="o",
                color=color,
                markersize=3,
                capsize=2,
                linewidth=1,
            )
        ax.axhline(0, color="black", linestyle="--", linewidth=0.7)
        if panel["estimate"].isna().all():
            ax.text(0.5, 0.5, NOT_TESTED, transform=ax.transAxes, ha="center", va="center", fontsize=7)
        ax.set_xticks(
            positions,
            ["expl." if d == "exploratory" else str(s) for d, s in zip(panel["draw"], panel["size"], strict=True)],
        )
        arrow = "↑" if panel["direction"].iloc[0] == "greater" else "↓"
        ax.set_title(f"{_panel_title(panel.iloc[0])} {arrow}", fontsize=7)
        ax.tick_params(labelsize=6)
    for ax in axes[len(ids) :]:
        ax.set_axis_off()
    fig.supxlabel("seeds per arm (first n fresh seeds; expl. = exploratory draw)", fontsize=8)
    fig.supylabel("estimate with 95% interval", fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


# --- Writing --------------------------------------------------------------------------------------


def _format_cell(column: str, value: Any) -> str:
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, float | np.floating):
        if column in P_COLUMNS:
            return f"{value:.3g}"
        return f"{value:.4g}"
    return str(value).replace("|", "\\|")


def _markdown(frame: pd.DataFrame) -> str:
    header = "| " + " | ".join(frame.columns) + " |\n|" + "---|" * len(frame.columns) + "\n"
    body = "".join(
        "| " + " | ".join(_format_cell(c, v) for c, v in zip(frame.columns, row, strict=True)) + " |\n"
        for row in frame.itertuples(index=False)
    )
    return header + body


def _versus_text(table: pd.DataFrame) -> pd.Series:
    """The comparison schedule, or the value a one-sample test compares with."""
    return table["versus"].where(table["versus"].notna(), table["value"].map(lambda v: f"{v:g}" if pd.notna(v) else ""))


def _rounded(frame: pd.DataFrame) -> pd.DataFrame:
    """Floats to 4 significant digits, p-values and levels to 3, for the CSVs."""
    out = frame.copy()
    for column in out.columns:
        if pd.api.types.is_float_dtype(out[column]):
            digits = 3 if column in P_COLUMNS else 4
            out[column] = out[column].map(lambda v, d=digits: float(f"{v:.{d}g}") if pd.notna(v) else v)
    return out


def write_confirmatory(
    prereg: Preregistration, runs: pd.DataFrame, exploratory_runs: pd.DataFrame, out_dir: Path
) -> list[Path]:
    """Write the confirmatory tables and the stability figure.

    Files: ``confirmatory.csv``, ``claims.csv``, ``power.csv``, ``stability.csv``, ``failure_rates.csv``,
    ``confirmatory.md`` (all of them as Markdown, with the reading rules) and ``stability.png``.

    :param prereg: the pre-registration.
    :param runs: the confirmatory runs, one row per run.
    :param exploratory_runs: the exploratory runs, one row per run.
    :param out_dir: the directory to write into (created).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = confirmatory_table(prereg, runs)
    tables = {
        "confirmatory": table,
        "claims": claim_verdicts(table),
        "power": power_table(prereg, exploratory_runs),
        "stability": stability_table(prereg, runs, exploratory_runs),
        "failure_rates": failure_rates(prereg, runs),
    }
    paths = []
    for name, frame in tables.items():
        paths.append(out / f"{name}.csv")
        _rounded(frame).to_csv(paths[-1], index=False)
    figure = stability_figure(tables["stability"], out / "stability.png")
    shown = [
        "id",
        "claim",
        "env",
        "suite",
        "reading",
        "test",
        "schedule",
        "versus",
        "direction",
        "n_schedule",
        "n_versus",
        "estimate",
        "ci_low",
        "ci_high",
        "p",
        "p_holm",
        "verdict",
        "reason",
    ]
    text = "\n".join(
        [
            "# Confirmatory round",
            "",
            f"{len(table)} pre-registered hypotheses, one-sided tests, Holm's correction over the whole family at "
            f"alpha = {prereg.alpha:g}. A hypothesis holds when its Holm-adjusted p is at most alpha; it is "
            "contradicted when its 95% interval lies entirely on the other side of 0 (descriptive, unadjusted); "
            "otherwise it cannot be told apart at this power. A hypothesis not tested counts in the family with p = 1. "
            "Estimates are schedule minus versus (failure rates for Fisher; the mean minus the value for one-sample).",
            "",
            "## Hypotheses",
            "",
            _markdown(table.assign(versus=_versus_text(table))[shown]),
            "## Claims",
            "",
            "A claim holds when every one of its hypotheses holds. A one-sample hypothesis states its claim's "
            "negation (the mean differs from the value the claim names), so when it holds it contradicts its claim, "
            "and a claim with one can be contradicted but never confirmed.",
            "",
            _markdown(tables["claims"]),
            "## Power (from the exploratory draw)",
            "",
            f"Smallest effect toward the tested side detected with power {prereg.power:g} at the planned seeds per "
            f"arm, at alpha / {len(table)} (strict) and at alpha, and the seeds per arm the exploratory effect "
            "would need (noncentral t; Fisher rows: exact, by enumeration).",
            "",
            _markdown(tables["power"]),
            "## Failure rates (description, not tests)",
            "",
            _markdown(tables["failure_rates"]),
            "## Verdict stability",
            "",
            f"![estimates on the first n fresh seeds]({figure.name})",
            "",
        ]
    )
    markdown = out / "confirmatory.md"
    markdown.write_text(text)
    return [*paths, markdown, figure]
