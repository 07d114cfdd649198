"""Clip-range (and learning-rate) schedules: the paper's three and a few it did not try, as SB3 schedules.

A schedule maps SB3's ``progress_remaining`` (1 at the start of training, 0 at the end; evaluated
once per PPO update, after the rollout, and possibly <= 0 on the last update) to a value.

The classes are frozen dataclasses rather than lambdas so that SB3 can pickle them into
``model.zip`` and Ray or multiprocessing can ship them to workers. They drop into SB3 as they are::

    from stable_baselines3 import PPO
    from clipdecay.schedules import ExponentialClip

    model = PPO("MlpPolicy", "CartPole-v1", clip_range=ExponentialClip(0.2))

The same classes serve the learning rate (the paper's CartPole runs use ``LinearClip(1e-3)`` as the
learning rate of all three arms). Every field is a number or a tuple of numbers, so the jax engine
computes any of them from arrays (``engines/jax/ppo.py``, section 2).

Formulas, with ``f = 1 - p`` the fraction of training done (Farsang and Szegletes 2021, eq. 5 and 6,
with ``t/T = 1 - p``):

* constant:    eps(p) = eps0
* linear:      eps(p) = final + (eps0 - final) * max(p, 0)       -> final (default 0) at the end;
               with final 0 this is the paper's max(p * eps0, 0)
* exponential: eps(p) = max(alpha ** (100 f) * eps0, 0)           -> 0.99**100 * eps0 = 0.366 * eps0;
               with ``final``: final + (eps0 - final) * (alpha ** (100 f') - alpha ** 100) / (1 - alpha ** 100),
               f' = min(f, 1): the shape of alpha, rescaled to end at exactly ``final``
* cosine:      eps(p) = final + (eps0 - final) * (1 + cos(pi f')) / 2 (Loshchilov and Hutter 2017, eq. 5)
* step:        eps0 until f reaches at[0], then values[0] until at[1], ...
* kl-adaptive: eps0 at the first update; after each update eps / factor when approx_kl > kl_high,
               eps * factor when approx_kl < kl_low, within [minimum, maximum] (feedback, see
               ``KLAdaptiveClip``; a constant eps0 to anything that only calls it)

A user's own class may stand in for any of these: ``type: package.module:Class`` in a suite or a
``--set`` builds ``Class(**fields)``, held in a ``UserSchedule`` that remembers the mapping; the sb3
engine runs it, the jax engine (which needs data) does not.

``schedule_from_config`` is the one parser of schedule mappings: ``RunSpec`` calls it once per field
when a spec is built and keeps the object; every engine reads that object.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

__all__ = [
    "Schedule",
    "ConstantClip",
    "LinearClip",
    "ExponentialClip",
    "CosineClip",
    "StepClip",
    "KLAdaptiveClip",
    "UserSchedule",
    "STEP_MAX",
    "SCHEDULE_TYPES",
    "ScheduleError",
    "is_builtin",
    "schedule_from_config",
    "schedule_types_help",
    "user_schedule_class",
]

STEP_MAX = 8
"""The most steps a ``StepClip`` may have: the jax engine holds them in arrays of this fixed length."""


class ScheduleError(ValueError):
    """A schedule mapping that cannot be built (unknown type, missing or out-of-range field)."""


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


def _check_number(value: Any, field: str, low: float | None = None, high: float | None = None) -> None:
    """Raise ``ScheduleError("<field>: expected ...")`` unless ``value`` is finite and in (low, ...) / [low, ...]."""
    if not _is_number(value):
        raise ScheduleError(f"{field}: expected a finite number, got {value!r}")
    if low is not None and value < low:
        raise ScheduleError(f"{field}: expected a value >= {low:g}, got {value!r}")
    if high is not None and value > high:
        raise ScheduleError(f"{field}: expected a value <= {high:g}, got {value!r}")


def _check_initial(initial: float, name: str) -> None:
    if not _is_number(initial):
        raise ScheduleError(f"{name}.initial: expected a finite number, got {initial!r}")
    if initial <= 0:
        raise ScheduleError(f"{name}.initial: expected a value > 0, got {initial!r}")


def _done(progress_remaining: float) -> float:
    """The fraction of training done, ``1 - p``, clamped to [0, 1] (the last update may see p <= 0)."""
    return min(max(1.0 - float(progress_remaining), 0.0), 1.0)


@dataclass(frozen=True)
class Schedule:
    """Base class: a value as a function of SB3's ``progress_remaining``.

    :param initial: the value at ``progress_remaining = 1`` (eps0 for a clip range), > 0.
    """

    initial: float
    type_name: ClassVar[str] = ""
    added_fields: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        _check_initial(self.initial, type(self).__name__)

    def __call__(self, progress_remaining: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_config(self) -> dict[str, Any]:
        """The suite-file mapping that builds this schedule again (``schedule_from_config``).

        The fields of ``added_fields`` are left out at their default, so a spec stored before they
        existed (a run directory's ``spec.json``) reads the same as one written after.
        """
        config: dict[str, Any] = {"type": self.type_name, "initial": float(self.initial)}
        for field in dataclasses.fields(self)[1:]:
            value = getattr(self, field.name)
            if field.name not in self.added_fields or value != field.default:
                config[field.name] = list(value) if isinstance(value, tuple) else value
        return config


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
    """Linear decay to ``final`` (paper eq. 5 when final is 0): ``eps(p) = final + (initial - final) * max(p, 0)``.

    :param initial: the value at the start of training.
    :param final: the value at the end of training, >= 0 (0: the paper's ``max(p * initial, 0)``,
        the same numbers to the bit).
    """

    final: float = 0.0
    type_name: ClassVar[str] = "linear"
    added_fields: ClassVar[tuple[str, ...]] = ("final",)

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_number(self.final, "LinearClip.final", low=0)

    def __call__(self, progress_remaining: float) -> float:
        return float(self.final) + (float(self.initial) - float(self.final)) * max(float(progress_remaining), 0.0)

    def __repr__(self) -> str:
        final = "" if self.final == 0 else f", final={self.final:g}"
        return f"LinearClip({self.initial:g}{final})"


@dataclass(frozen=True)
class ExponentialClip(Schedule):
    """Exponential decay (paper eq. 6): ``eps(p) = max(alpha ** (100 * (1 - p)) * initial, 0)``, or the same
    shape ending at ``final``.

    With ``final`` the same shape is rescaled to run from ``initial`` to exactly ``final``, so the
    shape (alpha) and the end value vary apart:
    ``final + (initial - final) * (alpha ** (100 f) - alpha ** 100) / (1 - alpha ** 100)``, ``f = min(1 - p, 1)``.

    :param initial: the value at the start of training.
    :param alpha: the decay base per percent of training, in (0, 1]; the paper uses 0.99, so the
        clip range ends at ``0.99 ** 100 = 0.366`` times its initial value. < 1 when ``final`` is given.
    :param final: the value at the end of training (>= 0), or None for the paper's ``alpha ** 100 * initial``.
    """

    alpha: float = 0.99
    final: float | None = None
    type_name: ClassVar[str] = "exponential"
    added_fields: ClassVar[tuple[str, ...]] = ("final",)

    def __post_init__(self) -> None:
        super().__post_init__()
        a = self.alpha
        if not _is_number(a) or not (0 < a <= 1):
            raise ScheduleError(f"ExponentialClip.alpha: expected a number in (0, 1], got {a!r}")
        if self.final is not None:
            _check_number(self.final, "ExponentialClip.final", low=0)
            if a == 1:
                raise ScheduleError("ExponentialClip.alpha: expected a number < 1 with a final value (1 is no decay)")

    def __call__(self, progress_remaining: float) -> float:
        alpha, initial = float(self.alpha), float(self.initial)
        if self.final is None:
            return max(alpha ** (100.0 * (1.0 - float(progress_remaining))) * initial, 0.0)
        end = alpha**100
        shape = (alpha ** (100.0 * _done(progress_remaining)) - end) / (1.0 - end)  # 1 -> 0
        return float(self.final) + (initial - float(self.final)) * shape

    def __repr__(self) -> str:
        final = "" if self.final is None else f", final={self.final:g}"
        return f"ExponentialClip({self.initial:g}, alpha={self.alpha:g}{final})"


@dataclass(frozen=True)
class CosineClip(Schedule):
    """Cosine annealing: ``final + (initial - final) * (1 + cos(pi f)) / 2``, ``f = min(1 - p, 1)`` the fraction done.

    SGDR's schedule without restarts (Loshchilov and Hutter 2017, eq. 5).

    :param initial: the value at the start of training.
    :param final: the value at the end of training, >= 0.
    """

    final: float = 0.0
    type_name: ClassVar[str] = "cosine"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_number(self.final, "CosineClip.final", low=0)

    def __call__(self, progress_remaining: float) -> float:
        shape = 0.5 * (1.0 + math.cos(math.pi * _done(progress_remaining)))
        return float(self.final) + (float(self.initial) - float(self.final)) * shape

    def __repr__(self) -> str:
        return f"CosineClip({self.initial:g}, final={self.final:g})"


@dataclass(frozen=True)
class StepClip(Schedule):
    """Piecewise constant: ``initial`` until a fraction ``at[0]`` of training is done, then ``values[0]``
    until ``at[1]``, and so on.

    At most ``STEP_MAX`` steps (the jax engine's arrays have that length).

    :param initial: the value at the start of training.
    :param at: fractions of training, increasing, each in (0, 1).
    :param values: the value from each fraction on (> 0), as many as ``at``.
    """

    at: tuple[float, ...] = (0.5,)
    values: tuple[float, ...] = (0.1,)
    type_name: ClassVar[str] = "step"

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("at", "values"):
            value = getattr(self, name)
            if not isinstance(value, (list, tuple)) or not value or not all(_is_number(x) for x in value):
                raise ScheduleError(f"StepClip.{name}: expected a non-empty list of numbers, got {value!r}")
            object.__setattr__(self, name, tuple(float(x) for x in value))  # a YAML list, kept hashable
        if len(self.at) != len(self.values):
            raise ScheduleError(
                f"StepClip.values: expected as many values as fractions in 'at' ({len(self.at)}), "
                f"got {len(self.values)}"
            )
        if len(self.at) > STEP_MAX:
            raise ScheduleError(f"StepClip.at: expected at most {STEP_MAX} steps, got {len(self.at)}")
        if not all(0 < a < 1 for a in self.at) or any(b <= a for a, b in zip(self.at, self.at[1:])):
            raise ScheduleError(f"StepClip.at: expected increasing fractions in (0, 1), got {list(self.at)}")
        if not all(v > 0 for v in self.values):
            raise ScheduleError(f"StepClip.values: expected values > 0, got {list(self.values)}")

    def __call__(self, progress_remaining: float) -> float:
        done = 1.0 - float(progress_remaining)
        value = float(self.initial)
        for fraction, step_value in zip(self.at, self.values):
            if done >= fraction:
                value = step_value
        return value

    def __repr__(self) -> str:
        return f"StepClip({self.initial:g}, at={list(self.at)}, values={list(self.values)})"


@dataclass(frozen=True)
class KLAdaptiveClip(Schedule):
    """Feedback from the measured KL: after each update, clip / factor if approx_kl > kl_high,
    clip * factor if approx_kl < kl_low, within [minimum, maximum].

    ``next`` is the rule; inside the band the clip range stays where it is.

    As a schedule it is the constant ``initial``: SB3 calls it with progress only. The sb3 engine's
    ``KLAdaptiveCallback`` replaces the model's clip schedule after each update with this class at
    the new value; the jax engine carries the value from update to update.

    :param initial: the clip range of the first update.
    :param kl_low: below this approx_kl the clip range grows (>= 0).
    :param kl_high: above this approx_kl it shrinks (>= kl_low).
    :param factor: the multiplier per update, > 1.
    :param minimum: the lower bound, > 0.
    :param maximum: the upper bound, >= minimum; ``initial`` lies in [minimum, maximum].
    """

    kl_low: float = 0.005
    kl_high: float = 0.02
    factor: float = 1.5
    minimum: float = 0.02
    maximum: float = 0.5
    type_name: ClassVar[str] = "kl-adaptive"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_number(self.kl_low, "KLAdaptiveClip.kl_low", low=0)
        _check_number(self.kl_high, "KLAdaptiveClip.kl_high", low=self.kl_low)
        _check_number(self.factor, "KLAdaptiveClip.factor")
        if self.factor <= 1:
            raise ScheduleError(f"KLAdaptiveClip.factor: expected a value > 1, got {self.factor!r}")
        _check_number(self.minimum, "KLAdaptiveClip.minimum")
        if self.minimum <= 0:
            raise ScheduleError(f"KLAdaptiveClip.minimum: expected a value > 0, got {self.minimum!r}")
        _check_number(self.maximum, "KLAdaptiveClip.maximum", low=self.minimum)
        if not self.minimum <= self.initial <= self.maximum:
            raise ScheduleError(
                "KLAdaptiveClip.initial: expected a value in [minimum, maximum] = "
                f"[{self.minimum:g}, {self.maximum:g}], got {self.initial!r}"
            )

    def __call__(self, progress_remaining: float) -> float:
        return float(self.initial)

    def next(self, clip_range: float, approx_kl: float) -> float:
        """The clip range of the next update, after one that used ``clip_range`` and measured ``approx_kl``."""
        if approx_kl > self.kl_high:
            return max(clip_range / self.factor, self.minimum)
        if approx_kl < self.kl_low:
            return min(clip_range * self.factor, self.maximum)
        return clip_range

    def __repr__(self) -> str:
        return (
            f"KLAdaptiveClip({self.initial:g}, kl_low={self.kl_low:g}, kl_high={self.kl_high:g}, "
            f"factor={self.factor:g}, minimum={self.minimum:g}, maximum={self.maximum:g})"
        )


SCHEDULE_TYPES: dict[str, type[Schedule]] = {
    cls.type_name: cls for cls in (ConstantClip, LinearClip, ExponentialClip, CosineClip, StepClip, KLAdaptiveClip)
}
"""Every built-in schedule type by its suite-file name: the one registry that ``schedule_from_config``,
the jax engine and ``clipdecay list`` read."""


@dataclass(frozen=True)
class UserSchedule:
    """A user's own schedule class (``type: package.module:Class``), built, with the mapping that built it.

    Calling it calls the user's object; ``to_config`` gives the mapping back as it was written, so a
    spec holding one stores the same ``spec.json`` as the mapping itself.

    :param type_name: ``package.module:Class``.
    :param fields: the keyword arguments the class was built with.
    :param instance: ``Class(**fields)``, callable with ``progress_remaining`` as SB3 calls a schedule.
    """

    type_name: str
    fields: Mapping[str, Any]
    instance: Callable[[float], float]

    def __call__(self, progress_remaining: float) -> float:
        return self.instance(progress_remaining)

    def to_config(self) -> dict[str, Any]:
        """The suite-file mapping that builds this schedule again: ``type`` first, then the fields as given."""
        return {"type": self.type_name, **self.fields}


def schedule_types_help() -> list[tuple[str, str, str]]:
    """``(type, parameters, what it does)`` per built-in type, from the classes themselves."""
    rows = []
    for name, cls in SCHEDULE_TYPES.items():
        parameters = ["initial"] + [
            f"{f.name}={list(f.default) if isinstance(f.default, tuple) else f.default}"
            for f in dataclasses.fields(cls)[1:]
        ]
        summary = (cls.__doc__ or "").strip().split("\n\n")[0]
        rows.append((name, ", ".join(parameters), " ".join(summary.replace("``", "").split())))
    return rows


def is_builtin(schedule: Any) -> bool:
    """True for an instance of a type of ``SCHEDULE_TYPES`` itself (not a user's class, nor a subclass, which
    may compute anything): the schedules the jax engine has as data."""
    return SCHEDULE_TYPES.get(getattr(schedule, "type_name", "")) is type(schedule)


def user_schedule_class(type_name: str, where: str = "schedule") -> Callable[..., Any]:
    """The class named by ``package.module:Class`` (a user's schedule), imported now.

    :raises ScheduleError: naming ``where.type`` when the module or the class cannot be found.
    """
    module_name, _, class_name = type_name.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise ScheduleError(f"{where}.type: cannot import module {module_name!r} of {type_name!r} ({err})") from None
    cls = getattr(module, class_name, None)
    if not callable(cls):
        raise ScheduleError(f"{where}.type: module {module_name!r} has no class {class_name!r}")
    return cls


def schedule_from_config(config: Mapping[str, Any] | float, where: str = "schedule") -> Schedule | UserSchedule:
    """Build a schedule from a suite-file mapping such as ``{type: exponential, initial: 0.2, alpha: 0.99}``.

    A bare number is a constant. ``type: package.module:Class`` builds a user's class with the other
    fields as keyword arguments; it must be callable with ``progress_remaining`` (SB3's interface).
    Unknown types, unknown keys and out-of-range values raise ``ScheduleError`` with a message that
    names ``where`` and the field.

    :param config: the mapping (``type`` plus the class's fields) or a number.
    :param where: how to name this schedule in error messages (e.g. ``"tasks.CartPole-v1.clip_range"``).
    :returns: a ``Schedule``, or a ``UserSchedule`` holding the user's object for a ``package.module:Class``
        type (a built-in type named by its path, ``clipdecay.schedules:CosineClip``, is that type itself).
    """
    if isinstance(config, (int, float)) and not isinstance(config, bool):
        config = {"type": "constant", "initial": config}
    if not isinstance(config, Mapping):
        raise ScheduleError(f"{where}: expected a number or a mapping with a 'type', got {config!r}")
    fields = dict(config)
    kind = fields.pop("type", None)
    if isinstance(kind, str) and ":" in kind:
        cls = user_schedule_class(kind, where)
        try:
            schedule = cls(**fields)
        except (TypeError, ValueError) as err:
            raise ScheduleError(f"{where}: {kind}({', '.join(fields)}) failed: {err}") from None
        if not callable(schedule):
            raise ScheduleError(f"{where}.type: {kind} is not callable with progress_remaining, as SB3 calls one")
        if is_builtin(schedule):  # a built-in type named by its path is that type, and is stored by its name
            return schedule
        return UserSchedule(kind, fields, schedule)
    if kind not in SCHEDULE_TYPES:
        raise ScheduleError(
            f"{where}.type: expected one of {sorted(SCHEDULE_TYPES)} or package.module:Class, got {kind!r}"
        )
    cls = SCHEDULE_TYPES[kind]
    allowed = {field.name for field in dataclasses.fields(cls)}
    unknown = sorted(set(fields) - allowed)
    if unknown:
        raise ScheduleError(f"{where}: unknown field(s) {unknown} for type {kind!r}; allowed: {sorted(allowed)}")
    if "initial" not in fields:
        raise ScheduleError(f"{where}.initial: missing (the value at the start of training)")
    try:
        return cls(**fields)
    except ScheduleError as err:  # "LinearClip.initial: ..." -> "<where>.initial: ..."
        raise ScheduleError(f"{where}.{str(err).removeprefix(cls.__name__ + '.')}") from None
