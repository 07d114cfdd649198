"""SB3's ``VecNormalize`` arithmetic as pure JAX functions over NamedTuples.

The sb3 engine normalizes with ``VecNormalize(venv, norm_obs=..., norm_reward=..., gamma=spec.gamma)``
and its defaults (``clip_obs = clip_reward = 10``, ``epsilon = 1e-8``). This module does the same
arithmetic, in the same order, on arrays the PPO carries through its compiled rollout:
https://github.com/DLR-RM/stable-baselines3/blob/v2.9.2/stable_baselines3/common/vec_env/vec_normalize.py
and https://github.com/DLR-RM/stable-baselines3/blob/v2.9.2/stable_baselines3/common/running_mean_std.py

One env step of ``VecNormalize.step_wait`` (training), for the ``n_envs`` slots of one vector env::

    norm = update_obs(norm, obs)                 # obs: (n_envs, obs_size), after the auto-reset
    obs = normalize_obs(norm, obs)               # clip((obs - mean) / sqrt(var + 1e-8), -10, 10)
    final_obs = normalize_obs(norm, final_obs)   # VecNormalize normalizes info["terminal_observation"]
    norm, reward = update_and_normalize_reward(norm, reward, done, gamma)   # done = terminated | truncated

and at ``VecNormalize.reset``: ``norm = update_obs(init_normalizer(...), first_obs)`` (``returns`` start
at 0). Observation and reward normalization are independent: with ``normalize_obs`` off, never call
``update_obs`` / ``normalize_obs``; with ``normalize_reward`` off, never call
``update_and_normalize_reward`` (SB3 would still update ``ret_rms`` then, but nothing reads it).

Dtype: SB3 keeps the statistics in float64 (``np.zeros(shape, np.float64)``, Python-float counts) and
casts the normalized values to float32. Here everything is float32 (JAX's default; x64 stays off, since
it would change every array of the engine). The consequence: each update rounds to float32 (~6e-8
relative) and the rounding errors add up like a random walk over the updates: after the 62,500
updates of 16 observations of a paper Acrobot run, the mean differs from SB3's by about 1e-5 relative
and the variance by about 5e-5 (measured on a synthetic stream of that size, and held below 1e-4 by
tests/test_jax_envs.py), so a normalized observation or reward moves by a few 1e-5 relative: far
below anything that changes training. The count, float32 too, is exact as an integer up to 2**24
(16.7M samples per statistic); SB3's initial ``epsilon = 1e-4`` of count is lost to rounding once the
count passes about 1000, a relative change of 1e-7.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

# VecNormalize's defaults: clip_obs=10.0, clip_reward=10.0, epsilon=1e-8; RunningMeanStd(epsilon=1e-4)
CLIP = 10.0
EPSILON = 1e-8
COUNT_EPSILON = 1e-4


class RunningMeanStd(NamedTuple):
    """Running mean and (population) variance of a stream, SB3's ``RunningMeanStd``."""

    mean: jax.Array  # (*shape,)
    var: jax.Array  # (*shape,)
    count: jax.Array  # scalar: samples seen, plus the initial epsilon


class Normalizer(NamedTuple):
    """The state of one ``VecNormalize``: observation statistics, discounted-return statistics and the
    running discounted return of each env slot."""

    obs_rms: RunningMeanStd  # shape (observation_size,)
    return_rms: RunningMeanStd  # shape ()
    returns: jax.Array  # (n_envs,)


def running_mean_std(shape: tuple[int, ...] = (), epsilon: float = COUNT_EPSILON) -> RunningMeanStd:
    """Fresh statistics as SB3 starts them: mean 0, var 1, count ``epsilon``."""
    return RunningMeanStd(
        mean=jnp.zeros(shape, jnp.float32), var=jnp.ones(shape, jnp.float32), count=jnp.asarray(epsilon, jnp.float32)
    )


def update_running_mean_std(rms: RunningMeanStd, batch: jax.Array) -> RunningMeanStd:
    """``rms`` updated with a batch of shape ``(n, *shape)``: SB3's ``RunningMeanStd.update``.

    The batch's mean and population variance (``np.var``, ddof 0) are merged with the running ones by
    the parallel algorithm (Chan et al.), term by term as ``update_from_moments`` writes it:
    https://en.wikipedia.org/wiki/Algorithms_for_calculating_variance#Parallel_algorithm
    """
    batch = jnp.asarray(batch, jnp.float32)
    batch_mean = jnp.mean(batch, axis=0)
    batch_var = jnp.var(batch, axis=0)
    batch_count = jnp.asarray(batch.shape[0], jnp.float32)

    delta = batch_mean - rms.mean
    tot_count = rms.count + batch_count
    new_mean = rms.mean + delta * batch_count / tot_count
    m_a = rms.var * rms.count
    m_b = batch_var * batch_count
    m_2 = m_a + m_b + jnp.square(delta) * rms.count * batch_count / tot_count
    new_var = m_2 / tot_count
    return RunningMeanStd(mean=new_mean, var=new_var, count=tot_count)


def init_normalizer(observation_size: int, n_envs: int) -> Normalizer:
    """A ``Normalizer`` as ``VecNormalize.__init__`` makes it (returns 0 for every env slot)."""
    return Normalizer(
        obs_rms=running_mean_std((observation_size,)),
        return_rms=running_mean_std(()),
        returns=jnp.zeros((n_envs,), jnp.float32),
    )


def normalize_obs(norm: Normalizer, obs: jax.Array, clip: float = CLIP) -> jax.Array:
    """``clip((obs - mean) / sqrt(var + 1e-8), -clip, clip)`` as float32; statistics unchanged.

    ``obs`` has shape ``(..., observation_size)``: one observation, a batch, or a whole rollout.
    """
    rms = norm.obs_rms
    return jnp.clip((obs - rms.mean) / jnp.sqrt(rms.var + EPSILON), -clip, clip).astype(jnp.float32)


def update_obs(norm: Normalizer, obs_batch: jax.Array) -> Normalizer:
    """The observation statistics updated with one step's observations ``(n_envs, observation_size)``
    (after the auto-reset, as ``VecNormalize.step_wait`` sees them), or with the first observations at
    reset (``VecNormalize.reset``)."""
    return norm._replace(obs_rms=update_running_mean_std(norm.obs_rms, obs_batch))


def update_and_normalize_reward(
    norm: Normalizer, reward: jax.Array, restart: jax.Array, gamma: float, clip: float = CLIP
) -> tuple[Normalizer, jax.Array]:
    """One step's rewards ``(n_envs,)`` scaled by the running std of the discounted return.

    ``VecNormalize.step_wait`` in its order: ``returns = returns * gamma + reward``; the return
    statistics are updated with ``returns`` (the ``n_envs`` slots of the step as one batch); the reward
    is scaled by the *updated* statistics, ``clip(reward / sqrt(var + 1e-8), -clip, clip)``; then the
    returns of the slots in ``restart`` start again at 0: VecNormalize's every episode end (terminated or
    truncated), or the terminations alone, as Gymnasium's NormalizeReward (``normalize_reward_reset``).
    """
    returns = norm.returns * gamma + reward
    return_rms = update_running_mean_std(norm.return_rms, returns)
    scaled = jnp.clip(reward / jnp.sqrt(return_rms.var + EPSILON), -clip, clip).astype(jnp.float32)
    returns = jnp.where(restart, 0.0, returns)
    return Normalizer(obs_rms=norm.obs_rms, return_rms=return_rms, returns=returns), scaled
