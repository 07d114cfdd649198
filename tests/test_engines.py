"""What the engines share: SB3's TensorBoard scalars side by side, and spec errors before anything is made."""

import pytest

from clipdecay import rundir
from clipdecay.cli import main

# What SB3's PPO writes to TensorBoard (OnPolicyAlgorithm.dump_logs, PPO.train); train/std too, for
# a Gaussian policy
SB3_SCALARS = {
    "rollout/ep_rew_mean",
    "rollout/ep_len_mean",
    "time/fps",
    "train/clip_range",
    "train/clip_fraction",
    "train/approx_kl",
    "train/entropy_loss",
    "train/policy_gradient_loss",
    "train/value_loss",
    "train/explained_variance",
    "train/learning_rate",
    "train/loss",
}


@pytest.mark.slow
def test_tensorboard_shows_both_engines_side_by_side(tmp_path) -> None:
    pytest.importorskip("tensorboard", reason="tensorboard is installed by `make` (the tensorboard extra)")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tensorboard = tmp_path / "tb"
    args = ["train", "--env", "CartPole-v1", "--schedule", "linear", "--seed", "0", "--timesteps", "1024"]
    scalars = {}
    for engine in ("sb3", "jax"):
        out = tmp_path / "runs"
        assert main([*args, "--engine", engine, "--set", "eval_freq=0", "--out", str(out), "--quiet",
                     "--tensorboard", str(tensorboard)]) == 0  # fmt: skip
        folder = tensorboard / f"paper_{engine}_CartPole-v1_linear_seed0_1"  # SB3's <tb_log_name>_<n>
        events = EventAccumulator(str(folder)).Reload()
        scalars[engine] = {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}
    sb3, jax = scalars["sb3"], scalars["jax"]
    assert SB3_SCALARS <= set(jax) and set(jax) == set(sb3)

    rollout = 8 * 32  # the paper's CartPole: 8 envs x 32 steps, 4 updates
    for tag in sb3:  # the x axis is env steps (num_timesteps), the same for both engines
        assert [step for step, _ in jax[tag]] == [step for step, _ in sb3[tag]], tag
    assert [step for step, _ in jax["rollout/ep_rew_mean"]] == [rollout * k for k in (1, 2, 3, 4)]
    # SB3 dumps update k's train/* with rollout k + 1, and never the last update's
    assert [step for step, _ in jax["train/clip_range"]] == [rollout * k for k in (2, 3, 4)]
    for tag in ("train/clip_range", "train/learning_rate"):  # the schedules, at the same progress
        assert [value for _, value in jax[tag]] == pytest.approx([value for _, value in sb3[tag]], rel=1e-5)
    jax_run = tmp_path / "runs/paper/jax/CartPole-v1/linear/seed_0"
    entropies = rundir.read_updates(jax_run)["entropy"][:3]  # updates 1 to 3
    assert [value for _, value in jax["train/entropy_loss"]] == pytest.approx([-entropy for entropy in entropies])
    assert jax["rollout/ep_len_mean"] == jax["rollout/ep_rew_mean"]  # CartPole: +1 per step
    result = rundir.read_result(jax_run)
    assert jax["rollout/ep_rew_mean"][-1][1] == pytest.approx(result["last100"])


@pytest.mark.parametrize("command", ["train", "run"])
@pytest.mark.parametrize(
    ("engine", "setting", "field"),
    [
        ("sb3", "use_sde=true", "use_sde"),  # gSDE on CartPole's discrete actions
        ("jax", "use_sde=true", "use_sde"),
        ("jax", "batch_size=100", "batch_size"),  # does not divide the rollout of 256
    ],
)
def test_a_spec_the_engine_cannot_run_is_an_error_before_anything_is_made(
    tmp_path, capsys, command, engine, setting, field
) -> None:
    where = ["train", "--env", "CartPole-v1", "--schedule", "linear", "--seed", "0"] if command == "train" else [
        "run", "quick", "--seed-list", "0"
    ]  # fmt: skip
    assert main([*where, "--engine", engine, "--set", setting, "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("clipdecay: error:") and err.count("\n") == 1 and f"{field}:" in err
    assert not any(tmp_path.iterdir())  # no run directory, no spec.json, no result.json


SCHEDULES = {
    "linear-to-0.1": "{type: linear, initial: 0.2, final: 0.1}",
    "exponential-0.95-to-0": "{type: exponential, initial: 0.2, alpha: 0.95, final: 0.0}",
    "cosine": "{type: cosine, initial: 0.2}",
    "step": "{type: step, initial: 0.2, at: [0.3, 0.6], values: [0.1, 0.04]}",
}


def _train_both(tmp_path, setting: str, timesteps: int) -> dict:
    updates = {}
    for engine in ("sb3", "jax"):
        args = ["train", "--env", "CartPole-v1", "--schedule", "linear", "--seed", "0", "--engine", engine]
        out = tmp_path / engine
        assert main([*args, "--timesteps", str(timesteps), "--set", "eval_freq=0", "--set", setting,
                     "--set", "learning_rate=1.0e-3", "--out", str(out), "--quiet"]) == 0  # fmt: skip
        updates[engine] = rundir.read_updates(out / f"paper/{engine}/CartPole-v1/linear/seed_0")
    return updates


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCHEDULES))
def test_both_engines_use_the_same_clip_range_at_every_update(tmp_path, name) -> None:
    updates = _train_both(tmp_path, f"clip_range={SCHEDULES[name]}", 8 * 32 * 5)  # 5 updates
    sb3, jax = updates["sb3"], updates["jax"]
    assert list(jax["progress_remaining"]) == pytest.approx(list(sb3["progress_remaining"]), abs=1e-7)
    assert list(jax["clip_range"]) == pytest.approx(list(sb3["clip_range"]), rel=1e-6, abs=1e-7)
    assert len(set(sb3["clip_range"].round(6))) > 1  # it moved


def test_kl_adaptive_above_its_band_shrinks_by_the_factor_down_to_the_bound(tmp_path) -> None:
    # a band of [0, 0]: every update's KL (> 0 after the first of the 20 epochs; a constant learning rate,
    # so the last update moves the policy too) is above it
    setting = "clip_range={type: kl-adaptive, initial: 0.2, kl_low: 0, kl_high: 0, factor: 2, minimum: 0.03}"
    updates = _train_both(tmp_path, setting, 8 * 32 * 5)
    for engine, table in updates.items():
        assert (table["approx_kl"] > 0).all(), engine
        assert list(table["clip_range"]) == pytest.approx([0.2, 0.1, 0.05, 0.03, 0.03], rel=1e-6), engine


def test_kl_adaptive_below_its_band_grows_up_to_the_bound(tmp_path) -> None:
    setting = "clip_range={type: kl-adaptive, initial: 0.2, kl_low: 1.0e+6, kl_high: 1.0e+6, factor: 1.5, maximum: 0.4}"
    updates = _train_both(tmp_path, setting, 8 * 32 * 4)
    for engine, table in updates.items():
        assert list(table["clip_range"]) == pytest.approx([0.2, 0.3, 0.4, 0.4], rel=1e-6), engine


@pytest.mark.filterwarnings("ignore:.*CartPole-v0 is out of date")
def test_group_key_says_which_specs_share_one_program() -> None:
    """jax specs that differ only in seed, schedule and clip_range share a key, on a JAX env and on a
    host-stepped one alike; an sb3 spec (no train_group) has none."""
    from clipdecay.engines import group_key
    from clipdecay.spec import load_suite

    suite = load_suite("quick")
    key = group_key(suite.spec("CartPole-v1", "constant", 0, engine="jax"))
    assert key is not None and key == group_key(suite.spec("CartPole-v1", "linear", 3, engine="jax"))
    assert group_key(suite.spec("CartPole-v1", "constant", 0, {"n_epochs": 3}, engine="jax")) != key
    host = group_key(suite.spec("CartPole-v0", "constant", 0, engine="jax"))
    assert host not in (None, key) and host == group_key(suite.spec("CartPole-v0", "linear", 1, engine="jax"))
    assert group_key(suite.spec("CartPole-v1", "constant", 0)) is None  # sb3


def test_the_table_names_every_engine_and_each_keeps_its_protocol() -> None:
    """``ENGINE_TABLE`` has an entry for every engine a spec may name; the jax engine trains groups, the
    sb3 engine does not (so the runner calls its ``train`` once per spec)."""
    from clipdecay.engines import ENGINE_TABLE, engine, get_train_group
    from clipdecay.engines.base import GroupEngine
    from clipdecay.spec import ENGINES

    assert list(ENGINE_TABLE) == list(ENGINES)
    for name in ENGINES:
        loaded = engine(name)
        assert callable(loaded.check_spec) and callable(loaded.train), name
    assert isinstance(engine("jax"), GroupEngine) and get_train_group("jax") is engine("jax").train_group
    assert not isinstance(engine("sb3"), GroupEngine) and get_train_group("sb3") is None
    with pytest.raises(ValueError, match="engine: expected one of"):
        engine("torchrl")
