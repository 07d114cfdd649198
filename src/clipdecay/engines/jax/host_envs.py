"""The host-stepped envs of a group: SB3's vector-env stack of ``vec_env.make_vec_env``, written once for
all members, its bookkeeping done as numpy array operations over the members.

Each member keeps its own ``n_envs`` Gymnasium envs (``vec_env.make_single_env``: ``gymnasium.make``
and the spec's TimeFeatureWrapper). What SB3's wrappers do around them per member, per step, is done
here for the whole group at once, in SB3's order and arithmetic:

1. ``DummyVecEnv``: each env stepped with its action; the reward stored as float32; ``done`` is
   terminated or truncated, ``TimeLimit.truncated`` is truncated and not terminated; a done env keeps
   its terminal observation and is reset (seeded only at its first reset, with seed + env index);
2. ``EpisodeStamp``: the member's env steps so far, for ``monitor.csv``;
3. ``VecMonitor``: episode returns summed in float32 from the float32 rewards, lengths counted;
4. ``VecNormalize`` (when the spec normalizes): the float64 ``RunningMeanStd`` of the observations
   updated with the step's observations (after the reset), observations normalized and clipped to
   float32, the running discounted returns (float64) and their statistics updated, the rewards scaled
   and clipped, the terminal observations normalized, and the returns of done envs set to 0 (of
   terminated ones only with ``normalize_reward_reset: termination``, as ``vec_env.ReturnsGoOnAtCuts``);
5. ``TimeoutsAsTerminal``: a time-limit cut is bootstrapped only when ``spec.bootstrap_timeouts``.

Why: in a group of ten Hopper-v5 members, SB3's wrappers (their per-step ``deepcopy`` of the infos,
one ``RunningMeanStd`` update per member, per statistic) took about 70% of the process
(``benchmarks/measured/profile-host-group-hopper.txt``). The same arithmetic on arrays of all members
costs a few numpy calls a step. ``tests/test_jax_host_envs.py`` holds this stack equal to
``make_vec_env``'s on the same actions.

A member whose env raises is reported and no longer stepped; the others go on.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from clipdecay.engines.jax import normalize as vecnorm
from clipdecay.engines.vec_env import make_single_env
from clipdecay.spec import RunSpec


class RunningStats(NamedTuple):
    """SB3's ``RunningMeanStd`` of each member: float64 mean and variance, and the count."""

    mean: np.ndarray  # (n_members, *shape)
    var: np.ndarray  # (n_members, *shape)
    count: np.ndarray  # (n_members,) float64: samples seen, plus the initial 1e-4

    @classmethod
    def fresh(cls, n_members: int, shape: tuple[int, ...]) -> RunningStats:
        return cls(
            np.zeros((n_members, *shape)), np.ones((n_members, *shape)), np.full(n_members, vecnorm.COUNT_EPSILON)
        )

    def update(self, rows: np.ndarray, batch: np.ndarray) -> None:
        """``RunningMeanStd.update`` of the members ``rows`` with ``batch`` (len(rows), n, *shape), in
        place: the moments of the n samples merged term by term as ``update_from_moments`` writes them."""
        batch_mean, batch_var, batch_count = np.mean(batch, axis=1), np.var(batch, axis=1), batch.shape[1]
        mean, var, count = self.mean[rows], self.var[rows], self.count[rows]
        count_ = count.reshape(-1, *([1] * (mean.ndim - 1)))
        delta = batch_mean - mean
        tot_count = count_ + batch_count
        new_mean = mean + delta * batch_count / tot_count
        m_2 = var * count_ + batch_var * batch_count + np.square(delta) * count_ * batch_count / tot_count
        self.mean[rows], self.var[rows], self.count[rows] = new_mean, m_2 / tot_count, batch_count + count


class Step(NamedTuple):
    """What one step of the group returns, for the members stepped (others' rows are left as they were)."""

    obs: np.ndarray  # (n_members, n_envs, obs_size) float32, normalized when the spec normalizes
    rewards: np.ndarray  # (n_members, n_envs) float32, scaled when the spec normalizes rewards
    dones: np.ndarray  # (n_members, n_envs) bool: terminated or truncated
    cut: np.ndarray  # (n_members, n_envs) bool: a time-limit cut that the value bootstraps
    terminal_obs: np.ndarray  # (n_members, n_envs, obs_size) float32 where ``cut``, else 0
    episodes: dict[int, list[tuple[float, int, int, int]]]  # member: (return, length, timestep, env) finished
    failed: dict[int, BaseException]  # member: the exception its env raised (it is no longer stepped)


class HostEnvs:
    """The envs of members ``specs`` (equal but for seed and schedule), as ``make_vec_env`` stacks them.

    :param specs: the members' specs.
    :param for_evaluation: one env a member, as rl-zoo3's evaluation env: the observation statistics are
        not updated (``sync_from`` copies the training ones in), rewards are not scaled, and each env is
        seeded with its member's seed.
    """

    def __init__(self, specs: Sequence[RunSpec], for_evaluation: bool = False):
        spec = specs[0]
        self.n_members, self.n_envs = len(specs), 1 if for_evaluation else spec.n_envs
        self.envs = [[make_single_env(s) for _ in range(self.n_envs)] for s in specs]
        self.observation_space, self.action_space = self.envs[0][0].observation_space, self.envs[0][0].action_space
        self.training = not for_evaluation
        self.norm_obs = spec.normalize_obs
        self.norm_reward = spec.normalize_reward and not for_evaluation
        self.vec_normalize = spec.normalize_obs or spec.normalize_reward
        self.gamma, self.bootstrap_timeouts = spec.gamma, spec.bootstrap_timeouts
        self.restart_at_terminations_only = spec.normalize_reward_reset == "termination"
        shape = self.observation_space.shape
        self.obs_rms, self.ret_rms = RunningStats.fresh(self.n_members, shape), RunningStats.fresh(self.n_members, ())
        self.returns = np.zeros((self.n_members, self.n_envs))
        self.episode_returns = np.zeros((self.n_members, self.n_envs), np.float32)
        self.episode_lengths = np.zeros((self.n_members, self.n_envs), np.int32)
        self.timesteps = np.zeros(self.n_members, np.int64)
        self._raw = np.zeros((self.n_members, self.n_envs, *shape), self.observation_space.dtype)
        self._seeds: list[int | None] = [s.seed if for_evaluation else None for s in specs]
        self._open = set(range(self.n_members))

    def seed(self, m: int, seed: int) -> None:
        """``VecEnv.seed``: member ``m``'s env i is seeded with ``seed + i`` at its next reset."""
        self._seeds[m] = seed

    def sync_from(self, training: HostEnvs) -> None:
        """``sync_envs_normalization``: the training envs' statistics copied into these."""
        for ours, theirs in ((self.obs_rms, training.obs_rms), (self.ret_rms, training.ret_rms)):
            ours.mean[:], ours.var[:], ours.count[:] = theirs.mean, theirs.var, theirs.count

    def normalizer(self, m: int) -> vecnorm.Normalizer:
        """Member ``m``'s statistics, for ``sb3_model.save_compiled_policy`` (as float64)."""
        stats = [vecnorm.RunningMeanStd(rms.mean[m], rms.var[m], rms.count[m]) for rms in (self.obs_rms, self.ret_rms)]
        return vecnorm.Normalizer(obs_rms=stats[0], return_rms=stats[1], returns=self.returns[m])

    def _normalized(self, rows: np.ndarray, obs: np.ndarray) -> np.ndarray:
        if not self.norm_obs:
            return obs.astype(np.float32)
        mean, var = self.obs_rms.mean[rows][:, None], self.obs_rms.var[rows][:, None]
        return np.clip((obs - mean) / np.sqrt(var + vecnorm.EPSILON), -vecnorm.CLIP, vecnorm.CLIP).astype(np.float32)

    def reset(self, members: Sequence[int]) -> np.ndarray:
        """``VecEnv.reset`` of ``members``: their first observations (n_members, n_envs, obs_size) float32,
        other rows 0. The monitor's running episodes and the discounted returns restart."""
        rows = np.asarray(members, np.intp)
        for m in members:
            seed = self._seeds[m]
            for i, env in enumerate(self.envs[m]):
                self._raw[m, i] = env.reset(seed=None if seed is None else seed + i)[0]
            self._seeds[m] = None  # DummyVecEnv: seeds are used once
        self.episode_returns[rows], self.episode_lengths[rows], self.returns[rows] = 0, 0, 0.0
        raw = self._raw[rows]
        if self.training and self.norm_obs:
            self.obs_rms.update(rows, raw)
        obs = np.zeros((self.n_members, self.n_envs, *self.observation_space.shape), np.float32)
        obs[rows] = self._normalized(rows, raw)
        return obs

    def step(self, actions: np.ndarray, members: Sequence[int]) -> Step:
        """One step of every env of ``members`` with ``actions[m, i]`` (already clipped to the action space)."""
        shape = (self.n_members, self.n_envs)
        rewards, dones, truncated = np.zeros(shape, np.float32), np.zeros(shape, bool), np.zeros(shape, bool)
        terminal_raw = np.zeros_like(self._raw)
        failed: dict[int, BaseException] = {}
        for m in members:
            try:
                for i, env in enumerate(self.envs[m]):
                    obs, rewards[m, i], terminated, cut, _ = env.step(actions[m, i])
                    dones[m, i] = terminated or cut
                    truncated[m, i] = cut and not terminated
                    if dones[m, i]:
                        terminal_raw[m, i] = obs
                        obs, _ = env.reset()
                    self._raw[m, i] = obs
            except Exception as err:  # this member's simulator failed; the others go on
                failed[m] = err
        stepped = [m for m in members if m not in failed]
        rows = np.asarray(stepped, np.intp)

        self.timesteps[rows] += self.n_envs
        self.episode_returns[rows] += rewards[rows]
        self.episode_lengths[rows] += 1
        episodes: dict[int, list[tuple[float, int, int, int]]] = {m: [] for m in stepped}
        for m, i in zip(*np.nonzero(dones[rows]), strict=True):
            member = stepped[m]
            episodes[member].append(
                (
                    float(self.episode_returns[member, i]),
                    int(self.episode_lengths[member, i]),
                    int(self.timesteps[member]),
                    int(i),
                )
            )
            self.episode_returns[member, i], self.episode_lengths[member, i] = 0, 0

        # VecNormalize.step_wait's order; norm_obs and norm_reward imply a VecNormalize
        raw = self._raw[rows]
        if self.training and self.norm_obs:
            self.obs_rms.update(rows, raw)
        obs = np.zeros((*shape, *self.observation_space.shape), np.float32)
        obs[rows] = self._normalized(rows, raw)
        if self.vec_normalize and self.training:
            self.returns[rows] = self.returns[rows] * self.gamma + rewards[rows]
            self.ret_rms.update(rows, self.returns[rows])
        if self.norm_reward:
            scale = np.sqrt(self.ret_rms.var[rows] + vecnorm.EPSILON)[:, None]
            rewards[rows] = np.clip(rewards[rows] / scale, -vecnorm.CLIP, vecnorm.CLIP).astype(np.float32)
        cut = truncated & self.bootstrap_timeouts
        terminal_obs = np.zeros_like(obs)
        if cut[rows].any():  # only a cut's observation is used (its value is bootstrapped)
            terminal_obs[rows] = self._normalized(rows, terminal_raw[rows])
            terminal_obs[~cut] = 0.0
        if self.vec_normalize:
            restart = dones[rows] & ~truncated[rows] if self.restart_at_terminations_only else dones[rows]
            self.returns[rows] = np.where(restart, 0.0, self.returns[rows])
        return Step(obs, rewards, dones, cut, terminal_obs, episodes, failed)

    def close(self, m: int | None = None) -> None:
        """Close member ``m``'s envs, or every member's still open."""
        for member in sorted(self._open) if m is None else [m]:
            self._open.discard(member)
            for env in self.envs[member]:
                env.close()
