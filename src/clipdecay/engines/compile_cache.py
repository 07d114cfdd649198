"""JAX's persistent compilation cache for the jax engine: compile a program once, not once per process.

On by default, in the user's cache directory: ``$XDG_CACHE_HOME/clipdecay/jax``, else
``~/.cache/clipdecay/jax``, created mode 0700 (JAX runs what it finds there, so the directory must be
the user's alone; JAX's docs call the cache trusted). The environment variable ``CLIPDECAY_JAX_CACHE``
changes that: ``0`` turns the cache off, a path uses that directory instead. ``clipdecay train`` and
``clipdecay run`` take ``--no-compile-cache``, which sets the variable to ``0`` for the process and the
worker processes it starts (not for Ray's workers, which the cluster starts: set the variable there).

A cached program is the same executable as a fresh compile, so a run's files are the same with and
without the cache (``tests/test_compile_cache.py``). The settings are read at a process's first jax
training (``configure``); JAX fixes its cache then.

This module imports no JAX at its top, so the CLI reads it without the jax extra.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from pathlib import Path

ENV_VAR = "CLIPDECAY_JAX_CACHE"
"""``0``: no persistent compilation cache; a path: the cache's directory; unset or empty: the default."""
OFF = "0"


def cache_directory(environ: Mapping[str, str] = os.environ) -> Path | None:
    """The cache directory that ``environ`` asks for, or None when it turns the cache off.

    :param environ: the environment to read ``CLIPDECAY_JAX_CACHE`` and ``XDG_CACHE_HOME`` from.
    """
    setting = environ.get(ENV_VAR, "").strip()
    if setting == OFF:
        return None
    if setting:
        return Path(setting).expanduser()
    base = environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(base) if base else Path.home() / ".cache") / "clipdecay" / "jax"


def turn_off() -> None:
    """No persistent cache for this process and the processes it starts (``--no-compile-cache``)."""
    os.environ[ENV_VAR] = OFF


def _make_private(directory: Path) -> None:
    """Create ``directory`` and its missing parents mode 0700 (an existing one is left as it is)."""
    missing = [parent for parent in (directory, *directory.parents) if not parent.exists()]
    for path in reversed(missing):
        path.mkdir(mode=0o700)
        path.chmod(0o700)  # mkdir's mode passes through the umask; this one is exact


@functools.cache
def configure() -> Path | None:
    """Point JAX's persistent compilation cache at ``cache_directory()`` (or turn it off), once per
    process, before its first compile; the directory used, or None.

    Every compiled program is cached, however short its compile (``min_compile_time_secs`` 0) or small
    its entry (``min_entry_size_bytes`` -1): the jax engine's programs are few and each is compiled in
    every process that trains it.
    """
    import jax

    directory = cache_directory()
    if directory is None:
        jax.config.update("jax_enable_compilation_cache", False)
        return None
    _make_private(directory)
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    return directory
