"""Engines: ``train(spec, run_dir, progress=None)`` writes the run directory (docs/design.md).

Every engine has ``check_spec(spec)``: a ``ValueError`` naming the field when it cannot run ``spec``
as it says, raised before anything is created (the CLI and the runner call it first).

An engine may also offer ``train_group(specs, run_dirs, progress=None)``: a group of specs that differ
only in ``GROUP_VARYING_FIELDS`` (seed, schedule and its clip_range), trained as one program, one run
directory per member. The runner uses it when it exists (``get_train_group``) and otherwise calls
``train`` once per spec. Such an engine may also say, with ``can_batch(spec) -> bool``, that a spec
gains nothing from a group (the jax engine's host-stepped envs, whose members would run one after
another): ``group_key`` then gives it a job of its own, so that workers run such specs side by side.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable
from typing import Any

from clipdecay.spec import ENGINES, RunSpec

GROUP_VARYING_FIELDS = ("seed", "schedule", "clip_range")
"""The only fields in which the members of one ``train_group`` call may differ."""

ENGINE_MODULES = {name: f"clipdecay.engines.{name}" for name in ENGINES}


def _engine_module(engine: str) -> Any:
    if engine not in ENGINE_MODULES:
        raise ValueError(f"unknown engine {engine!r}; known engines: {sorted(ENGINE_MODULES)}")
    return importlib.import_module(ENGINE_MODULES[engine])


def get_train(engine: str) -> Callable[..., Any]:
    """The ``train`` function of ``engine`` (imported on demand: an engine's libraries are heavy)."""
    return _engine_module(engine).train


def get_check_spec(engine: str) -> Callable[[RunSpec], None]:
    """The ``check_spec`` function of ``engine``: raises ``ValueError`` naming the field it cannot run."""
    return _engine_module(engine).check_spec


def tensorboard_name(spec: RunSpec) -> str:
    """The TensorBoard run of ``spec``: SB3 writes ``<tensorboard_log>/<this>_<n>/`` (n = 1, 2, ... per
    rerun), the same for every engine, so one TensorBoard shows the engines' runs side by side."""
    return f"{spec.suite}_{spec.engine}_{spec.env_id}_{spec.schedule}_seed{spec.seed}"


def eval_every(spec: RunSpec) -> int:
    """Vector-env steps between periodic evaluations, 0 for none: rl-zoo3's ``EvalCallback`` counts
    ``env.step`` calls (vector steps), so it evaluates every ``eval_freq // n_envs`` of them."""
    return max(spec.eval_freq // spec.n_envs, 1) if spec.eval_freq > 0 else 0


def get_train_group(engine: str) -> Callable[..., Any] | None:
    """The ``train_group`` function of ``engine``, or None when it trains one spec at a time."""
    return getattr(_engine_module(engine), "train_group", None)


def group_key(spec: RunSpec) -> str | None:
    """Specs with equal keys may be trained as one ``train_group`` program; None: ``spec`` trains alone.

    None when the engine has no ``train_group`` or its ``can_batch(spec)`` is false (an engine without
    ``can_batch`` batches every spec). Otherwise the key is every field but ``GROUP_VARYING_FIELDS``.
    """
    module = _engine_module(spec.engine)
    if getattr(module, "train_group", None) is None:
        return None
    can_batch = getattr(module, "can_batch", None)
    if can_batch is not None and not can_batch(spec):
        return None
    return json.dumps({k: v for k, v in spec.to_json().items() if k not in GROUP_VARYING_FIELDS}, sort_keys=True)
