"""The jax engine: SB3's PPO (``ppo.py``) compiled with JAX; writes the run directory of docs/design.md.

``driver.py`` checks and trains (compiled for JAX environments, ``host.py`` for the others);
``adapters.py`` turns a RunSpec into ``ppo``'s data; ``files.py`` writes a run through ``rundir``.
"""

from clipdecay.engines.jax.driver import can_batch, check_spec, train, train_group

__all__ = ["can_batch", "check_spec", "train", "train_group"]
