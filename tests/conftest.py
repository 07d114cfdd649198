import os

import pytest

# One thread per test process: the same setting as a run, and no oversubscription on 2 cores.
os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(scope="session", autouse=True)
def _private_compile_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """The jax engine's compilation cache of the tests goes to a temporary directory, never into the
    user's ~/.cache; processes the tests start inherit it (tests/test_compile_cache.py sets its own)."""
    os.environ["CLIPDECAY_JAX_CACHE"] = str(tmp_path_factory.mktemp("jax-compile-cache"))
