"""The host-stepped path: PPO of ``ppo.py`` on environments that are not JAX (PyBullet, MuJoCo, ...).

One process trains a group of M members (seeds and schedules of one task; M = 1 for a single run).
Each member has its own Gymnasium envs, stepped here in Python as SB3's ``collect_rollouts`` steps its
vector env; ``host_envs.HostEnvs`` does the wrappers' work of ``vec_env.make_vec_env`` (DummyVecEnv,
EpisodeStamp, VecMonitor, VecNormalize, TimeoutsAsTerminal) for all members at once, in their
arithmetic. What runs in JAX is compiled once for the group, ``vmap``ped over its members:

* the policy step ``act``: one call per env step for all members (its key is ``fold_in(rollout key,
  step)`` inside the call), then one device-to-host copy. A compiled call costs a fixed dispatch of
  some hundred microseconds on CPU whatever its size, which a group pays once for all its members;
* the whole update, ``ppo.make_learn``: GAE, every epoch and every minibatch in one call
  (``lax.scan`` over epochs and minibatches), all members at once;
* the value of time-limit-cut observations, and the deterministic action of the evaluations.

Members are initialised one by one (``driver._compiled`` says why: a vmapped QR can deadlock).
Evaluation is rl-zoo3's EvalCallback: a separate one-env stack per member with the member's training
statistics copied in before each evaluation (``sync_envs_normalization``), deterministic actions; the
members evaluate together, each until its own episodes are done. Each member's run directory is what
a single run writes: ``monitor.csv`` from the stack's monitor, ``vecnormalize.pkl`` from its statistics.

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

from clipdecay.engines.base import eval_every
from clipdecay.engines.jax import ppo
from clipdecay.engines.jax.adapters import member_of, spaces_config
from clipdecay.engines.jax.files import RunFiles
from clipdecay.engines.jax.host_envs import HostEnvs
from clipdecay.engines.jax.sb3_model import save_compiled_policy


def _stack(trees: Sequence[Any]) -> Any:
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def _member(tree: Any, m: int) -> Any:
    return jax.tree.map(lambda x: x[m], tree)


def evaluate(
    eval_envs: HostEnvs, predict: Callable[[Any, np.ndarray], Any], params: Any, episodes: int, members: Sequence[int]
) -> tuple[dict[int, tuple[list[float], list[int]]], dict[int, BaseException]]:
    """SB3's ``evaluate_policy`` for each of ``members`` on its one-env stack: reset, then deterministic
    steps until ``episodes`` episodes are done; returns and lengths as the monitor counts them (raw
    rewards). One vmapped ``predict`` per step for all members; a member that has its episodes is no
    longer stepped. Also returns the members whose env raised."""
    obs = eval_envs.reset(members)
    results: dict[int, tuple[list[float], list[int]]] = {m: ([], []) for m in members}
    failed: dict[int, BaseException] = {}
    pending = list(members)
    while pending:
        step = eval_envs.step(np.asarray(predict(params, obs)), pending)
        failed.update(step.failed)
        for m in list(pending):
            if m in step.failed:
                pending.remove(m)
                continue
            obs[m] = step.obs[m]
            returns, lengths = results[m]
            for ret, length, _, _ in step.episodes[m]:
                if len(returns) < episodes:
                    returns.append(ret)
                    lengths.append(length)
            if len(returns) == episodes:
                pending.remove(m)
    return results, failed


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
    envs, as one group, writing each member's ``files[m]`` as training goes."""
    specs = [member_files.spec for member_files in files]
    spec, n_members = specs[0], len(files)
    envs = HostEnvs(specs)
    config = spaces_config(spec, envs)
    eval_envs = HostEnvs(specs, for_evaluation=True) if spec.eval_freq > 0 else None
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
    for m, s in enumerate(specs):
        envs.seed(m, s.seed)  # as SB3's PPO(seed=...): env i is seeded with seed + i
    alive = list(range(n_members))
    obs = envs.reset(alive)
    episode_starts = np.ones((n_members, n_envs), bool)

    def fail(m: int, err: BaseException) -> None:
        """Member ``m`` is failed with ``err``: no more steps of its env, no more writes of its files."""
        alive.remove(m)
        envs.close(m)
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
            stepped = envs.step(env_action, alive)
            for m, err in stepped.failed.items():  # this member's simulator failed; the others go on
                fail(m, err)
            if not alive:
                break
            for m in alive:
                if stepped.episodes[m]:
                    files[m].episodes(*(np.asarray(column) for column in zip(*stepped.episodes[m], strict=True)))
            if evaluate_every and calls % evaluate_every == 0:
                eval_envs.sync_from(envs)
                results, failed = evaluate(eval_envs, predict, params, spec.eval_episodes, alive)
                for m, err in failed.items():
                    fail(m, err)
                for m in alive:
                    files[m].evaluation(num_timesteps, *results[m])
                if not alive:
                    break
            # collect_rollouts: bootstrap with V(terminal obs) where the time limit cut the episode
            # (HostEnvs marks no cut when the spec makes it terminal)
            rewards = stepped.rewards
            if stepped.cut[alive].any():
                terminal_values = np.asarray(value(params, stepped.terminal_obs))
                rewards = np.where(stepped.cut, rewards + config.gamma * terminal_values, rewards)
            rows = np.asarray(alive, np.intp)
            buffer_obs[rows, step], buffer_actions[rows, step] = obs[rows], action[rows]
            buffer_rewards[rows, step], buffer_starts[rows, step] = rewards[rows], episode_starts[rows]
            buffer_values[rows, step], buffer_log_probs[rows, step] = values[rows], log_probs[rows]
            obs[rows], episode_starts[rows] = stepped.obs[rows], stepped.dones[rows]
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
                save_compiled_policy,
                spec=specs[m],
                config=config,
                params=jax.device_get(_member(learner.params, m)),
                normalizer=envs.normalizer(m),
                num_timesteps=num_timesteps,
            )
        )
    envs.close()
    if eval_envs is not None:
        eval_envs.close()
