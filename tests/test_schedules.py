"""Schedules against the paper's eq. 5 and 6, and as SB3 uses and stores them."""

import pickle

import pytest
from stable_baselines3 import PPO

from clipdecay.schedules import (
    SCHEDULE_TYPES,
    ConstantClip,
    CosineClip,
    ExponentialClip,
    KLAdaptiveClip,
    LinearClip,
    ScheduleError,
    StepClip,
    schedule_from_config,
    schedule_types_help,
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


NEW_SCHEDULES = [
    LinearClip(0.2, final=0.1),
    ExponentialClip(0.2, alpha=0.95, final=0.05),
    CosineClip(0.2, final=0.02),
    StepClip(0.2, at=(0.5, 0.75), values=(0.1, 0.05)),
    KLAdaptiveClip(0.2, kl_low=0.01, kl_high=0.02, factor=2.0, minimum=0.05, maximum=0.4),
]


@pytest.mark.parametrize(
    ("schedule", "expected"),
    [  # (p, value) by hand; f = 1 - p is the fraction done
        (LinearClip(0.2, final=0.1), [(1.0, 0.2), (0.5, 0.15), (0.0, 0.1), (-0.01, 0.1)]),
        (CosineClip(0.2), [(1.0, 0.2), (0.5, 0.1), (0.0, 0.0), (-0.01, 0.0), (0.75, 0.2 * (1 + 2**-0.5) / 2)]),
        (CosineClip(0.3, final=0.1), [(1.0, 0.3), (0.5, 0.2), (0.0, 0.1)]),
        # alpha 0.5 per percent: alpha^100 ~ 0; at f = 0.01 the shape is 0.5
        (ExponentialClip(0.2, alpha=0.5, final=0.1), [(1.0, 0.2), (0.99, 0.15), (0.98, 0.125), (0.0, 0.1), (-1, 0.1)]),
        (StepClip(0.2, at=[0.5, 0.75], values=[0.1, 0.05]), [(1.0, 0.2), (0.51, 0.2), (0.5, 0.1), (0.25, 0.05)]),
        (KLAdaptiveClip(0.2), [(1.0, 0.2), (0.3, 0.2), (0.0, 0.2)]),  # as a schedule: its start value
    ],
)
def test_new_schedules_by_hand(schedule, expected) -> None:
    for p, value in expected:
        assert schedule(p) == pytest.approx(value, abs=1e-12), p


def test_exponential_with_a_final_value_keeps_the_shape_of_alpha() -> None:
    plain, ending = ExponentialClip(0.2, alpha=0.95), ExponentialClip(0.2, alpha=0.95, final=0.0)
    end = 0.95**100
    for p in (0.9, 0.5, 0.1):  # the same curve, shifted and stretched from [0.2 end, 0.2] onto [0, 0.2]
        assert ending(p) == pytest.approx((plain(p) - 0.2 * end) / (1 - end))


def test_linear_to_zero_is_the_paper_s_linear_to_the_bit() -> None:
    for p in (1.0, 0.7, 0.3333, 1 / 3, 0.0, -0.00096):
        assert LinearClip(0.2)(p) == max(p * 0.2, 0.0)
        assert ExponentialClip(0.2)(p) == max(0.99 ** (100 * (1 - p)) * 0.2, 0.0)


def test_kl_adaptive_rule_by_hand() -> None:
    schedule = KLAdaptiveClip(0.2, kl_low=0.01, kl_high=0.02, factor=2.0, minimum=0.05, maximum=0.4)
    assert schedule.next(0.2, 0.03) == pytest.approx(0.1)  # above the band: / 2
    assert schedule.next(0.1, 0.03) == pytest.approx(0.05)
    assert schedule.next(0.05, 0.03) == 0.05  # the lower bound
    assert schedule.next(0.2, 0.005) == pytest.approx(0.4)  # below: * 2
    assert schedule.next(0.4, 0.005) == 0.4  # the upper bound
    assert schedule.next(0.2, 0.015) == 0.2  # inside: unchanged


@pytest.mark.parametrize("schedule", [ConstantClip(0.2), LinearClip(0.4), ExponentialClip(0.2, 0.95), *NEW_SCHEDULES])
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


@pytest.mark.parametrize("schedule", NEW_SCHEDULES[1:])
def test_sb3_save_load_keeps_a_new_schedule(tmp_path, schedule) -> None:
    model = PPO("MlpPolicy", "CartPole-v1", n_steps=32, batch_size=32, n_epochs=1, clip_range=schedule, device="cpu")
    model.save(tmp_path / "model.zip")
    loaded = PPO.load(tmp_path / "model.zip", device="cpu")
    assert getattr(loaded.clip_range, "value_schedule", loaded.clip_range) == schedule
    assert [loaded.clip_range(p) for p in (1.0, 0.4, 0.0)] == [schedule(p) for p in (1.0, 0.4, 0.0)]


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
        ({"type": "linear", "initial": 0.2, "final": 0.1}, LinearClip(0.2, 0.1)),
        ({"type": "exponential", "initial": 0.2, "alpha": 0.95, "final": 0.0}, ExponentialClip(0.2, 0.95, 0.0)),
        ({"type": "cosine", "initial": 0.2}, CosineClip(0.2)),
        ({"type": "step", "initial": 0.2, "at": [0.3], "values": [0.1]}, StepClip(0.2, (0.3,), (0.1,))),
        ({"type": "kl-adaptive", "initial": 0.2, "factor": 2}, KLAdaptiveClip(0.2, factor=2)),
    ],
)
def test_from_config(config, expected) -> None:
    built = schedule_from_config(config)
    assert built == expected
    assert schedule_from_config(built.to_config()) == built


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"type": "sine", "initial": 0.2}, "clip.type: expected one of"),
        ({"type": "cosine", "initial": 0.2, "final": -1}, "clip.final: expected a value >= 0"),
        ({"type": "exponential", "initial": 0.2, "alpha": 1, "final": 0.1}, "clip.alpha: expected a number < 1"),
        ({"type": "step", "initial": 0.2, "at": [0.5, 0.4], "values": [0.1, 0.1]}, "clip.at: expected increasing"),
        ({"type": "step", "initial": 0.2, "at": [0.5], "values": [0.1, 0.1]}, "clip.values: expected as many"),
        ({"type": "step", "initial": 0.2, "at": [i / 10 for i in range(1, 10)], "values": [0.1] * 9}, "at most 8"),
        ({"type": "step", "initial": 0.2, "at": 0.5, "values": [0.1]}, "clip.at: expected a non-empty list"),
        ({"type": "kl-adaptive", "initial": 0.2, "factor": 1.0}, "clip.factor: expected a value > 1"),
        ({"type": "kl-adaptive", "initial": 0.2, "kl_low": 0.1, "kl_high": 0.01}, "clip.kl_high: expected a value >="),
        ({"type": "kl-adaptive", "initial": 0.9}, "clip.initial: expected a value in [minimum, maximum]"),
        ({"type": "cosine", "initial": 0.2, "alpha": 0.9}, "unknown field(s) ['alpha']"),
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


def test_every_type_is_listed_with_its_parameters() -> None:
    rows = {name: (parameters, summary) for name, parameters, summary in schedule_types_help()}
    assert list(rows) == list(SCHEDULE_TYPES)
    assert rows["step"][0] == "initial, at=[0.5], values=[0.1]"
    assert rows["exponential"][0] == "initial, alpha=0.99, final=None"
    assert all(summary and "\n" not in summary for _, summary in rows.values())


def test_stored_specs_read_the_same() -> None:  # defaults of fields added later are left out of to_config
    assert LinearClip(0.2).to_config() == {"type": "linear", "initial": 0.2}
    assert ExponentialClip(0.2).to_config() == {"type": "exponential", "initial": 0.2, "alpha": 0.99}
    assert StepClip(0.2).to_config() == {"type": "step", "initial": 0.2, "at": [0.5], "values": [0.1]}
