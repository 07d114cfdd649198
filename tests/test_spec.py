"""Suites: the paper's hyperparameters as setup.md lists them, expansion, and errors that name the field."""

import re
import textwrap

import pytest

from clipdecay.spec import RunSpec, SpecError, load_suite, packaged_suites, parse_overrides

# setup.md, "Hyperparameters per environment": n_envs, total steps, n_steps, batch, epochs, gamma,
# gae_lambda, learning rate, eps0
PAPER = {
    "CartPole-v1": (8, 100_000, 32, 256, 20, 0.98, 0.8, {"type": "linear", "initial": 1e-3}, 0.2),
    "Pendulum-v0": (8, 2_000_000, 2048, 64, 10, 0.99, 0.95, 3e-4, 0.2),
    "Acrobot-v1": (16, 1_000_000, 256, 64, 4, 0.99, 0.94, 3e-4, 0.2),
    "HopperBulletEnv-v0": (16, 2_000_000, 512, 128, 20, 0.99, 0.92, 3e-5, 0.4),
    "Walker2DBulletEnv-v0": (16, 2_000_000, 512, 128, 20, 0.99, 0.92, 3e-5, 0.4),
    "HalfCheetahBulletEnv-v0": (16, 2_000_000, 512, 128, 20, 0.99, 0.9, 3e-5, 0.4),
}
PYBULLET = [env for env in PAPER if "Bullet" in env]


def test_packaged_suites() -> None:
    assert {"paper", "paper-modern", "quick"} <= set(packaged_suites())


@pytest.mark.parametrize("env_id", list(PAPER))
def test_paper_suite_matches_setup(env_id: str) -> None:
    n_envs, total, n_steps, batch, epochs, gamma, lam, lr, eps0 = PAPER[env_id]
    suite = load_suite("paper")
    for schedule in ("constant", "linear", "exponential"):
        spec = suite.spec(env_id, schedule, seed=3)
        assert (spec.n_envs, spec.total_timesteps, spec.n_steps, spec.batch_size, spec.n_epochs) == (
            n_envs,
            total,
            n_steps,
            batch,
            epochs,
        )
        assert (spec.gamma, spec.gae_lambda, spec.to_json()["learning_rate"]) == (gamma, lam, lr)
        assert spec.clip_range.initial == eps0 and spec.clip_range.type_name == schedule
        assert spec.bootstrap_timeouts is False
        assert (spec.eval_freq, spec.eval_episodes) == (10_000, 5)
        assert (spec.ent_coef, spec.vf_coef, spec.max_grad_norm, spec.normalize_advantage) == (0.0, 0.5, 0.5, True)
    assert suite.spec(env_id, "exponential", 0).clip_range.alpha == 0.99


@pytest.mark.parametrize("env_id", PYBULLET)
def test_paper_pybullet_settings(env_id: str) -> None:
    spec = load_suite("paper").spec(env_id, "linear", 0)
    assert spec.normalize_obs and spec.normalize_reward and spec.time_feature
    assert spec.use_sde and spec.sde_sample_freq == 4
    assert (spec.log_std_init, spec.ortho_init, spec.activation) == (-2.0, False, "relu")
    assert spec.net_arch_pi == spec.net_arch_vf == [256, 256]


def test_classic_control_settings() -> None:
    suite = load_suite("paper")
    acrobot = suite.spec("Acrobot-v1", "constant", 0)
    assert acrobot.normalize_obs and acrobot.normalize_reward and not acrobot.time_feature
    for env_id in ("CartPole-v1", "Pendulum-v0"):
        spec = suite.spec(env_id, "constant", 0)
        assert not (spec.normalize_obs or spec.normalize_reward or spec.time_feature or spec.use_sde)
        assert (spec.net_arch_pi, spec.activation, spec.ortho_init, spec.log_std_init) == ([64, 64], "tanh", True, 0.0)


def test_paper_modern_differs_only_in_bootstrapping() -> None:
    paper, modern = load_suite("paper"), load_suite("paper-modern")
    assert paper.tasks == modern.tasks and paper.schedules == modern.schedules
    for env_id in paper.tasks:
        a = paper.spec(env_id, "linear", 1).to_json()
        b = modern.spec(env_id, "linear", 1).to_json()
        assert {k for k in a if a[k] != b[k]} == {"suite", "bootstrap_timeouts"}
        assert b["bootstrap_timeouts"] is True


def test_quick_suite_is_paper_cartpole() -> None:
    quick = load_suite("quick")
    specs = quick.expand()
    assert len(specs) == 15 and {s.env_id for s in specs} == {"CartPole-v1"}
    assert sorted({s.seed for s in specs}) == [0, 1, 2, 3, 4]
    paper_spec = load_suite("paper").spec("CartPole-v1", "linear", 0).to_json()
    assert {k for k, v in quick.spec("CartPole-v1", "linear", 0).to_json().items() if paper_spec[k] != v} == {"suite"}


def test_expand_grid_and_run_dir(tmp_path) -> None:
    specs = load_suite("paper").expand(envs=["Acrobot-v1", "CartPole-v1"], schedules=["linear"], seeds=[7, 9])
    assert [(s.env_id, s.schedule, s.seed) for s in specs] == [
        ("Acrobot-v1", "linear", 7),
        ("Acrobot-v1", "linear", 9),
        ("CartPole-v1", "linear", 7),
        ("CartPole-v1", "linear", 9),
    ]
    assert specs[0].run_dir(tmp_path) == tmp_path / "paper" / "sb3" / "Acrobot-v1" / "linear" / "seed_7"


def test_spec_json_round_trip() -> None:
    spec = load_suite("paper").spec("HopperBulletEnv-v0", "exponential", 2)
    assert RunSpec(**spec.to_json()) == spec
    assert spec.clip_range(0.0) == pytest.approx(0.4 * 0.99**100)


@pytest.mark.parametrize("clip_range_vf", [None, 0.2])
def test_a_field_added_later_is_written_only_when_set(clip_range_vf) -> None:
    """A spec.json written before clip_range_vf existed lacks it; the same spec must still equal it."""
    spec = load_suite("paper").spec("CartPole-v1", "linear", 0, {"clip_range_vf": clip_range_vf})
    data = spec.to_json()
    assert ("clip_range_vf" in data) == (clip_range_vf is not None)
    assert RunSpec(**data) == spec and RunSpec(**data).clip_range_vf == clip_range_vf


def test_other_gymnasium_id_takes_defaults() -> None:
    spec = load_suite("paper").spec("MountainCarContinuous-v0", "linear", 0)
    assert (spec.n_envs, spec.n_steps, spec.batch_size, spec.clip_range.initial) == (1, 2048, 64, 0.2)


def test_overrides() -> None:
    suite = load_suite("paper")
    spec = suite.spec(
        "CartPole-v1",
        "exponential",
        0,
        parse_overrides(["total_timesteps=4096", "clip_range.alpha=0.95", "net_arch_pi=[32]"]),
    )
    assert spec.total_timesteps == 4096 and spec.clip_range.alpha == 0.95 and spec.net_arch_pi == [32]
    assert spec.clip_range(0.0) == pytest.approx(0.2 * 0.95**100)


@pytest.mark.parametrize(
    ("pairs", "message"),
    [
        (["n_steps=-5"], "--set n_steps: Input should be greater than 0"),
        (["n_stepz=5"], "--set n_stepz: unknown field"),
        (["gamma=abc"], "--set gamma: Input should be a valid number"),
        (["seed=3"], "grid coordinate"),
        (["total_timesteps"], "expected key=value"),
        (["clip_range.initial=-1"], "--set clip_range: initial: expected a value > 0, got -1"),
        (["batch_size=100000"], "larger than a rollout"),
        (["activation=sigmoid"], "--set activation: Input should be 'tanh' or 'relu'"),
        (["clip_range_vf=0"], "--set clip_range_vf: Input should be greater than 0"),
    ],
)
def test_bad_override_names_the_field(pairs, message) -> None:
    with pytest.raises(SpecError) as info:
        load_suite("paper").spec("CartPole-v1", "linear", 0, parse_overrides(pairs))
    assert message in str(info.value)


def write(tmp_path, text: str):
    path = tmp_path / "suite.yaml"
    path.write_text(textwrap.dedent(text))
    return path


GOOD = """
name: mine
schedules: {linear: {type: linear}}
defaults: {clip_range_initial: 0.2, total_timesteps: 5000}
tasks:
  CartPole-v1: {n_envs: 2, n_steps: 64}
"""


def test_suite_file(tmp_path) -> None:
    suite = load_suite(write(tmp_path, GOOD))
    assert [(s.env_id, s.n_envs, s.total_timesteps) for s in suite.expand(seeds=[0])] == [("CartPole-v1", 2, 5000)]


@pytest.mark.parametrize(
    ("replace", "message"),
    [
        (("n_envs: 2", "n_envs: 0"), "suite.yaml: tasks.CartPole-v1.n_envs: Input should be greater than 0"),
        (("n_envs: 2", "n_envz: 2"), "suite.yaml: tasks.CartPole-v1.n_envz: unknown field"),
        (("n_envs: 2", "n_envs: two"), "tasks.CartPole-v1.n_envs: Input should be a valid integer"),
        (("CartPole-v1", "CartPol-v1"), "unknown Gymnasium environment 'CartPol-v1'; did you mean CartPole-v1"),
        (("{type: linear}", "{type: sine}"), "tasks.CartPole-v1.clip_range: type: expected one of"),
        (("name: mine", "nam: mine"), "suite.yaml.nam: unknown field"),
        (("clip_range_initial: 0.2, ", ""), "clip_range_initial: missing"),
        (("tasks:", "tasks: [\n"), "not valid YAML"),
    ],
)
def test_bad_suite_file_names_file_and_field(tmp_path, replace, message) -> None:
    with pytest.raises(SpecError) as info:
        load_suite(write(tmp_path, GOOD.replace(*replace)))
    assert message in str(info.value)


def test_unknown_suite_and_selection() -> None:
    with pytest.raises(SpecError, match="unknown suite 'papr'"):
        load_suite("papr")
    with pytest.raises(SpecError, match=r"unknown schedule\(s\) \['cosine'\]"):
        load_suite("paper").expand(schedules=["cosine"])
    with pytest.raises(SpecError, match="unknown schedule 'cosine'"):
        load_suite("paper").spec("CartPole-v1", "cosine", 0)


@pytest.mark.parametrize(
    ("schedule", "message"),
    [
        ("{type: step, at: [0.5, 0.2], values: [0.1, 0.05]}", "tasks.CartPole-v1.clip_range: at: expected increasing"),
        ("{type: cosine, final: -0.1}", "tasks.CartPole-v1.clip_range: final: expected a value >= 0"),
        ("{type: kl-adaptive, factor: 0.5}", "tasks.CartPole-v1.clip_range: factor: expected a value > 1"),
        ("{type: exponential, alpha: 0.95, final: x}", "tasks.CartPole-v1.clip_range: final: expected a finite number"),
    ],
)
def test_a_new_schedule_s_bad_field_is_named_when_the_suite_loads(tmp_path, schedule, message) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(f"name: bad\nextends: paper\nschedules:\n  mine: {schedule}\n")
    with pytest.raises(SpecError, match=re.escape(message)):
        load_suite(path)


def test_the_schedules_suite_is_paper_modern_with_nine_schedules() -> None:
    from clipdecay.engines.jax import check_spec

    suite, modern = load_suite("schedules"), load_suite("paper-modern")
    assert suite.engine == "jax" and suite.seeds == 10 and suite.tasks == ("CartPole-v1", "Acrobot-v1", "Pendulum-v0")
    assert suite.schedules == (
        "constant", "linear", "exponential", "exponential-0.95", "exponential-0.999",
        "cosine", "step", "kl-adaptive", "linear-to-0.1",
    )  # fmt: skip
    for env_id in suite.tasks:  # the paper's settings: only the schedule differs from paper-modern's linear
        ours = suite.spec(env_id, "linear-to-0.1", 0).to_json()
        theirs = modern.spec(env_id, "linear", 0).to_json()
        differing = {key for key in ours if ours[key] != theirs[key]}
        assert differing == {"suite", "engine", "schedule", "clip_range"}
    for spec in suite.expand(seeds=[0]):
        check_spec(spec)  # every cell runs on the jax engine
