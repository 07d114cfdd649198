"""Engines: ``train(spec, run_dir, progress=None)`` writes the run directory (docs/design.md)."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

ENGINE_MODULES = {"sb3": "clipdecay.engines.sb3"}


def get_train(engine: str) -> Callable[..., Any]:
    """The ``train`` function of ``engine`` (imported on demand: an engine's libraries are heavy)."""
    if engine not in ENGINE_MODULES:
        raise ValueError(f"unknown engine {engine!r}; known engines: {sorted(ENGINE_MODULES)}")
    return importlib.import_module(ENGINE_MODULES[engine]).train
