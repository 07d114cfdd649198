"""The installed jaxlib computes what it is asked to on the CPU.

jaxlib 0.10.2 silently miscompiles a jitted, vmapped matrix-vector product followed by a reduction
(jax-ml/jax#39103): the issue's float32 reproducer, at the size where it fails, gives 1065369600.0
under ``jit`` against the exact 1073741824.0 (= 32768 ** 2) eagerly. The jax engine is exactly vmapped
matmuls and reductions, so pyproject.toml pins a jaxlib without the bug and this test fails on one
that has it.
"""

import pytest

jax = pytest.importorskip("jax")
import jax.numpy as jnp  # noqa: E402
import jaxlib  # noqa: E402


def test_jit_of_a_vmapped_matvec_and_reduction_is_exact() -> None:
    n = 32_769  # the float32 size; smaller inputs compute right on 0.10.2 too
    i = jnp.arange(n, dtype=jnp.float32)
    rows = jnp.stack((i, jnp.zeros_like(i), jnp.zeros_like(i)), axis=1)
    matrix = jnp.eye(3, dtype=jnp.float32)

    def squared_norms(x):
        return jax.vmap(lambda row: jnp.sum((matrix @ row) ** 2))(x)

    expected = float(n - 1) ** 2  # the last row is (n - 1, 0, 0); exact in float32
    assert float(squared_norms(rows)[-1]) == expected
    assert float(jax.jit(squared_norms)(rows)[-1]) == expected, (
        f"jaxlib {jaxlib.__version__} miscompiles jax-ml/jax#39103's "
        "reproducer: install the version pyproject.toml pins (make install)"
    )
