"""The host-stepped path: PPO of ``ppo.py`` on environments that are not JAX (PyBullet, MuJoCo, ...).

One process trains a group of M members (seeds and schedules of one task; M = 1 for a single run).
Each member has the sb3 engine's own vector env, ``clipdecay.engines.vec_env.make_vec_env`` (DummyVecEnv,
TimeFeatureWrapper, VecMonitor writing its ``monitor.csv``, VecNormalize, TimeoutsAsTerminal), stepped
here in Python exactly as SB3's ``collect_rollouts`` steps it. What runs in JAX is compiled once for
the group, ``vmap``ped over its members:

* the policy step ``act``: one call per env step for all members (its key is ``fold_in(rollout key,
  step)`` inside the call), then one device-to-host copy. A compiled call costs a fixed dispatch of
  some hundred microseconds on CPU whatever its size, which a group pays once for all its members;
* the whole update, ``ppo.make_learn``: GAE, every epoch and every minibatch in one call
  (``lax.scan`` over epochs and minibatches), all members at once;
* the value of time-limit-cut observations, and the deterministic action of the evaluations.

Members are initialised one by one (``driver._compiled`` says why: a vmapped QR can deadlock).
Evaluation is rl-zoo3's EvalCallback: a separate one-env stack per member whose VecNormalize gets
the member's training statistics before each evaluation (``sync_envs_normalization``), deterministic
actions; the members evaluate together, each until its own episodes are done.

A member whose parameters stop being finite, or whose env raises, is failed; the others go on. Its
env is no longer stepped, and its files are no longer written.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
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


def _stack(trees: Sequence[Any]) -> Any:
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def _member(tree: Any, m: int) -> Any:
    return jax.tree.map(lambda x: x[m], tree)


def evaluate(
    eval_envs: Sequence[VecEnv],
    predict: Callable[[Any, np.ndarray], Any],
    params: Any,
    episodes: int,
    members: Sequence[int],
    observation_size: int,
) -> dict[int, tuple[list[float], list[int]]]:
    """SB3's ``evaluate_policy`` for each of ``members``, on its one-env stack: reset, then deterministic
    steps until ``episodes`` episodes are done; returns and lengths from the VecMonitor's
    ``info["episode"]`` (raw rewards). One vmapped ``predict`` per step for all members; a member
    that has its episodes is no longer stepped."""
    obs = np.zeros((len(eval_envs), 1, observation_size), np.float32)
    for m in members:
        obs[m] = eval_envs[m].reset()
    results: dict[int, tuple[list[float], list[int]]] = {m: ([], []) for m in members}
    pending = list(members)
    while pending:
        actions = np.asarray(predict(params, obs))
        for m in list(pending):
            obs[m], _, dones, infos = eval_envs[m].step(actions[m])
            if dones[0]:
                returns, lengths = results[m]
                returns.append(float(infos[0]["episode"]["r"]))
                lengths.append(int(infos[0]["episode"]["l"]))
                if len(returns) == episodes:
                    pending.remove(m)
    return results


def _compiled(config: ppo.Config, learner: ppo.Learner, members: ppo.Member, n_members: int) -> tuple[Any, ...]:
    """The vmapped policy step, value, deterministic action, update and gSDE sampler of ``n_members``,
    compiled before the clock starts (as the compiled path does, so that fps counts training only)."""
    n_steps, n_envs, obs_size = config.n_steps, config.n_envs, config.observation_size
    f32 = jnp.float32

    def shape(*dims: int, dtype: Any = f32) -> jax.ShapeDtypeStruct:
        return jax.ShapeDtypeStruct((n_members, *dims), dtype)

    keys = members.key
    log_std = learner.params["params"].get("log_std")
    noise = shape(n_envs, *log_std.shape[1:]) if config.use_sde else None
    obs = shape(n_envs, obs_size)
    policy_step = ppo.make_act(config)

    def act(params: Any, obs: jax.Array, noise: jax.Array | None, key: jax.Array, step: jax.Array) -> tuple:
        return policy_step(params, obs, noise, jax.random.fold_in(key, step))  # fold_in inside: no eager op

    def resample(key: jax.Array, step: jax.Array, log_std: jax.Array) -> jax.Array:
        return ppo.exploration_matrices(jax.random.fold_in(key, step), log_std, n_envs)

    noise_axis = 0 if config.use_sde else None
    act = jax.jit(jax.vmap(act, in_axes=(0, 0, noise_axis, 0, None)))
    act = act.lower(learner.params, obs, noise, keys, jnp.int32(0)).compile()
    value = jax.jit(jax.vmap(ppo.make_value(config))).lower(learner.params, obs).compile()
    predict = jax.jit(jax.vmap(ppo.make_predict(config))).lower(learner.params, shape(1, obs_size)).compile()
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
    learn = jax.jit(jax.vmap(ppo.make_learn(config), in_axes=(0, 0, None, 0, 0)))
    learn = learn.lower(learner, rollout, jnp.int32(0), members, keys).compile()
    resample = jax.jit(jax.vmap(resample, in_axes=(0, None, 0)))
    return act, value, predict, learn, resample


def train_host(files: Sequence[RunFiles], on_update: Callable[..., None] | None) -> None:
    """Train the members ``files[m].spec`` (equal but for seed and schedule) on their host-stepped
    vector envs, as one group, writing each member's ``files[m]`` as training goes."""
    specs = [member_files.spec for member_files in files]
    spec, n_members = specs[0], len(files)
    envs = [make_vec_env(s, monitor_path=f.run_dir / rundir.MONITOR_FILE) for s, f in zip(specs, files, strict=True)]
    config = spaces_config(spec, envs[0])
    eval_envs = [make_vec_env(s, for_evaluation=True) for s in specs] if spec.eval_freq > 0 else []
    evaluate_every = eval_every(spec)

    one_by_one = [member_of(s) for s in specs]
    members = _stack(one_by_one)
    init = jax.jit(ppo.init_learner, static_argnums=0)  # one compile, called member by member
    keys, learners = [], []
    for member in one_by_one:
        key, init_key = jax.random.split(member.key)
        keys.append(key)
        learners.append(init(config, init_key, member.clip_range))
    key, learner = jnp.stack(keys), _stack(learners)
    act, value, predict, learn, noise_fn = _compiled(config, learner, members, n_members)
    finite = jax.jit(jax.vmap(ppo.params_finite))
    split = jax.jit(jax.vmap(lambda k: jax.random.split(k, 4), out_axes=1))
    n_steps, n_envs, obs_size = config.n_steps, config.n_envs, config.observation_size
    obs = np.zeros((n_members, n_envs, obs_size), np.float32)
    for m, (s, env) in enumerate(zip(specs, envs, strict=True)):
        env.seed(s.seed)  # as SB3's PPO(seed=...): env i is seeded with seed + i
        obs[m] = env.reset()
    episode_starts = np.ones((n_members, n_envs), bool)
    alive = list(range(n_members))

    def fail(m: int, err: BaseException) -> None:
        """Member ``m`` is failed with ``err``: no more steps of its env, no more writes of its files."""
        alive.remove(m)
        envs[m].close()
        files[m].failed(err)

    num_timesteps = 0
    calls = 0
    started = time.time()
    discrete = config.discrete
    for index in range(config.n_updates(spec.total_timesteps)):
        key, noise_key, rollout_key, learn_key = split(key)
        params = learner.params
        log_std = params["params"].get("log_std")
        noise = noise_fn(noise_key, 0, log_std) if config.use_sde else None
        buffer_obs = np.zeros((n_members, n_steps, n_envs, obs_size), np.float32)
        action_shape = (n_members, n_steps, n_envs) if discrete else (n_members, n_steps, n_envs, config.action_dim)
        buffer_actions = np.zeros(action_shape, np.float32)
        buffer_rewards = np.zeros((n_members, n_steps, n_envs), np.float32)
        buffer_starts = np.zeros((n_members, n_steps, n_envs), np.float32)
        buffer_values = np.zeros((n_members, n_steps, n_envs), np.float32)
        buffer_log_probs = np.zeros((n_members, n_steps, n_envs), np.float32)
        for step in range(n_steps):
            if config.use_sde and config.sde_sample_freq > 0 and step > 0 and step % config.sde_sample_freq == 0:
                noise = noise_fn(noise_key, step, log_std)
            action, env_action, values, log_probs = jax.device_get(act(params, obs, noise, rollout_key, np.int32(step)))
            num_timesteps += n_envs
            calls += 1
            stepped = []
            for m in list(alive):
                try:
                    stepped.append((m, *envs[m].step(env_action[m])))
                except Exception as err:  # this member's simulator failed; the others go on
                    fail(m, err)
            if not alive:
                break
            for m, _, _, _, infos in stepped:
                files[m].episodes_seen([(i["episode"]["r"], i["episode"]["l"]) for i in infos if "episode" in i])
            if evaluate_every and calls % evaluate_every == 0:
                for m in alive:
                    sync_envs_normalization(envs[m], eval_envs[m])
                results = evaluate(eval_envs, predict, params, spec.eval_episodes, alive, obs_size)
                for m in alive:
                    files[m].evaluation(num_timesteps, *results[m])
            # collect_rollouts: bootstrap with V(terminal obs) where the time limit cut the episode
            # (TimeoutsAsTerminal removed the flag when the spec says the cut is terminal)
            cuts = {
                m: [i for i, done in enumerate(dones) if done and infos[i].get("TimeLimit.truncated", False)]
                for m, _, _, dones, infos in stepped
            }
            terminal_values = None
            if any(cuts.values()):
                terminal = np.zeros((n_members, n_envs, obs_size), np.float32)
                for m, _, _, _, infos in stepped:
                    for i in cuts[m]:
                        terminal[m, i] = infos[i]["terminal_observation"]
                terminal_values = np.asarray(value(params, terminal))
            for m, new_obs, rewards, dones, _ in stepped:
                rewards = rewards.astype(np.float32)
                if cuts[m]:
                    rewards[cuts[m]] += config.gamma * terminal_values[m, cuts[m]]
                buffer_obs[m, step], buffer_actions[m, step], buffer_rewards[m, step] = obs[m], action[m], rewards
                buffer_starts[m, step], buffer_values[m, step] = episode_starts[m], values[m]
                buffer_log_probs[m, step] = log_probs[m]
                obs[m], episode_starts[m] = new_obs, dones
        if not alive:
            break
        rollout = ppo.Rollout(
            obs=buffer_obs,
            actions=buffer_actions.astype(np.int32) if discrete else buffer_actions,
            rewards=buffer_rewards,
            episode_starts=buffer_starts,
            values=buffer_values,
            log_probs=buffer_log_probs,
            last_values=value(params, obs.copy()),  # obs is overwritten in place by the next rollout
            last_dones=episode_starts.astype(np.float32),
        )
        learner, info = learn(learner, rollout, jnp.int32(num_timesteps), members, learn_key)
        info, params_finite = jax.device_get((info, finite(learner.params)))
        fps = int(num_timesteps / max(time.time() - started, 1e-9))
        rows = [files[m].update(index + 1, num_timesteps, _member(info, m), fps) for m in alive]
        for m in list(alive):
            if not params_finite[m]:
                fail(m, FloatingPointError(f"parameters are not finite after update {index + 1}"))
        if not alive:
            break
        if on_update is not None:
            on_update(rows, [files[m] for m in alive], len(alive))
    for m in alive:
        files[m].done(
            functools.partial(
                save_policy,
                spec=specs[m],
                env=envs[m],
                config=config,
                params=jax.device_get(_member(learner.params, m)),
                num_timesteps=num_timesteps,
            )
        )
        envs[m].close()
    for eval_env in eval_envs:
        eval_env.close()
