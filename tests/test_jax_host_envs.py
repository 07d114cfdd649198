"""The host-stepped group's env stack (engines/jax/host_envs.py) against SB3's own (engines/vec_env.py):
the same actions give the same observations, rewards, dones, cut observations, monitor rows and
VecNormalize statistics, to the bit."""

import numpy as np
import pytest
from stable_baselines3.common.vec_env import sync_envs_normalization, unwrap_vec_normalize

from clipdecay.engines.jax.host_envs import HostEnvs
from clipdecay.engines.vec_env import make_vec_env
from clipdecay.spec import RunSpec, load_suite

# Pendulum with VecNormalize and bootstrapped time limits: every episode ends by a cut at step 200.
PENDULUM_NORMALIZED = ("paper-modern", "Pendulum-v0", {"normalize_obs": True, "normalize_reward": True, "n_envs": 3})
CASES = {
    "hopper-v5": ("mujoco", "Hopper-v5", {}),  # float64 observations, terminations, 1 env
    "pendulum-normalized-cuts": PENDULUM_NORMALIZED,
    "cartpole-raw": ("paper", "CartPole-v1", {}),  # no VecNormalize, discrete actions
    "walker-bullet": ("paper", "Walker2DBulletEnv-v0", {"n_envs": 2}),  # PyBullet, TimeFeatureWrapper
    # Gymnasium's NormalizeReward: the running return goes on through a cut (vec_env.ReturnsGoOnAtCuts)
    "pendulum-returns-go-on": (
        "paper-modern",
        "Pendulum-v0",
        {**PENDULUM_NORMALIZED[2], "normalize_reward_reset": "termination"},
    ),
}


def member_specs(suite: str, env_id: str, overrides: dict, seeds=(3, 8)) -> list[RunSpec]:
    return [load_suite(suite).spec(env_id, "constant", seed, overrides, engine="jax") for seed in seeds]


def random_actions(env, n_members: int, n_envs: int, rng: np.random.Generator) -> np.ndarray:
    space = env.action_space
    if hasattr(space, "n"):
        return rng.integers(0, space.n, size=(n_members, n_envs))
    return rng.uniform(space.low, space.high, size=(n_members, n_envs, *space.shape)).astype(np.float32)


@pytest.mark.parametrize("case", CASES)
def test_host_envs_step_as_sb3_stack(case):
    suite, env_id, overrides = CASES[case]
    specs = member_specs(suite, env_id, overrides)
    n_envs = specs[0].n_envs
    theirs = [make_vec_env(spec) for spec in specs]
    ours = HostEnvs(specs)
    for m, (spec, env) in enumerate(zip(specs, theirs, strict=True)):
        env.seed(spec.seed)
        ours.seed(m, spec.seed)
    members = list(range(len(specs)))
    obs = ours.reset(members)
    for m, env in enumerate(theirs):
        np.testing.assert_array_equal(obs[m], env.reset())
    rng = np.random.default_rng(0)
    episodes, cuts = 0, 0
    for _ in range(450):
        actions = random_actions(theirs[0], len(specs), n_envs, rng)
        step = ours.step(actions, members)
        assert not step.failed
        for m, env in enumerate(theirs):
            their_obs, their_rewards, their_dones, infos = env.step(actions[m])
            np.testing.assert_array_equal(step.obs[m], their_obs)
            np.testing.assert_array_equal(step.rewards[m], their_rewards.astype(np.float32))
            np.testing.assert_array_equal(step.dones[m], their_dones)
            cut = [bool(info.get("TimeLimit.truncated", False)) for info in infos]
            np.testing.assert_array_equal(step.cut[m], cut)
            for i in np.flatnonzero(cut):
                np.testing.assert_array_equal(step.terminal_obs[m, i], infos[i]["terminal_observation"])
                # VecNormalize restarts the running return at the cut; Gymnasium's NormalizeReward does not
                restarted = unwrap_vec_normalize(env).returns[i] == 0.0
                assert restarted == (specs[m].normalize_reward_reset == "episode_end")
            monitor = [
                (float(info["episode"]["r"]), int(info["episode"]["l"]), info["timestep"], info["env"])
                for info in infos
                if "episode" in info
            ]
            assert step.episodes[m] == monitor
            episodes += len(monitor)
            cuts += sum(cut)
    assert episodes > 0, "no episode ended: the monitor rows were not compared"
    if case.startswith("pendulum"):
        assert cuts > 0, "no time-limit cut: the bootstrap observations were not compared"
    for m, env in enumerate(theirs):
        vec_normalize = unwrap_vec_normalize(env)
        if vec_normalize is None:
            continue
        for stats, sb3_stats in ((ours.obs_rms, vec_normalize.obs_rms), (ours.ret_rms, vec_normalize.ret_rms)):
            np.testing.assert_array_equal(stats.mean[m], sb3_stats.mean)
            np.testing.assert_array_equal(stats.var[m], sb3_stats.var)
            assert stats.count[m] == sb3_stats.count
        np.testing.assert_array_equal(ours.returns[m], vec_normalize.returns)
        env.close()
    ours.close()


def test_evaluation_envs_use_the_training_statistics_as_sync_envs_normalization():
    specs = member_specs(*PENDULUM_NORMALIZED)
    training, ours = HostEnvs(specs), HostEnvs(specs, for_evaluation=True)
    theirs_training = [make_vec_env(spec) for spec in specs]
    theirs = [make_vec_env(spec, for_evaluation=True) for spec in specs]
    members = list(range(len(specs)))
    rng = np.random.default_rng(1)
    for m, (spec, env) in enumerate(zip(specs, theirs_training, strict=True)):
        training.seed(m, spec.seed)
        env.seed(spec.seed)
        env.reset()
    training.reset(members)
    for _ in range(50):  # statistics away from their initial values
        actions = random_actions(theirs[0], len(specs), specs[0].n_envs, rng)
        training.step(actions, members)
        for m, env in enumerate(theirs_training):
            env.step(actions[m])
    ours.sync_from(training)
    for env, train_env in zip(theirs, theirs_training, strict=True):
        sync_envs_normalization(train_env, env)
    obs = ours.reset(members)
    for m, env in enumerate(theirs):
        np.testing.assert_array_equal(obs[m], env.reset())
    for _ in range(210):
        actions = random_actions(theirs[0], len(specs), 1, rng)
        step = ours.step(actions, members)
        for m, env in enumerate(theirs):
            their_obs, their_rewards, _, infos = env.step(actions[m])
            np.testing.assert_array_equal(step.obs[m], their_obs)
            np.testing.assert_array_equal(step.rewards[m], their_rewards)  # raw: evaluation does not scale
            assert step.episodes[m] == [
                (float(i["episode"]["r"]), int(i["episode"]["l"]), i["timestep"], i["env"])
                for i in infos
                if "episode" in i
            ]
    np.testing.assert_array_equal(ours.obs_rms.mean, training.obs_rms.mean)  # evaluation leaves them
    assert ours.obs_rms.count.tolist() == training.obs_rms.count.tolist()


def test_a_member_whose_env_raises_is_reported_and_the_others_step_on():
    specs = member_specs("paper", "CartPole-v1", {}, seeds=(0, 1, 2))
    ours = HostEnvs(specs)
    ours.reset([0, 1, 2])

    def explode(action):
        raise RuntimeError("simulator diverged")

    ours.envs[1][1].step = explode
    step = ours.step(np.zeros((3, 8), np.int64), [0, 1, 2])
    assert list(step.failed) == [1]
    assert "diverged" in str(step.failed[1])
    assert ours.timesteps.tolist() == [8, 0, 8]
    assert np.all(step.obs[1] == 0) and np.any(step.obs[0] != 0)
