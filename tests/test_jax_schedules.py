"""engines/jax/schedules.py: the schedules as arrays equal the classes of clipdecay.schedules."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest

from clipdecay.engines.jax import schedules as jax_schedules


def test_schedules_in_jax_match_the_schedule_classes() -> None:
    from clipdecay.schedules import ConstantClip, CosineClip, ExponentialClip, KLAdaptiveClip, LinearClip, StepClip

    schedules = (
        ConstantClip(0.2),
        LinearClip(0.3),
        ExponentialClip(0.4, alpha=0.95),
        LinearClip(0.2, final=0.1),
        ExponentialClip(0.2, alpha=0.999, final=0.05),
        CosineClip(0.2, final=0.02),
        StepClip(0.2, at=(0.25, 0.5, 0.75), values=(0.15, 0.1, 0.05)),
        KLAdaptiveClip(0.2),
    )
    assert {jax_schedules.KINDS[int(jax_schedules.params(s).kind)] for s in schedules} == set(jax_schedules.KINDS)
    for schedule in schedules:
        for p in (1.0, 0.8, 0.5, 0.49, 0.26, 0.01, -0.002):
            value = float(jax_schedules.value(jax_schedules.params(schedule), jnp.float32(p)))
            assert value == pytest.approx(schedule(p), rel=1e-5, abs=1e-7), (schedule, p)


def test_the_paper_schedules_keep_their_numbers_in_jax() -> None:
    """The formulas of the paper's three as they were before the new kinds (float32, to the bit)."""
    from clipdecay.schedules import ConstantClip, ExponentialClip, LinearClip

    p = jnp.linspace(-0.01, 1.0, 1001, dtype=jnp.float32)
    value = jax.jit(jax.vmap(jax_schedules.value, in_axes=(None, 0)))
    for initial in (0.2, 0.4, 1e-3):
        e0 = jnp.float32(initial)
        constant = value(jax_schedules.params(ConstantClip(initial)), p)
        np.testing.assert_array_equal(constant, jnp.broadcast_to(e0, p.shape))
        np.testing.assert_array_equal(value(jax_schedules.params(LinearClip(initial)), p), jnp.maximum(p * e0, 0.0))
        for alpha in (0.99, 0.95):
            before = jnp.maximum(jnp.float32(alpha) ** (100.0 * (1.0 - p)) * e0, 0.0)
            np.testing.assert_array_equal(value(jax_schedules.params(ExponentialClip(initial, alpha)), p), before)


def test_user_classes_have_no_data_form() -> None:
    from clipdecay.schedules import LinearClip

    class Mine(LinearClip):  # a subclass may compute anything: not the built-in type
        pass

    with pytest.raises(ValueError, match="no built-in schedule type"):
        jax_schedules.params(Mine(0.2))
