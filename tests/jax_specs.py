"""Specs for the jax engine's tests: the paper suite's hyperparameters on the jax engine."""

from clipdecay.spec import RunSpec, load_suite

CARTPOLE = {"total_timesteps": 4096, "eval_freq": 1024, "eval_episodes": 2}
"""A short CartPole run with evaluations: 16 updates, 4 evaluations of 2 episodes."""


def jax_spec(env_id: str, schedule: str = "linear", seed: int = 0, **overrides) -> RunSpec:
    """The paper suite's spec of ``env_id`` on the jax engine, with ``overrides``."""
    return load_suite("paper").spec(env_id, schedule, seed, overrides, engine="jax")
