"""The mujoco suites: CleanRL's recipe (mujoco) and rl-zoo3's tuned entries (mujoco-zoo); each MuJoCo v5
task trains a few updates on both engines (jax: the host path)."""

import pytest

from clipdecay import rundir
from clipdecay.engines import get_check_spec, get_train
from clipdecay.schedules import ExponentialClip, LinearClip
from clipdecay.spec import load_suite

TASKS = ["Hopper-v5", "Walker2d-v5", "HalfCheetah-v5"]
TINY = {"n_steps": 64, "batch_size": 32, "n_epochs": 2, "total_timesteps": 128, "eval_freq": 128, "eval_episodes": 1}


def test_the_mujoco_suite_is_cleanrl_s_recipe() -> None:
    """cleanrl/ppo_continuous_action.py's Args, as the suite file maps them onto RunSpec fields."""
    suite = load_suite("mujoco")
    assert suite.tasks == tuple(TASKS) and suite.schedules == ("constant", "linear", "exponential")
    for spec in suite.expand(seeds=[0]):
        assert (spec.n_envs, spec.n_steps, spec.n_steps // spec.batch_size, spec.n_epochs) == (1, 2048, 32, 10)
        assert spec.learning_rate == LinearClip(3e-4) and spec.learning_rate(0.0) == 0.0  # anneal_lr, to 0
        assert (spec.gamma, spec.gae_lambda, spec.clip_range.initial, spec.clip_range_vf) == (0.99, 0.95, 0.2, 0.2)
        assert spec.value_clip_loss == "max"  # clip_vloss: the larger of the clipped and unclipped losses
        assert (spec.ent_coef, spec.max_grad_norm, spec.vf_coef) == (0.0, 0.5, 0.25)  # 0.5 x CleanRL's 0.5 * mse
        assert (spec.net_arch_pi, spec.net_arch_vf) == ([64, 64], [64, 64])
        assert spec.activation == "tanh" and spec.ortho_init
        assert spec.normalize_obs and spec.normalize_reward and not spec.bootstrap_timeouts
        assert spec.normalize_reward_reset == "termination"  # Gymnasium's NormalizeReward: not at a cut
        assert spec.total_timesteps == 1_000_000
    assert suite.seeds == 10 and suite.engine == "jax"
    for spec in suite.expand(seeds=[0]):
        get_check_spec("jax")(spec)
        sb3_spec = spec.model_copy(update={"engine": "sb3"})
        with pytest.raises(ValueError, match="--set value_clip_loss=clipped"):
            get_check_spec("sb3")(sb3_spec)  # SB3 has no other value loss
        get_check_spec("sb3")(sb3_spec.with_overrides({"value_clip_loss": "clipped"}))


def test_the_zoo_suite_is_rl_zoo3_s_tuned_ppo() -> None:
    suite = load_suite("mujoco-zoo")
    assert suite.tasks == tuple(TASKS) and suite.schedules == ("constant", "linear", "exponential")
    hopper = suite.spec("Hopper-v5", "exponential", 0)
    assert hopper.clip_range == ExponentialClip(0.2, alpha=0.99)  # its tuned clip_range
    assert (hopper.n_steps, hopper.batch_size, hopper.gamma, hopper.learning_rate) == (512, 32, 0.999, 9.80828e-05)
    assert hopper.bootstrap_timeouts and hopper.normalize_obs and hopper.normalize_reward
    assert suite.spec("Walker2d-v5", "linear", 0).net_arch_pi == [64, 64]  # the zoo gives it no policy_kwargs
    for engine in ("sb3", "jax"):
        for spec in suite.expand(seeds=[0], engine=engine):
            get_check_spec(engine)(spec)


# sb3: every suite and task. jax (the host path: seconds of compiling each): every task on the mujoco
# suite (tanh, orthogonal init), and the zoo's Hopper-v5 (relu, default init, timeouts bootstrapped);
# the zoo's other two mix those settings. The suite tests above check every jax spec of both suites.
SMOKES = [
    *((suite, env_id, "sb3") for suite in ("mujoco", "mujoco-zoo") for env_id in TASKS),
    *(pytest.param("mujoco", env_id, "jax", marks=pytest.mark.slow) for env_id in TASKS),
    pytest.param("mujoco-zoo", "Hopper-v5", "jax", marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("suite", "env_id", "engine"), SMOKES)
def test_smoke(tmp_path, suite, env_id, engine) -> None:
    sb3_value_loss = {"value_clip_loss": "clipped"} if (suite, engine) == ("mujoco", "sb3") else {}
    spec = load_suite(suite).spec(env_id, "exponential", 0, {**TINY, **sb3_value_loss}, engine=engine)
    get_train(engine)(spec, spec.run_dir(tmp_path))
    directory = spec.run_dir(tmp_path)
    assert rundir.read_result(directory)["status"] == "done"
    updates = rundir.read_updates(directory)
    assert list(updates["timestep"]) == [64, 128]
    schedule = spec.clip_range
    assert list(updates["clip_range"]) == pytest.approx([schedule(p) for p in updates["progress_remaining"]])
    assert len(rundir.read_evaluations(directory)) == 1
    assert (directory / rundir.MODEL_FILE).exists() and (directory / rundir.VECNORMALIZE_FILE).exists()
