"""Clip-range (and learning-rate) schedules of the paper, as SB3 schedules.

A schedule maps SB3's ``progress_remaining`` (1 at the start of training, 0 at the end; evaluated
once per PPO update, after the rollout, and possibly <= 0 on the last update) to a value.

The classes are frozen dataclasses rather than lambdas so that SB3 can pickle them into
``model.zip`` and Ray or multiprocessing can ship them to workers. They drop into SB3 as they are::

    from stable_baselines3 import PPO
    from clipdecay.schedules import ExponentialClip

    model = PPO("MlpPolicy", "CartPole-v1", clip_range=ExponentialClip(0.2))

The same classes serve the learning rate (the paper's CartPole runs use ``LinearClip(1e-3)`` as the
learning rate of all three arms).

Formulas (Farsang and Szegletes 2021, eq. 5 and 6, with ``t/T = 1 - p``):

* constant:    eps(p) = eps0
* linear:      eps(p) = max(p * eps0, 0)                          -> 0 at the end
* exponential: eps(p) = max(alpha ** (100 * (1 - p)) * eps0, 0)   -> 0.99**100 * eps0 = 0.366 * eps0
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

__all__ = [
    "Schedule",
    "ConstantClip",
    "LinearClip",
    "ExponentialClip",
    "SCHEDULE_TYPES",
    "ScheduleError",
    "schedule_from_config",
]


class ScheduleError(ValueError):
    """A schedule mapping that cannot be built (unknown type, missing or out-of-range field)."""


def _check_initial(initial: float, name: str) -> None:
    if isinstance(initial, bool) or not isinstance(initial, (int, float)) or not math.isfinite(initial):
        raise ScheduleError(f"{name}.initial: expected a finite number, got {initial!r}")
    if initial <= 0:
        raise ScheduleError(f"{name}.initial: expected a value > 0, got {initial!r}")


@dataclass(frozen=True)
class Schedule:
    """Base class: a value as a function of SB3's ``progress_remaining``.

    :param initial: the value at ``progress_remaining = 1`` (eps0 for a clip range), > 0.
    """

    initial: float
    type_name: ClassVar[str] = ""

    def __post_init__(self) -> None:
        _check_initial(self.initial, type(self).__name__)

    def __call__(self, progress_remaining: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_config(self) -> dict[str, Any]:
        """The suite-file mapping that builds this schedule again (``schedule_from_config``)."""
        return {"type": self.type_name, "initial": float(self.initial)}


@dataclass(frozen=True)
class ConstantClip(Schedule):
    """The unchanged clip range of PPO: ``eps(p) = initial``.

    :param initial: the clip range eps0 (the paper: 0.2 on classic control, 0.4 on PyBullet).
    """

    type_name: ClassVar[str] = "constant"

    def __call__(self, progress_remaining: float) -> float:
        return float(self.initial)

    def __repr__(self) -> str:
        return f"ConstantClip({self.initial:g})"


@dataclass(frozen=True)
class LinearClip(Schedule):
    """Linear decay to zero (paper eq. 5): ``eps(p) = max(p * initial, 0)``.

    :param initial: the value at the start of training.
    """

    type_name: ClassVar[str] = "linear"

    def __call__(self, progress_remaining: float) -> float:
        return max(float(progress_remaining) * float(self.initial), 0.0)

    def __repr__(self) -> str:
        return f"LinearClip({self.initial:g})"


@dataclass(frozen=True)
class ExponentialClip(Schedule):
    """Exponential decay (paper eq. 6): ``eps(p) = max(alpha ** (100 * (1 - p)) * initial, 0)``.

    :param initial: the value at the start of training.
    :param alpha: the decay base per percent of training, in (0, 1]; the paper uses 0.99, so the
        clip range ends at ``0.99 ** 100 = 0.366`` times its initial value.
    """

    alpha: float = 0.99
    type_name: ClassVar[str] = "exponential"

    def __post_init__(self) -> None:
        super().__post_init__()
        a = self.alpha
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not (0 < a <= 1):
            raise ScheduleError(f"ExponentialClip.alpha: expected a number in (0, 1], got {a!r}")

    def __call__(self, progress_remaining: float) -> float:
        return max(float(self.alpha) ** (100.0 * (1.0 - float(progress_remaining))) * float(self.initial), 0.0)

    def to_config(self) -> dict[str, Any]:
        return {**super().to_config(), "alpha": float(self.alpha)}

    def __repr__(self) -> str:
        return f"ExponentialClip({self.initial:g}, alpha={self.alpha:g})"


SCHEDULE_TYPES: dict[str, type[Schedule]] = {cls.type_name: cls for cls in (ConstantClip, LinearClip, ExponentialClip)}


def schedule_from_config(config: Mapping[str, Any] | float, where: str = "schedule") -> Schedule:
    """Build a schedule from a suite-file mapping such as ``{type: exponential, initial: 0.2, alpha: 0.99}``.

    A bare number is a constant. Unknown types, unknown keys and out-of-range values raise
    ``ScheduleError`` with a message that names ``where`` and the field.

    :param config: the mapping (``type`` plus the class's fields) or a number.
    :param where: how to name this schedule in error messages (e.g. ``"tasks.CartPole-v1.clip_range"``).
    """
    if isinstance(config, (int, float)) and not isinstance(config, bool):
        config = {"type": "constant", "initial": config}
    if not isinstance(config, Mapping):
        raise ScheduleError(f"{where}: expected a number or a mapping with a 'type', got {config!r}")
    fields = dict(config)
    kind = fields.pop("type", None)
    if kind not in SCHEDULE_TYPES:
        raise ScheduleError(f"{where}.type: expected one of {sorted(SCHEDULE_TYPES)}, got {kind!r}")
    cls = SCHEDULE_TYPES[kind]
    allowed = {"initial"} | ({"alpha"} if cls is ExponentialClip else set())
    unknown = sorted(set(fields) - allowed)
    if unknown:
        raise ScheduleError(f"{where}: unknown field(s) {unknown} for type {kind!r}; allowed: {sorted(allowed)}")
    if "initial" not in fields:
        raise ScheduleError(f"{where}.initial: missing (the value at the start of training)")
    try:
        return cls(**fields)
    except ScheduleError as err:  # "LinearClip.initial: ..." -> "<where>.initial: ..."
        raise ScheduleError(f"{where}.{str(err).removeprefix(cls.__name__ + '.')}") from None
