"""The host-stepped path: PPO of ``ppo.py`` on an environment that is not JAX (PyBullet, MuJoCo, ...).

The environment is the sb3 engine's own vector env, ``clipdecay.engines.vec_env.make_vec_env`` (DummyVecEnv,
TimeFeatureWrapper, VecMonitor writing ``monitor.csv``, VecNormalize, TimeoutsAsTerminal), stepped
here in Python exactly as SB3's ``collect_rollouts`` steps it. What runs in JAX is compiled once:

* the policy step ``act`` (one jitted call per env step; its key is ``fold_in(rollout key, step)``
  inside the call, so a step costs one dispatch and one device-to-host copy);
* the whole update, ``ppo.make_learn``: GAE, every epoch and every minibatch in one jitted call
  (``lax.scan`` over epochs and minibatches).

Evaluation is rl-zoo3's EvalCallback: a separate one-env stack whose VecNormalize gets the training
statistics before each evaluation (``sync_envs_normalization``), deterministic actions.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, sync_envs_normalization

from clipdecay import rundir
from clipdecay.engines.base import eval_every
from clipdecay.engines.jax import ppo
from clipdecay.engines.jax.adapters import member_of, spaces_config
from clipdecay.engines.jax.files import RunFiles
from clipdecay.engines.jax.sb3_model import save_policy
from clipdecay.engines.vec_env import make_vec_env


def evaluate(
    eval_env: VecEnv, predict: Callable[[Any, np.ndarray], Any], params: Any, episodes: int
) -> tuple[list[float], list[int]]:
    """SB3's ``evaluate_policy`` on a one-env stack: reset, then deterministic steps until ``episodes``
    episodes are done; returns and lengths from the VecMonitor's ``info["episode"]`` (raw rewards)."""
    returns: list[float] = []
    lengths: list[int] = []
    obs = eval_env.reset()
    while len(returns) < episodes:
        obs, _, dones, infos = eval_env.step(np.asarray(predict(params, obs)))
        if dones[0]:
            returns.append(float(infos[0]["episode"]["r"]))
            lengths.append(int(infos[0]["episode"]["l"]))
    return returns, lengths


def _compiled(config: ppo.Config, learner: ppo.Learner, member: ppo.Member) -> tuple[Any, ...]:
    """The jitted policy step, value, deterministic action, update and gSDE sampler, compiled before
    the clock starts (as the compiled path does, so that fps counts training only)."""
    n_steps, n_envs, obs_size = config.n_steps, config.n_envs, config.observation_size
    f32 = jnp.float32

    def shape(*dims: int, dtype: Any = f32) -> jax.ShapeDtypeStruct:
        return jax.ShapeDtypeStruct(dims, dtype)

    key = jax.random.PRNGKey(0)
    log_std = learner.params["params"].get("log_std")
    noise = shape(n_envs, *log_std.shape) if config.use_sde else None
    obs = shape(n_envs, obs_size)
    policy_step = ppo.make_act(config)

    def act(params: Any, obs: jax.Array, noise: jax.Array | None, key: jax.Array, step: jax.Array) -> tuple:
        return policy_step(params, obs, noise, jax.random.fold_in(key, step))  # fold_in inside: no eager op

    def resample(key: jax.Array, step: jax.Array, log_std: jax.Array) -> jax.Array:
        return ppo.exploration_matrices(jax.random.fold_in(key, step), log_std, n_envs)

    act = jax.jit(act).lower(learner.params, obs, noise, key, jnp.int32(0)).compile()
    value = jax.jit(ppo.make_value(config))
    predict = jax.jit(ppo.make_predict(config))
    actions = shape(n_steps, n_envs, dtype=jnp.int32) if config.discrete else shape(n_steps, n_envs, config.action_dim)
    steps = shape(n_steps, n_envs)
    rollout = ppo.Rollout(
        obs=shape(n_steps, n_envs, obs_size),
        actions=actions,
        rewards=steps,
        episode_starts=steps,
        values=steps,
        log_probs=steps,
        last_values=shape(n_envs),
        last_dones=shape(n_envs),
    )
    learn = jax.jit(ppo.make_learn(config)).lower(learner, rollout, jnp.int32(0), member, key).compile()
    return act, value, predict, learn, jax.jit(resample)


def train_host(files: RunFiles, on_update: Callable[..., None] | None) -> None:
    """Train ``files.spec`` on its host-stepped vector env, writing ``files`` as training goes."""
    spec = files.spec
    env = make_vec_env(spec, monitor_path=files.run_dir / rundir.MONITOR_FILE)
    config = spaces_config(spec, env)
    eval_env = make_vec_env(spec, for_evaluation=True) if spec.eval_freq > 0 else None
    evaluate_every = eval_every(spec)

    member = member_of(spec)
    key, init_key = jax.random.split(member.key)
    learner = jax.jit(ppo.init_learner, static_argnums=0)(config, init_key, member.clip_range)  # one compile
    act, value, predict, learn, noise_fn = _compiled(config, learner, member)
    finite = jax.jit(ppo.params_finite)
    env.seed(spec.seed)  # as SB3's PPO(seed=...): env i is seeded with seed + i
    obs = env.reset()
    episode_starts = np.ones(config.n_envs, bool)
    num_timesteps = 0
    calls = 0
    started = time.time()
    discrete = config.discrete
    n_steps, n_envs = config.n_steps, config.n_envs
    for index in range(config.n_updates(spec.total_timesteps)):
        key, noise_key, rollout_key, learn_key = jax.random.split(key, 4)
        params = learner.params
        log_std = params["params"].get("log_std")
        noise = noise_fn(noise_key, 0, log_std) if config.use_sde else None
        buffer_obs = np.zeros((n_steps, n_envs, config.observation_size), np.float32)
        buffer_actions = np.zeros((n_steps, n_envs) if discrete else (n_steps, n_envs, config.action_dim), np.float32)
        buffer_rewards = np.zeros((n_steps, n_envs), np.float32)
        buffer_starts = np.zeros((n_steps, n_envs), np.float32)
        buffer_values = np.zeros((n_steps, n_envs), np.float32)
        buffer_log_probs = np.zeros((n_steps, n_envs), np.float32)
        for step in range(n_steps):
            if config.use_sde and config.sde_sample_freq > 0 and step > 0 and step % config.sde_sample_freq == 0:
                noise = noise_fn(noise_key, step, log_std)
            action, env_action, values, log_probs = jax.device_get(
                act(params, obs.astype(np.float32), noise, rollout_key, np.int32(step))
            )
            new_obs, rewards, dones, infos = env.step(env_action)
            num_timesteps += n_envs
            calls += 1
            files.episodes_seen([(info["episode"]["r"], info["episode"]["l"]) for info in infos if "episode" in info])
            if evaluate_every and calls % evaluate_every == 0:
                sync_envs_normalization(env, eval_env)
                files.evaluation(num_timesteps, *evaluate(eval_env, predict, params, spec.eval_episodes))
            # collect_rollouts: bootstrap with V(terminal obs) where the time limit cut the episode
            # (TimeoutsAsTerminal removed the flag when the spec says the cut is terminal)
            cut = [i for i, done in enumerate(dones) if done and infos[i].get("TimeLimit.truncated", False)]
            if cut:
                terminal = np.stack([infos[i]["terminal_observation"] for i in cut]).astype(np.float32)
                rewards = rewards.astype(np.float32)
                rewards[cut] += config.gamma * np.asarray(value(params, terminal))
            buffer_obs[step], buffer_actions[step], buffer_rewards[step] = obs, action, rewards
            buffer_starts[step], buffer_values[step], buffer_log_probs[step] = episode_starts, values, log_probs
            obs, episode_starts = new_obs, dones
        rollout = ppo.Rollout(
            obs=buffer_obs,
            actions=buffer_actions.astype(np.int32) if discrete else buffer_actions,
            rewards=buffer_rewards,
            episode_starts=buffer_starts,
            values=buffer_values,
            log_probs=buffer_log_probs,
            last_values=value(params, obs.astype(np.float32)),
            last_dones=episode_starts.astype(np.float32),
        )
        learner, info = learn(learner, rollout, jnp.int32(num_timesteps), member, learn_key)
        info = jax.device_get(info)
        fps = int(num_timesteps / max(time.time() - started, 1e-9))
        row = files.update(index + 1, num_timesteps, info, fps)
        if not bool(finite(learner.params)):
            env.close()
            files.failed(FloatingPointError(f"parameters are not finite after update {index + 1}"))
            return
        if on_update is not None:
            on_update([row], [files], 1)
    files.done(
        functools.partial(
            save_policy, spec=spec, env=env, config=config, params=learner.params, num_timesteps=num_timesteps
        )
    )
    env.close()
    if eval_env is not None:
        eval_env.close()
