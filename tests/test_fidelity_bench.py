"""The fidelity script uses the golden tests' tolerances; the bench reports device and ratio."""

import importlib.util
import json
import os
import subprocess
import sys

import jax
import pytest

from locad_jax.tools import bench
from locad_jax.tools import fidelity, tolerances

HERE = os.path.dirname(__file__)


def _module(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(HERE, name + ".py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fidelity_and_the_golden_tests_read_one_table_of_tolerances():
    assert _module("test_golden_onestep").tolerances is tolerances
    assert _module("test_golden_learning").tolerances is tolerances
    assert "tolerances." in open(fidelity.__file__).read()
    exo = tolerances.learning("exo_negative")
    assert exo["step_time_1"] == tolerances.EXO_STEP_TIME_DRIFT
    assert exo["J"] == 30 * tolerances.LEARNING["J"]
    assert tolerances.learning("split_default") == tolerances.LEARNING


def test_bench_device_and_speedup():
    info = bench.device_info()
    assert info["device_platform"] == jax.devices()[0].platform and info["device_count"] >= 1
    assert info["dtype"] == "float64"
    # 0.62 s per stride for one participant: 1 / 0.62 participant-strides/s is x1.
    # (1 / 0.62) x 0.62 and 1e5 x 0.62: one or two roundings (2 eps, 62000 eps = 1.4e-11);
    # the bounds are loose.
    assert abs(bench.speedup(1 / 0.62) - 1.0) < 1e-12
    assert abs(bench.speedup(100_000) - 62_000) < 1e-6


def test_the_bench_compiles_even_where_jax_has_a_cache(tmp_path):
    """``compile_s`` is a compilation's time: a JAX cache named in the environment is
    neither read nor written (run twice: a second run would otherwise load the first's)."""
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": str(tmp_path)}
    cmd = [sys.executable, "-m", "locad_jax.tools.bench", "--sizes", "1", "--strides", "12",
           "--repeats", "1", "--json"]
    for _ in range(2):
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
        assert json.loads(out.strip().splitlines()[-1])[0]["compile_s"] > 0
    assert os.listdir(tmp_path) == []


def test_bench_compile_times_one_experiment_per_program_kind():
    from locad_jax.tools import bench_compile
    from locad_jax.workflows import experiments

    reps = bench_compile.representatives()
    kinds = [bench_compile.program_kind(e) for e in reps]
    assert len(set(kinds)) == len(reps) and reps[0].name == "classic-split-belt"
    assert {bench_compile.program_kind(e) for e in experiments.REGISTRY.values()} == set(kinds)
    assert [e.name for e in bench_compile.representatives(["savings"])] == ["savings"]


def test_bench_compile_rejects_an_unknown_experiment(capsys):
    import pytest

    from locad_jax.tools import bench_compile

    with pytest.raises(SystemExit) as e:
        bench_compile.main(["nosuch"])
    assert e.value.code == 2 and "unknown experiment 'nosuch'" in capsys.readouterr().err


@pytest.mark.slow   # six fresh processes, each compiling
def test_the_bench_measures_the_benchmark_and_the_user_path_one_after_the_other():
    from locad_jax import bench as user_bench

    rows = user_bench.measure(participants=8, strides=12, repeats=1)
    paths = [(r["path"], r["devices"], r.get("default", False), r.get("cache")) for r in rows]
    cores = user_bench.core_count()
    assert paths == ([("simulate_population", d, False, None) for d in sorted({1, cores})]
                     + [("locad run", 1, False, "none"), ("locad run", cores, True, "empty"),
                        ("locad run", cores, True, "warm"), ("locad run", 2, False, "none"),
                        ("locad sweep", cores, True, None)])
    for r in rows:
        assert r["participants"] == 8 and r["strides"] == 12 and r["peak_mb"] > 50
        # Default rel 1e-6: the bench divides the same two numbers (exact).
        assert r["participant_strides_per_s"] == pytest.approx(8 * 12 / r["wall_s"])
    timed = [r for r in rows if "run_s" in r]
    assert len(timed) == len(rows) - 1 and all(0 < r["run_s"] < r["wall_s"] for r in timed)
    # The warm cache's run compiles nothing: it loads the programs the empty cache's stored.
    empty, warm = (r for r in rows if r.get("cache") in ("empty", "warm"))
    assert warm["run_s"] < empty["run_s"]
