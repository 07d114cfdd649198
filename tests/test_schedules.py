"""Schedules against the paper's eq. 5 and 6, and as SB3 uses and stores them."""

import pickle

import pytest
from stable_baselines3 import PPO

from clipdecay.schedules import (
    ConstantClip,
    ExponentialClip,
    LinearClip,
    ScheduleError,
    schedule_from_config,
)

EPS0 = 0.2


def paper_linear(p: float) -> float:  # eq. 5 with t/T = 1 - p, floored at 0 as run
    return max(p * EPS0, 0.0)


def paper_exponential(p: float, alpha: float = 0.99) -> float:  # eq. 6
    return max(alpha ** (100 * (1 - p)) * EPS0, 0.0)


@pytest.mark.parametrize("p", [1.0, 0.5, 0.0, -0.00096, -0.5])
def test_values_follow_the_paper(p: float) -> None:
    assert ConstantClip(EPS0)(p) == EPS0
    assert LinearClip(EPS0)(p) == pytest.approx(paper_linear(p), abs=1e-15)
    assert ExponentialClip(EPS0)(p) == pytest.approx(paper_exponential(p), rel=1e-12)


def test_hand_computed_end_points() -> None:
    assert LinearClip(EPS0)(0.5) == pytest.approx(0.1)
    assert LinearClip(EPS0)(0.0) == 0.0
    assert LinearClip(EPS0)(-0.1) == 0.0  # the floor: the last update may see p <= 0
    assert ExponentialClip(EPS0)(0.0) == pytest.approx(0.2 * 0.366032341, rel=1e-8)  # 0.99**100 = 0.36603
    assert ExponentialClip(EPS0)(0.5) == pytest.approx(0.2 * 0.99**50)
    assert ExponentialClip(0.4, alpha=0.9)(0.99) == pytest.approx(0.4 * 0.9)


@pytest.mark.parametrize("schedule", [ConstantClip(0.2), LinearClip(0.4), ExponentialClip(0.2, alpha=0.95)])
def test_pickle_round_trip(schedule) -> None:
    again = pickle.loads(pickle.dumps(schedule))
    assert again == schedule
    assert [again(p) for p in (1, 0.3, 0)] == [schedule(p) for p in (1, 0.3, 0)]


def test_readable_repr() -> None:
    assert repr(ExponentialClip(0.2)) == "ExponentialClip(0.2, alpha=0.99)"
    assert repr(LinearClip(0.4)) == "LinearClip(0.4)"
    assert repr(ConstantClip(0.2)) == "ConstantClip(0.2)"


def test_frozen() -> None:
    with pytest.raises(AttributeError):
        ExponentialClip(0.2).alpha = 0.5  # type: ignore[misc]


def test_sb3_save_load_keeps_the_schedule(tmp_path) -> None:
    model = PPO(
        "MlpPolicy",
        "CartPole-v1",
        n_steps=64,
        batch_size=32,
        clip_range=ExponentialClip(0.2),
        learning_rate=LinearClip(1e-3),
        seed=0,
        device="cpu",
    )
    model.learn(128)
    model.save(tmp_path / "model.zip")
    loaded = PPO.load(tmp_path / "model.zip", device="cpu")
    for p in (1.0, 0.5, 0.0):
        assert loaded.clip_range(p) == pytest.approx(paper_exponential(p))
        assert loaded.lr_schedule(p) == pytest.approx(max(p * 1e-3, 0))
    inner = getattr(loaded.clip_range, "value_schedule", loaded.clip_range)  # SB3 wraps it in FloatSchedule
    assert inner == ExponentialClip(0.2)


@pytest.mark.parametrize(
    ("config", "expected"),
    [
        ({"type": "constant", "initial": 0.3}, ConstantClip(0.3)),
        ({"type": "linear", "initial": 0.2}, LinearClip(0.2)),
        ({"type": "exponential", "initial": 0.2, "alpha": 0.99}, ExponentialClip(0.2, 0.99)),
        ({"type": "exponential", "initial": 0.4}, ExponentialClip(0.4)),
        (0.25, ConstantClip(0.25)),
    ],
)
def test_from_config(config, expected) -> None:
    built = schedule_from_config(config)
    assert built == expected
    assert schedule_from_config(built.to_config()) == built


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"type": "cosine", "initial": 0.2}, "clip.type: expected one of"),
        ({"type": "linear"}, "clip.initial: missing"),
        ({"type": "linear", "initial": -0.1}, "expected a value > 0"),
        ({"type": "linear", "initial": "big"}, "expected a finite number"),
        ({"type": "exponential", "initial": 0.2, "alpha": 1.5}, "alpha: expected a number in (0, 1]"),
        ({"type": "linear", "initial": 0.2, "alpha": 0.9}, "unknown field(s) ['alpha']"),
        ("lin_0.2", "expected a number or a mapping"),
    ],
)
def test_bad_config_names_the_field(config, message) -> None:
    with pytest.raises(ScheduleError) as info:
        schedule_from_config(config, where="clip")
    assert message in str(info.value)
    assert str(info.value).startswith("clip")
