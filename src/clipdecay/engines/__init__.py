"""Engines: ``train(spec, run_dir, progress=None)`` writes the run directory (docs/design.md).

Every engine is an ``Engine``: ``check_spec(spec)`` raises a ``ValueError`` naming the field when it
cannot run ``spec`` as it says, before anything is created (the CLI and the runner call it first), and
``train`` trains. ``ENGINE_TABLE`` names each engine's module, imported on first use: an engine's
libraries are heavy (torch, jax), and an engine whose extra is missing raises ``MissingExtra`` then.

An engine may also be a ``GroupEngine``, with ``train_group(specs, run_dirs, progress=None)``: a group of
specs that differ only in ``GROUP_VARYING_FIELDS`` (seed, schedule and its clip_range), trained as one
program, one run directory per member. The runner uses it when the engine has it (``get_train_group``)
and otherwise calls ``train`` once per spec.
The protocols, and the rules every engine follows alike, are in ``engines/base.py``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from clipdecay.engines.base import GROUP_VARYING_FIELDS, Engine, GroupEngine
from clipdecay.extras import needs
from clipdecay.spec import ENGINES, RunSpec


def _sb3() -> Engine:
    from clipdecay.engines import sb3

    return sb3


def _jax() -> GroupEngine:
    with needs("jax", "the jax engine"):
        from clipdecay.engines import jax as jax_engine
    return jax_engine


ENGINE_TABLE: dict[str, Callable[[], Engine]] = {"sb3": _sb3, "jax": _jax}
"""Each engine of ``spec.ENGINES`` and the function that imports its module (the sb3 engine is in
the core install; the jax engine needs the jax extra)."""


def engine(name: str) -> Engine:
    """The engine called ``name``, imported now.

    :raises ValueError: for a name that is no engine.
    :raises MissingExtra: when the engine's extra is not installed.
    """
    if name not in ENGINE_TABLE:
        raise ValueError(f"engine: expected one of {list(ENGINES)}, got {name!r}")
    return ENGINE_TABLE[name]()


def get_train(name: str) -> Callable[..., Any]:
    """The ``train`` function of engine ``name``."""
    return engine(name).train


def get_check_spec(name: str) -> Callable[[RunSpec], None]:
    """The ``check_spec`` function of engine ``name``: raises ``ValueError`` naming the field it cannot run."""
    return engine(name).check_spec


def get_train_group(name: str) -> Callable[..., Any] | None:
    """The ``train_group`` function of engine ``name``, or None when it trains one spec at a time."""
    loaded = engine(name)
    return loaded.train_group if isinstance(loaded, GroupEngine) else None


def group_key(spec: RunSpec) -> str | None:
    """Specs with equal keys may be trained as one ``train_group`` program; None: ``spec`` trains alone.

    None when the engine is no ``GroupEngine``. Otherwise the key is every field but
    ``GROUP_VARYING_FIELDS``.
    """
    loaded = engine(spec.engine)
    if not isinstance(loaded, GroupEngine):
        return None
    return json.dumps({k: v for k, v in spec.to_json().items() if k not in GROUP_VARYING_FIELDS}, sort_keys=True)
