"""engines/jax/driver.py: run directories, determinism, groups, chunked calls, checks, learning."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from stable_baselines3 import PPO

from clipdecay import rundir
from clipdecay.analysis.load import load_run_dir
from clipdecay.cli import main
from clipdecay.engines.jax import check_spec, ppo, train, train_group
from clipdecay.spec import load_suite
from jax_specs import CARTPOLE, jax_spec

# --- run directories ----------------------------------------------------------------------------


SMOKE = {
    "CartPole-v1": CARTPOLE,
    "Pendulum-v0": {"n_steps": 128, "total_timesteps": 2048, "eval_freq": 1024, "eval_episodes": 1},
    "HopperBulletEnv-v0": {"n_steps": 32, "n_epochs": 2, "total_timesteps": 1024, "eval_freq": 512, "eval_episodes": 1},
}


def check_run_dir(directory, spec) -> pd.DataFrame:
    result = rundir.read_result(directory)
    assert result["status"] == "done", result
    rollout = spec.n_steps * spec.n_envs
    updates = rundir.read_updates(directory)
    assert tuple(updates.columns) == rundir.UPDATE_COLUMNS
    n = -(-spec.total_timesteps // rollout)
    assert list(updates["update"]) == list(range(1, n + 1))
    assert list(updates["timestep"]) == [rollout * k for k in range(1, n + 1)]
    progress = 1 - updates["timestep"] / spec.total_timesteps
    np.testing.assert_allclose(updates["progress_remaining"], progress, rtol=1e-6)
    schedule = spec.clip_range
    np.testing.assert_allclose(updates["clip_range"], [schedule(p) for p in progress], rtol=1e-5, atol=1e-7)
    assert updates["clip_fraction"].between(0, 1).all()
    monitor = rundir.read_monitor(directory)
    assert list(monitor.columns) == ["r", "l", "t", "timestep", "env"]
    assert monitor["timestep"].max() <= result["total_timesteps"] == n * rollout
    assert set(monitor["env"]) <= set(range(spec.n_envs)) and len(monitor) == result["episodes"]
    assert result["mean_all"] == pytest.approx(monitor["r"].mean())
    assert result["last100"] == pytest.approx(monitor["r"].iloc[-100:].mean())
    evaluations = rundir.read_evaluations(directory)
    every = max(spec.eval_freq // spec.n_envs, 1) * spec.n_envs
    expected = [t for t in range(every, n * rollout + 1, every) for _ in range(spec.eval_episodes)]
    assert list(evaluations["timestep"]) == expected
    stored = json.loads((directory / "spec.json").read_text())
    assert stored["spec"] == spec.to_json()
    assert {"python", "clipdecay", "jax", "jaxlib", "gymnax", "optax", "flax", "gymnasium", "numpy"} <= set(
        stored["versions"]
    )
    run = load_run_dir(directory)  # the analysis reads it as it reads sb3 runs
    assert run.engine == "jax" and run.env_id == spec.env_id and len(run.episodes) == len(monitor)
    model = PPO.load(directory / rundir.MODEL_FILE, device="cpu")  # the policy, as an SB3 model
    assert model.num_timesteps == result["total_timesteps"] and model.use_sde == spec.use_sde
    normalizes = spec.normalize_obs or spec.normalize_reward
    assert (directory / rundir.VECNORMALIZE_FILE).exists() == normalizes
    return monitor


@pytest.mark.parametrize("env_id", list(SMOKE))
@pytest.mark.slow
def test_smoke_writes_a_complete_run_directory(tmp_path, env_id) -> None:
    spec = jax_spec(env_id, "exponential", **SMOKE[env_id])
    directory = spec.run_dir(tmp_path)
    train(spec, directory)
    monitor = check_run_dir(directory, spec)
    if env_id == "CartPole-v1":
        assert (monitor["r"] == monitor["l"]).all()
    if env_id == "Pendulum-v0":
        assert (monitor["l"] == 200).all()


@pytest.mark.slow
def test_same_seed_same_numbers_other_seed_other_numbers(tmp_path) -> None:
    spec = jax_spec("CartPole-v1", seed=3, **CARTPOLE)
    train(spec, tmp_path / "a")
    train(spec, tmp_path / "b")
    train(spec.model_copy(update={"seed": 4}), tmp_path / "c")
    columns = ["r", "l", "timestep", "env"]
    a, b, c = (rundir.read_monitor(tmp_path / name)[columns] for name in "abc")
    pd.testing.assert_frame_equal(a, b)
    assert not a.equals(c)
    same = [col for col in rundir.UPDATE_COLUMNS if col != "fps"]
    pd.testing.assert_frame_equal(rundir.read_updates(tmp_path / "a")[same], rundir.read_updates(tmp_path / "b")[same])
    pd.testing.assert_frame_equal(rundir.read_evaluations(tmp_path / "a"), rundir.read_evaluations(tmp_path / "b"))


@pytest.mark.slow
def test_evaluation_never_changes_training(tmp_path) -> None:
    with_eval = jax_spec("CartPole-v1", **CARTPOLE)
    train(with_eval, tmp_path / "eval")
    train(with_eval.model_copy(update={"eval_freq": 0}), tmp_path / "plain")
    columns = ["r", "l", "timestep", "env"]
    pd.testing.assert_frame_equal(
        rundir.read_monitor(tmp_path / "eval")[columns], rundir.read_monitor(tmp_path / "plain")[columns]
    )
    assert rundir.read_evaluations(tmp_path / "plain") is None


@pytest.mark.slow
def test_group_members_equal_single_runs(tmp_path) -> None:
    specs = [
        jax_spec("CartPole-v1", schedule, seed, **CARTPOLE) for schedule in ("linear", "constant") for seed in (0, 1)
    ]
    rows = []
    # 16 updates as calls of 5, 5, 5 and 1 (a partial last chunk); the single runs make one call of 16
    group_dirs = [tmp_path / "group" / f"{s.schedule}_{s.seed}" for s in specs]
    train_group(specs, group_dirs, progress=rows.append, updates_per_call=5)
    assert len(rows) == 16 and rows[-1]["members"] == 4 and rows[-1]["timestep"] == 4096
    assert [row["update"] for row in rows] == list(range(1, 17))
    assert rows[-1]["total_timesteps"] == 4096 and rows[-1]["fps"] > 0
    columns = ["r", "l", "timestep", "env"]
    for spec in specs:
        name = f"{spec.schedule}_{spec.seed}"
        train(spec, tmp_path / "single" / name)
        check_run_dir(tmp_path / "group" / name, spec)
        group, single = (rundir.read_monitor(tmp_path / kind / name)[columns] for kind in ("group", "single"))
        pd.testing.assert_frame_equal(group, single)
        evaluations = [rundir.read_evaluations(tmp_path / kind / name) for kind in ("group", "single")]
        pd.testing.assert_frame_equal(*evaluations)
        assert rundir.read_updates(tmp_path / "group" / name)["clip_range"].iloc[-1] == pytest.approx(
            spec.clip_range(0.0), abs=1e-7
        )


@pytest.mark.slow
@pytest.mark.parametrize(
    ("suite", "env_id", "overrides"),
    [
        # the paper's PyBullet settings: 16 envs, TimeFeatureWrapper, VecNormalize, gSDE resampled every 4 steps
        ("paper", "HopperBulletEnv-v0", SMOKE["HopperBulletEnv-v0"]),
        # CleanRL's recipe: one env, the value clip, cuts terminal; 2 evaluations of 2 episodes of up to 1,000 steps
        ("mujoco", "Hopper-v5", {"n_steps": 256, "batch_size": 64, "n_epochs": 2, "total_timesteps": 1024,
                                 "eval_freq": 512, "eval_episodes": 2}),
    ],
)
def test_host_group_members_equal_single_runs_to_rounding(tmp_path, suite, env_id, overrides) -> None:
    """A host-stepped group (one vmapped policy step and update for all members) gives each member the
    run its single run gives, to float32 rounding: a batched call rounds differently from an
    unbatched one (docs/jax_engine.md, "Is a run its spec?"), so episodes end at the same steps with
    returns equal to 1e-5, and each update's numbers agree to 1e-3; another seed gives other runs."""
    specs = [
        load_suite(suite).spec(env_id, schedule, seed, overrides, engine="jax")
        for schedule, seed in (("linear", 0), ("constant", 1))
    ]
    rows = []
    group_dirs = [tmp_path / "group" / f"{s.schedule}_{s.seed}" for s in specs]
    train_group(specs, group_dirs, progress=rows.append)
    n_updates = -(-specs[0].total_timesteps // (specs[0].n_steps * specs[0].n_envs))
    assert [row["update"] for row in rows] == list(range(1, n_updates + 1)) and rows[-1]["members"] == 2
    monitors = []
    for spec, group_dir in zip(specs, group_dirs, strict=True):
        single_dir = tmp_path / "single" / group_dir.name
        train(spec, single_dir)
        monitors.append(check_run_dir(group_dir, spec))
        group, single = (rundir.read_monitor(d) for d in (group_dir, single_dir))
        assert list(group["l"]) == list(single["l"]) and list(group["timestep"]) == list(single["timestep"])
        np.testing.assert_allclose(group["r"], single["r"], rtol=1e-5)
        group, single = (rundir.read_evaluations(d) for d in (group_dir, single_dir))
        assert list(group["timestep"]) == list(single["timestep"]) and list(group["length"]) == list(single["length"])
        np.testing.assert_allclose(group["return"], single["return"], rtol=1e-4)
        group, single = (rundir.read_updates(d) for d in (group_dir, single_dir))
        for column in ("timestep", "progress_remaining", "clip_range", "learning_rate"):
            assert list(group[column]) == list(single[column]), column
        losses = ["approx_kl", "entropy", "policy_loss", "value_loss", "explained_variance"]
        np.testing.assert_allclose(group[losses].iloc[0], single[losses].iloc[0], rtol=1e-3)
    assert not monitors[0]["r"].equals(monitors[1]["r"]), "two seeds gave the same episodes"


@pytest.mark.slow
def test_a_host_member_whose_env_raises_fails_alone(tmp_path) -> None:
    """In a host-stepped group, the member whose simulator raises is failed with its error, and the
    other members train to the end."""
    import grid_envs

    task = {"n_envs": 1, "n_steps": 128, "batch_size": 64, "n_epochs": 1, "total_timesteps": 512, "eval_freq": 0}
    suite = load_suite("quick")
    specs = [suite.spec(grid_envs.SEED_1_EXPLODING, "constant", seed, task, engine="jax") for seed in (1, 0)]
    dirs = [tmp_path / str(spec.seed) for spec in specs]
    train_group(specs, dirs)
    failed, done = (rundir.read_result(d) for d in dirs)
    assert failed["status"] == "failed" and "simulator blew up" in failed["error"]
    assert done["status"] == "done" and done["total_timesteps"] == 512


# Pendulum-v0 with VecNormalize (the evaluations use the statistics of their step) and gSDE: 7 updates
# of 2 x 64 steps, an evaluation every 40 vector steps, so some rollouts hold two of them
CHUNKED = {
    "n_steps": 64,
    "n_envs": 2,
    "batch_size": 64,
    "n_epochs": 2,
    "total_timesteps": 7 * 128,
    "eval_freq": 80,
    "eval_episodes": 1,
    "normalize_obs": True,
    "normalize_reward": True,
    "use_sde": True,
    "sde_sample_freq": 16,
}


@pytest.mark.slow
def test_chunked_calls_write_the_files_of_one_update_per_call(tmp_path) -> None:
    """K updates per compiled call (here 3, 3 and a partial 1) write exactly what one update per call
    writes: the same program per update, scanned, so XLA computes the same float32 numbers (exact
    equality, checked so; a tolerance would be needed only if XLA fused the scanned body differently)."""
    spec = jax_spec("Pendulum-v0", "exponential", 2, **CHUNKED)
    for k in (1, 3):
        train(spec, tmp_path / f"k{k}", updates_per_call=k)
    check_run_dir(tmp_path / "k3", spec)
    one, three = tmp_path / "k1", tmp_path / "k3"
    same = [col for col in rundir.UPDATE_COLUMNS if col != "fps"]
    pd.testing.assert_frame_equal(rundir.read_updates(one)[same], rundir.read_updates(three)[same], check_exact=True)
    columns = ["r", "l", "timestep", "env"]
    monitors = [rundir.read_monitor(directory)[columns] for directory in (one, three)]
    pd.testing.assert_frame_equal(*monitors, check_exact=True)
    evaluations = rundir.read_evaluations(three)
    pd.testing.assert_frame_equal(rundir.read_evaluations(one), evaluations, check_exact=True)
    per_update = (evaluations["timestep"] - 1) // (spec.n_steps * spec.n_envs)
    assert per_update.value_counts().max() == 2  # a rollout with two evaluation points
    assert rundir.read_result(one)["last100"] == rundir.read_result(three)["last100"]


@pytest.mark.slow
def test_members_that_go_non_finite_in_a_chunk_stop_at_that_update(tmp_path) -> None:
    """A learning rate that jumps to 1e30 after 30% of training (update 3 of 8) makes the parameters NaN
    in the middle of the first call of 4: rows and episodes up to and including update 3 are written,
    nothing of update 4, each member is failed, and with every member failed the group stops and raises."""
    rate = {"type": "step", "initial": 1e-3, "at": [0.3], "values": [1e30]}
    specs = [
        jax_spec("CartPole-v1", "constant", seed, total_timesteps=8 * 256, eval_freq=256, eval_episodes=1,
                 learning_rate=rate)
        for seed in (0, 1)
    ]  # fmt: skip
    with pytest.raises(FloatingPointError, match="not finite after update 3"):
        train_group(specs, [tmp_path / "0", tmp_path / "1"], updates_per_call=4)
    for seed in "01":
        result = rundir.read_result(tmp_path / seed)
        assert result["status"] == "failed" and "not finite after update 3" in result["error"]
        assert rundir.read_updates(tmp_path / seed)["update"].tolist() == [1, 2, 3]
        assert 512 < rundir.read_monitor(tmp_path / seed)["timestep"].max() <= 768
        assert rundir.read_evaluations(tmp_path / seed)["timestep"].tolist() == [256, 512]  # not the failed one's


@pytest.mark.parametrize(("n_steps", "every"), [(2048, 1250), (32, 128), (64, 40), (3, 2), (5, 1), (16, 16)])
def test_the_plans_hold_evalcallbacks_schedule(n_steps, every) -> None:
    """Every vector step count that is a multiple of ``every`` is in exactly one slot of its update's
    plan, with its step in the rollout; the padding slots of a last, partial chunk plan nothing."""
    from clipdecay.engines.jax.driver import update_plans

    n_updates, k = 7, 3
    slots = -(-n_steps // every)
    planned = []
    for start in range(0, n_updates, k):
        plans = update_plans(start, k, n_updates, n_steps, every, slots)
        assert plans.active.tolist() == [start + slot < n_updates for slot in range(k)]
        assert not plans.eval_on[~plans.active].any()
        for slot, j in zip(*np.nonzero(plans.eval_on), strict=True):
            index = start + slot
            planned.append((index, int(plans.eval_step[slot, j]), int(plans.eval_call[slot, j])))
    expected = [
        (index, step, index * n_steps + step + 1)
        for index in range(n_updates)
        for step in range(n_steps)
        if (index * n_steps + step + 1) % every == 0
    ]
    assert planned == expected


def test_the_plans_stay_unbatched_so_the_conds_branch() -> None:
    """Under ``vmap`` a ``lax.cond`` on a batched predicate becomes a select that computes both branches:
    every evaluation (and every padding slot's update) would run on every update. The plans are
    passed unbatched, so each cond of the chunk keeps a scalar predicate."""
    from clipdecay.engines.jax.adapters import config_from_spec, eval_key, member_of
    from clipdecay.engines.jax.driver import update_plans
    from clipdecay.engines.jax.envs import make_jax_env

    specs = [jax_spec("CartPole-v1", "linear", seed, eval_freq=1024) for seed in (0, 1)]
    env = make_jax_env("CartPole-v1")
    config = config_from_spec(specs[0], env.observation_size, True, env.n_actions, (), ())
    program = ppo.make_train(config, env, eval_episodes=2)
    stack = lambda items: jax.tree.map(lambda *xs: jnp.stack(xs), *items)  # noqa: E731
    members = stack([member_of(s) for s in specs])
    runners = jax.eval_shape(jax.vmap(program.init), members)
    keys = stack([eval_key(s) for s in specs])
    plans = update_plans(0, 3, 10, config.n_steps, 128, 1)
    jaxpr = jax.make_jaxpr(jax.vmap(program.chunk, in_axes=(0, 0, 0, None)))(runners, members, keys, plans)

    def primitives(jaxpr):
        for eqn in jaxpr.eqns:
            yield eqn
            for param in eqn.params.values():
                for sub in param if isinstance(param, (list, tuple)) else [param]:
                    inner = getattr(sub, "jaxpr", sub)
                    if hasattr(inner, "eqns"):
                        yield from primitives(inner)

    conds = [eqn for eqn in primitives(jaxpr.jaxpr) if eqn.primitive.name == "cond"]
    assert len(conds) == 2  # the padding slot's, the evaluation slot's
    assert all(eqn.invars[0].aval.shape == () for eqn in conds)


NEW_KINDS = {
    "cosine": {"type": "cosine", "initial": 0.2, "final": 0.05},
    "step": {"type": "step", "initial": 0.2, "at": [0.4, 0.7], "values": [0.1, 0.05]},
    "exponential-final": {"type": "exponential", "initial": 0.2, "alpha": 0.95, "final": 0.1},
    "kl-adaptive": {"type": "kl-adaptive", "initial": 0.2, "kl_low": 0.0, "kl_high": 0.001, "factor": 1.5},
}


@pytest.mark.slow
def test_a_group_mixing_schedule_kinds_equals_single_runs(tmp_path) -> None:
    tiny = {"total_timesteps": 1024, "eval_freq": 0}  # 4 updates of 8 x 32
    specs = [jax_spec("CartPole-v1", "linear", 0, clip_range=clip, **tiny) for clip in NEW_KINDS.values()]
    train_group(specs, [tmp_path / "group" / name for name in NEW_KINDS])
    same = [col for col in rundir.UPDATE_COLUMNS if col != "fps"]
    for name, spec in zip(NEW_KINDS, specs, strict=True):
        train(spec, tmp_path / "single" / name)
        columns = ["r", "l", "timestep", "env"]
        monitors = [rundir.read_monitor(tmp_path / kind / name)[columns] for kind in ("group", "single")]
        pd.testing.assert_frame_equal(*monitors)
        group, single = (rundir.read_updates(tmp_path / kind / name)[same] for kind in ("group", "single"))
        pd.testing.assert_frame_equal(group, single, rtol=1e-4, atol=1e-6)  # vmapped float32 sums: last bits
        pd.testing.assert_series_equal(group["clip_range"], single["clip_range"], rtol=1e-6)
        if name != "kl-adaptive":
            schedule = spec.clip_range
            expected = [schedule(p) for p in group["progress_remaining"]]
            np.testing.assert_allclose(group["clip_range"], expected, rtol=1e-6)
    assert rundir.read_updates(tmp_path / "group" / "step")["clip_range"].round(6).tolist() == [0.2, 0.1, 0.05, 0.05]


def test_group_rejects_members_that_differ_in_more_than_seed_and_schedule(tmp_path) -> None:
    a = jax_spec("CartPole-v1", **CARTPOLE)
    b = a.with_overrides({"n_epochs": 3})
    with pytest.raises(ValueError, match="n_epochs"):
        train_group([a, b], [tmp_path / "a", tmp_path / "b"])
    assert not (tmp_path / "a").exists()  # checked before any work


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"batch_size": 100}, "batch_size"),
        ({"use_sde": True}, "use_sde"),
        ({"clip_range.initial": 1e39}, "clip_range"),
        ({"time_feature": True}, "time_feature"),  # a JAX env has no TimeFeatureWrapper
    ],
)
def test_fields_the_engine_cannot_honour_are_named(overrides, field) -> None:
    with pytest.raises(ValueError, match=field):
        check_spec(jax_spec("CartPole-v1", **overrides))


def test_other_engines_are_refused() -> None:
    with pytest.raises(ValueError, match="engine"):
        check_spec(load_suite("paper").spec("CartPole-v1", "linear", 0))


@pytest.mark.slow
def test_cli_trains_with_the_jax_engine(tmp_path) -> None:
    args = ["train", "--engine", "jax", "--env", "CartPole-v1", "--schedule", "linear", "--seed", "0"]
    assert main([*args, "--timesteps", "4096", "--quiet", "--out", str(tmp_path)]) == 0
    assert rundir.is_done(tmp_path / "paper" / "jax" / "CartPole-v1" / "linear" / "seed_0")


@pytest.mark.slow
def test_cartpole_learns(tmp_path) -> None:
    # the paper's CartPole settings with half the budget; a random policy averages about 22
    spec = jax_spec("CartPole-v1", "linear", 0, total_timesteps=50_000, eval_freq=0)
    train(spec, tmp_path)
    assert rundir.read_result(tmp_path)["last100"] > 150


@pytest.mark.slow
def test_an_error_that_stops_a_group_fails_every_member(tmp_path) -> None:
    specs = [jax_spec("CartPole-v1", "linear", seed, **CARTPOLE) for seed in (0, 1)]

    def progress(row) -> None:
        if row["update"] == 2:
            raise RuntimeError("stopped by the progress callback")

    with pytest.raises(RuntimeError, match="stopped"):
        train_group(specs, [tmp_path / "0", tmp_path / "1"], progress=progress)
    for seed in "01":
        result = rundir.read_result(tmp_path / seed)
        assert result["status"] == "failed" and "stopped by the progress callback" in result["error"]
        assert len(rundir.read_updates(tmp_path / seed)) == 2  # what was logged stays


# a discrete and a continuous policy: Acrobot-v1's programs are CartPole-v1's networks at other sizes
@pytest.mark.parametrize("env_id", ["CartPole-v1", "Pendulum-v0"])
@pytest.mark.slow
def test_no_compiled_program_runs_a_batched_lapack_kernel(env_id) -> None:
    """The deadlock of docs/jax_engine.md ("The hang"), kept out by construction.

    A batched LAPACK kernel (flax's orthogonal init is a QR, and under ``vmap`` a batched one) is split
    over XLA's intra-op pool by jaxlib 0.10.x while the pool thread that called it blocks; two at once
    on a 2-thread pool wait for each other for good. So the group's chunk has no LAPACK call, and the
    init, compiled for one member, runs each QR on a single matrix (rank 2, which jaxlib runs inline).
    """
    import re

    from clipdecay.engines.jax.adapters import config_from_spec
    from clipdecay.engines.jax.driver import _compiled
    from clipdecay.engines.jax.envs import make_jax_env

    env = make_jax_env(env_id)
    action_dim = env.n_actions if env.discrete else len(env.action_low)
    spec = load_suite("paper").spec(env_id, "constant", 0, engine="jax")
    config = config_from_spec(spec, env.observation_size, env.discrete, action_dim, env.action_low, env.action_high)
    init, chunk = _compiled(config, env_id, 3, 2, 1, 2)  # 3 members, 2 updates per call, evaluation on
    lapack = re.compile(r'custom_call_target="lapack_\w+".*?operand_layout_constraints=\{\w+\[([\d,]*)\]')
    init_calls = [match.group(1) for match in lapack.finditer(init.as_text())]
    assert init_calls, "the orthogonal init should show its QR; has the init changed?"
    assert all(len(dims.split(",")) == 2 for dims in init_calls), f"batched LAPACK operands in init: {init_calls}"
    assert not lapack.search(chunk.as_text()), "the chunk of updates runs a LAPACK kernel"



def test_a_user_schedule_class_is_refused_by_name_before_training(tmp_path, capsys) -> None:
    args = ["train", "--env", "CartPole-v1", "--schedule", "linear", "--seed", "0", "--engine", "jax"]
    setting = "clip_range.type=user_schedules:SquareRootClip"
    assert main([*args, "--set", setting, "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "clip_range.type: user_schedules:SquareRootClip is a user's class, which only the sb3 engine runs" in err
    assert not any(tmp_path.iterdir())
    built_in = jax_spec("CartPole-v1", clip_range={"type": "clipdecay.schedules:CosineClip", "initial": 0.2})
    check_spec(built_in)  # a built-in type named by its path is data: the jax engine runs it
