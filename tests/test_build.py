"""clipdecay.analysis.build: which groups are compared, and how the report's contents are laid out."""

from __future__ import annotations

import pytest

from clipdecay.analysis.build import comparison_pairs, study_order


@pytest.mark.parametrize(
    ("groups", "pairs"),
    [
        # the committed results: the arm on the jax engine, the engine on the paper arm
        (
            ["paper-modern/jax", "paper/jax", "paper/sb3"],
            [("paper-modern/jax", "paper/jax"), ("paper/jax", "paper/sb3")],
        ),
        # both arms on both engines: two arm differences, two engine differences
        (
            ["paper-modern/jax", "paper-modern/sb3", "paper/jax", "paper/sb3"],
            [
                ("paper-modern/jax", "paper/jax"),
                ("paper-modern/jax", "paper-modern/sb3"),
                ("paper-modern/sb3", "paper/sb3"),
                ("paper/jax", "paper/sb3"),
            ],
        ),
        (["paper-modern/sb3", "paper/sb3"], [("paper-modern/sb3", "paper/sb3")]),
        # no one-factor partner: against the reference group
        (["paper-modern/jax", "paper/sb3"], [("paper-modern/jax", "paper/sb3")]),
        (["mine/jax", "quick/sb3"], [("quick/sb3", "mine/jax")]),
        (["paper/jax"], []),
    ],
)
def test_comparison_pairs_differ_in_one_factor(groups, pairs) -> None:
    assert comparison_pairs(groups) == pairs


def test_study_order_puts_the_paper_arm_first_and_sb3_beside_jax() -> None:
    groups = ["mujoco/jax", "zoo/rl-zoo3", "paper-modern/jax", "schedules/jax", "paper/sb3", "mujoco/sb3",
              "paper/jax", "quick/sb3", "paper/torch", "paper-modern/sb3"]  # fmt: skip
    assert study_order(groups) == [
        "paper/jax",
        "paper/sb3",
        "paper/torch",
        "paper-modern/jax",
        "paper-modern/sb3",
        "schedules/jax",
        "mujoco/jax",
        "mujoco/sb3",
        "quick/sb3",
        "zoo/rl-zoo3",
    ]
