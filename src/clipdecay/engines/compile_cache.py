"""JAX's persistent compilation cache for the jax engine: compile a program once, not once per process.

On by default, in the user's cache directory: ``$XDG_CACHE_HOME/clipdecay/jax``, else
``~/.cache/clipdecay/jax``, created mode 0700 (JAX runs what it finds there, so the directory must be
the user's alone; JAX's docs call the cache trusted). The environment variable ``CLIPDECAY_JAX_CACHE``
changes that: ``0`` turns the cache off, a path uses that directory instead. ``clipdecay train`` and
``clipdecay run`` take ``--no-compile-cache``, which sets the variable to ``0`` for the process and the
worker processes it starts (not for Ray's workers, which the cluster starts: set the variable there).

Programs are kept in a subdirectory per CPU (``cpu_fingerprint``: the machine type, model name and
instruction-set flags). XLA compiles for the CPU it runs on, and jaxlib 0.10.1 only logs, and still
runs, a cached program made for other CPU features, so a cache directory shared between machines (a
home directory on a cluster) would otherwise hand one machine's AVX-512 code to another.

jaxlib 0.10.1's loader also logs an error line of about 2 KB for every cached program it loads on CPUs
whose compile-time features include LLVM's tuning flags ``+prefer-no-gather``/``+prefer-no-scatter``
(AVX-512 machines; jax-ml/jax#38445, openxla/xla#44565): a false alarm, since those are no instruction
set. While the cache is on, ``quiet_loader_log`` therefore sets ``TF_CPP_MIN_LOG_LEVEL=3`` (XLA's C++
log: fatal lines only) unless the user set it; Python-level errors are raised as before. XLA reads the
variable once, before JAX's first compile, so the CLI and the jax engine's package call it before they
import JAX.

A cached program is the same executable as a fresh compile, so a run's files are the same with and
without the cache (``tests/test_compile_cache.py``). The settings are read at a process's first jax
training (``configure``); JAX fixes its cache then.

This module imports no JAX at its top, so the CLI reads it without the jax extra.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
from collections.abc import Mapping
from pathlib import Path

ENV_VAR = "CLIPDECAY_JAX_CACHE"
"""``0``: no persistent compilation cache; a path: the cache's directory; unset or empty: the default."""
OFF = "0"


def cpu_fingerprint(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """12 hex digits naming this machine's CPU: its type, model name and instruction-set flags (the
    first processor's lines of ``cpuinfo``; the machine type alone where there is no such file).

    :param cpuinfo: the kernel's CPU description to read.
    """
    described = [platform.machine()]
    try:
        for line in cpuinfo.read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "flags", "Features", "CPU implementer", "CPU part"):
                described.append(f"{key.strip()}={' '.join(sorted(value.split()))}")
            if not line.strip() and len(described) > 1:
                break  # the first processor's block is enough: they are alike
    except OSError:
        pass
    return hashlib.sha256("\n".join(described).encode()).hexdigest()[:12]


def cache_directory(environ: Mapping[str, str] = os.environ) -> Path | None:
    """The cache directory that ``environ`` asks for, or None when it turns the cache off: the chosen
    root (``CLIPDECAY_JAX_CACHE``, else the user's cache directory) with this CPU's subdirectory.

    :param environ: the environment to read ``CLIPDECAY_JAX_CACHE`` and ``XDG_CACHE_HOME`` from.
    """
    setting = environ.get(ENV_VAR, "").strip()
    if setting == OFF:
        return None
    if setting:
        root = Path(setting).expanduser()
    else:
        base = environ.get("XDG_CACHE_HOME", "").strip()
        root = (Path(base) if base else Path.home() / ".cache") / "clipdecay" / "jax"
    return root / cpu_fingerprint()


def quiet_loader_log() -> None:
    """While the cache is on, keep XLA's C++ log to fatal lines (``TF_CPP_MIN_LOG_LEVEL=3``) unless the
    user chose a level: the cache's loader logs a false alarm per cached program (module docstring).
    Call it before JAX is imported; afterwards XLA has read the variable already."""
    if cache_directory() is not None:
        os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")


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
