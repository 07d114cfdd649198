"""The schedules of ``clipdecay.schedules`` as arrays, for the jax engine's compiled program.

A spec's schedule object (``RunSpec.clip_range``, ``RunSpec.learning_rate``) becomes a
``ScheduleParams`` of arrays once per run (``params``), so that the vmapped members of one compiled
program can differ in it, its kind included. ``value`` evaluates every kind and selects the
member's; ``kl_adapt`` is kl-adaptive's feedback rule.

The formulas are restated here in ``jnp`` on purpose. The members of a group differ in kind as
data, so the program computes every kind on traced float32 arrays and selects one: the Python
methods of ``clipdecay.schedules`` (``max``, ``if``, ``float()``) cannot be traced, and they must stay
float64 Python arithmetic, because SB3 calls them as they are and the sb3 engine's files are kept bit
for bit. ``tests/test_jax_schedules.py`` holds the two forms equal for every kind and keeps the
paper's three schedules at their float32 numbers to the bit.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from clipdecay.schedules import STEP_MAX, ConstantClip, ExponentialClip, Schedule, is_builtin

KINDS = ("constant", "linear", "exponential", "exponential-final", "cosine", "step", "kl-adaptive")
"""The index is the data: every type of ``clipdecay.schedules.SCHEDULE_TYPES``, and ``exponential-final``
(an ExponentialClip with a ``final`` value is another formula; the paper's keeps its own numbers)."""
KL_ADAPTIVE = KINDS.index("kl-adaptive")
_STEP_PAD = math.inf  # an unused step of StepClip: a fraction of training never reached


class ScheduleParams(NamedTuple):
    """A ``clipdecay.schedules`` schedule as arrays: one compiled program evaluates every kind and
    selects the member's (``value``)."""

    kind: jax.Array  # int32 index into KINDS
    initial: jax.Array  # float32
    alpha: jax.Array  # float32: exponential, exponential-final
    final: jax.Array  # float32: linear, exponential-final, cosine
    at: jax.Array  # (STEP_MAX,) float32: step's fractions of training, padded with inf
    values: jax.Array  # (STEP_MAX,) float32: step's values from each fraction on
    kl_low: jax.Array  # float32, the rest: kl-adaptive (``kl_adapt``)
    kl_high: jax.Array
    factor: jax.Array
    minimum: jax.Array
    maximum: jax.Array


def params(schedule: Schedule | float) -> ScheduleParams:
    """The arrays of a built-in schedule object, or of a number (a fixed learning rate: a constant).

    :param schedule: a spec's schedule (``RunSpec.clip_range`` or ``RunSpec.learning_rate``).
    :raises ValueError: for a schedule that is no built-in type (a user's class, a subclass), which has
        no form as data (the jax engine's ``check_spec`` refuses such a spec first).
    """
    if not isinstance(schedule, Schedule):
        schedule = ConstantClip(float(schedule))
    if not is_builtin(schedule):
        raise ValueError(f"{schedule!r} is no built-in schedule type, so it has no form as data")
    kind = schedule.type_name
    if isinstance(schedule, ExponentialClip) and schedule.final is not None:
        kind = "exponential-final"
    fields = {field.name: getattr(schedule, field.name) for field in dataclasses.fields(schedule)}
    pad = STEP_MAX - len(fields.get("at", ()))
    f32 = jnp.float32
    return ScheduleParams(
        kind=jnp.int32(KINDS.index(kind)),
        initial=f32(schedule.initial),
        alpha=f32(fields.get("alpha", 1.0)),
        final=f32(fields.get("final") or 0.0),
        at=jnp.array([*fields.get("at", ()), *[_STEP_PAD] * pad], jnp.float32),
        values=jnp.array([*fields.get("values", ()), *[0.0] * pad], jnp.float32),
        **{name: f32(fields.get(name, 0.0)) for name in ("kl_low", "kl_high", "factor", "minimum", "maximum")},
    )


def shapes() -> ScheduleParams:
    """The shapes and dtypes of any schedule's arrays (every kind has the same), to compile against."""
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), params(1.0))


def value(s: ScheduleParams, progress_remaining: jax.Array) -> jax.Array:
    """The schedule's value at SB3's ``progress_remaining``, every kind computed and the member's selected
    (no Python branch per member). ``done = 1 - p`` is the fraction of training done; kl-adaptive is its
    start value here, the value it carries from update to update is ``ppo.make_learn``'s."""
    p = progress_remaining
    done = jnp.clip(1.0 - p, 0.0, 1.0)
    end = s.alpha**100.0  # exponential-final's shape runs from 1 to 0 between alpha^0 and alpha^100
    span = jnp.where(end < 1.0, 1.0 - end, 1.0)  # alpha < 1 for it; other kinds have alpha 1: no 0 / 0 anywhere
    steps_passed = jnp.sum((1.0 - p) >= s.at)
    return jnp.select(
        [s.kind == k for k in range(len(KINDS))],
        [
            s.initial,  # constant
            s.final + (s.initial - s.final) * jnp.maximum(p, 0.0),  # linear (paper eq. 5 when final = 0)
            jnp.maximum(s.alpha ** (100.0 * (1.0 - p)) * s.initial, 0.0),  # exponential (paper eq. 6)
            s.final + (s.initial - s.final) * (s.alpha ** (100.0 * done) - end) / span,  # exponential-final
            s.final + (s.initial - s.final) * 0.5 * (1.0 + jnp.cos(jnp.pi * done)),  # cosine (SGDR eq. 5)
            jnp.where(steps_passed == 0, s.initial, s.values[jnp.maximum(steps_passed - 1, 0)]),  # step
            s.initial,  # kl-adaptive: the first update's value
        ],
    )


def kl_adapt(s: ScheduleParams, clip_range: jax.Array, approx_kl: jax.Array) -> jax.Array:
    """kl-adaptive's rule (``KLAdaptiveClip.next``): the next update's clip range after one that used
    ``clip_range`` and measured ``approx_kl``: / factor above the band, * factor below it, within bounds."""
    shrunk = jnp.maximum(clip_range / s.factor, s.minimum)
    grown = jnp.minimum(clip_range * s.factor, s.maximum)
    return jnp.where(approx_kl > s.kl_high, shrunk, jnp.where(approx_kl < s.kl_low, grown, clip_range))
