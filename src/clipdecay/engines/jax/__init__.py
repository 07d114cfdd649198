"""The jax engine: SB3's PPO (``ppo.py``) compiled with JAX; writes the run directory of docs/design.md.

``driver.py`` checks and trains (compiled for JAX environments, ``host.py`` for the others);
``adapters.py`` turns a RunSpec into ``ppo``'s data; ``files.py`` writes a run through ``rundir``.
"""

from clipdecay.engines import compile_cache

compile_cache.quiet_loader_log()  # before JAX is imported (engines/compile_cache.py)

from clipdecay.engines.jax.driver import check_spec, train, train_group  # noqa: E402

__all__ = ["check_spec", "train", "train_group"]
