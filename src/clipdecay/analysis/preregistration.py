"""The pre-registration: the fenced ``yaml`` block of ``docs/preregistration.md``, read and checked.

``read_preregistration`` reads the document's one ``yaml`` block into a ``Preregistration`` (the runs'
roots, the engine, the level, the correction, the target power, the seed ranges and the family of
``Hypothesis``); every field is checked, and a wrong one is a ``ValueError`` that names it (and the
hypothesis's id).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

from clipdecay.analysis.stats import DIRECTIONS

TESTS = ("welch", "one-sample", "fisher")
READINGS = ("mean_all", "last100")  # the prereg's "Readings": only these decide a verdict
CORRECTIONS = ("holm",)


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
    try:
        data = yaml.safe_load(blocks[0])
    except yaml.YAMLError as err:
        problem = " ".join(str(err).split())
        raise ValueError(f"{path}: the yaml block does not parse: {problem}") from None
    return preregistration_from_mapping(data)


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
