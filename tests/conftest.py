import gc
import os

os.environ.setdefault("LOCAD_NO_COMPILE_CACHE", "1")   # tests never write the user's cache

import jax  # noqa: E402
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")   # strict numerics

from locad_jax.tools import reference  # noqa: E402


@pytest.fixture(scope="session")
def ref_dir():
    """The golden data; missing data is an error, never a skip."""
    d = reference.reference_dir()
    if not os.path.isfile(os.path.join(d, "onestep.csv")):
        raise FileNotFoundError(f"reference data not found at {d!r}: set LOCAD_REFERENCE_DIR")
    return d


@pytest.fixture
def key():
    return jax.random.key(0)


@pytest.fixture(scope="module", autouse=True)
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test module.

    One process compiles a few thousand programs over the whole suite; kept, their
    code mappings and memory grow without bound (thousands of memory maps and GBs after
    two modules) until XLA's compiler segfaults near the end of the run. Modules that
    share a population share it through session fixtures, which hold arrays, not
    programs, so nothing is recomputed.
    """
    yield
    jax.clear_caches()
    gc.collect()
