import atexit
import gc
import os
import shutil
import tempfile

os.environ.setdefault("LOCAD_NO_COMPILE_CACHE", "1")   # tests never write the user's cache
# JAX's persistent compilation cache in a folder of this test run's own (made by the first
# process, inherited by pytest-xdist's workers and the commands the tests start; removed
# when that process exits): a program compiled once (in 1 s or more) is loaded by the
# later modules and commands that need it.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="locad-tests-")
    atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)

import locad_jax  # noqa: E402,F401  (first: its XLA flags apply to the tests' backend, as to users')
import jax  # noqa: E402
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")   # strict numerics
# One CPU device in the test processes (the commands that default to one per core
# leave a started backend alone); tests of several devices use subprocesses.
jax.devices()

from locad_jax.numerics import programs  # noqa: E402
from locad_jax.tools import reference  # noqa: E402


#: The one line a golden test fails with when the golden data is missing.
MISSING_REFERENCE = ("golden data (the release's outputs) not found at {!r}: set "
                     "LOCAD_REFERENCE_DIR to the folder holding onestep.csv (README, Tests)")


@pytest.fixture(scope="session")
def ref_dir():
    """The golden data; missing data fails each golden test with one line (never a skip),
    and the rest of the suite runs."""
    d = reference.reference_dir()
    if not os.path.isfile(os.path.join(d, "onestep.csv")):
        pytest.fail(MISSING_REFERENCE.format(d), pytrace=False)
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
    programs.clear()
    gc.collect()


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail the test if anything is simulated (the input must be checked first)."""
    from locad_jax.workflows import runner

    def fail(*a, **k):
        raise AssertionError("simulated before checking the input")

    monkeypatch.setattr(runner, "run", fail)
    monkeypatch.setattr(runner, "run_population", fail)
