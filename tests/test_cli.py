import json

import numpy as np
import pandas as pd
import pytest

from locad_jax import cli
from locad_jax.workflows import experiments as ex
from locad_jax.workflows import runner

COLUMNS = {"participant", "stride", "time_s", "v_belt1", "v_belt2", "step_length_asymmetry",
           "step_time_asymmetry", "stride_frequency_hz", "cost", "energy_rate",
           "metabolic_rate_calorimetry", "fallen", "phase", *(f"p_{i}" for i in range(1, 9))}


def test_locad_run_writes_table_record_and_figure(tmp_path, capsys):
    out = tmp_path / "run"
    rc = cli.main(["run", "figure2aRegularSplitBelt", "--participants", "2", "--strides", "40",
                   "--set", "learning_rate=2e-4", "--out", str(out), "--quiet"])
    assert rc == 0
    df = pd.read_parquet(out / "strides.parquet")
    assert COLUMNS <= set(df.columns)
    assert len(df) == 2 * 40 and not df.fallen.any()
    run = json.loads((out / "run.json").read_text())
    assert run["experiment"] == "classic-split-belt" and run["settings"]["learning_rate"] == 2e-4
    assert run["participants"] == 2 and run["falls"] == 0 and "version" in run
    assert (out / "classic-split-belt.png").stat().st_size > 1000
    assert not list(out.glob(".tmp*"))
    text = capsys.readouterr().out
    assert "2 participants x 40 strides" in text and "falls: 0" in text


def test_locad_run_rejects_bad_settings(capsys):
    assert cli.main(["run", "classic-split-belt", "--set", "learnin_rate=1"]) == 2
    assert "learnin_rate" in capsys.readouterr().err
    assert cli.main(["run", "classic-split-belt", "--set", "memory_rate=3"]) == 2
    err = capsys.readouterr().err
    assert "memory_rate" in err and "[0.0, 1.0]" in err
    assert cli.main(["run", "no-such-experiment"]) == 2


def test_experiments_listing(capsys):
    cli.main(["experiments"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == len(ex.REGISTRY) + 2   # and the two groups' headings
    assert sum(1 for e in ex.REGISTRY.values() if e.alias) == 45   # the release's run types
    assert any("figure7aAbruptNoisy" in line for line in lines)


def test_same_seed_same_numbers_at_any_population_chunking():
    e = ex.get("interference-tatata")   # per-participant learning-rate spread
    whole = runner.run(e, 3, seed=5, n_strides=40)
    parts = [runner.run(e, 1, seed=5, n_strides=40, first=j) for j in range(3)]
    assert len(set(np.asarray(whole.params.learning_rate).tolist())) == 3
    for k in ("J", "theta_end", "p_good"):
        # Both runs use the one 16-row block program (workflows/blocks.py), so equal bits are
        # expected; the bound allows ~1e4 eps, far below the drift a different program's last-bit
        # differences grow to through the learner's fits (docs/SCALING.md).
        np.testing.assert_allclose(whole.records[k],
                                   np.concatenate([p.records[k] for p in parts]), rtol=1e-12,
                                   atol=1e-14)


def test_locad_params_lists_the_tree(capsys):
    assert cli.main(["params"]) == 0
    out = capsys.readouterr().out
    for name in ("learning_rate", "exo.magnitude", "exo_delayed.start_time", "gains"):
        assert name in out
    assert "[0.0, 1.0]" in out and "(2, 4)" in out


def test_set_reads_names_and_shapes_from_the_tree():
    sets = cli.parse_sets(["exo.magnitude=0.2", "gains=" + ",".join(["0.5"] * 8)])
    assert sets["exo.magnitude"] == 0.2 and np.shape(sets["gains"]) == (2, 4)
    with pytest.raises(ValueError, match="gains: expected 8"):
        cli.parse_sets(["gains=1,2"])
    with pytest.raises(ValueError, match="unknown parameter"):
        cli.parse_sets(["exo.magnitud=1"])


def test_shipped_sweeps_run_by_name(capsys):
    assert cli.main(["sweep", "no-such-sweep"]) == 2
    err = capsys.readouterr().err
    assert "learning-rate" in err and "no-such-sweep" in err


def test_locad_run_on_two_cpu_devices_gives_the_same_table(tmp_path):
    """``--devices 2`` (a fresh process: it must come before JAX starts) splits the
    population over two CPU devices; the table is bitwise the one-device one, past the
    learner's first fits (stride 31 on)."""
    import os
    import subprocess
    import sys

    args = ["run", "classic-split-belt", "--participants", "3", "--strides", "45", "--quiet",
            "--no-compile-cache"]
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    two = subprocess.run([sys.executable, "-m", "locad_jax.cli", *args, "--devices", "2",
                          "--out", str(tmp_path / "two")], env=env, capture_output=True, text=True)
    assert two.returncode == 0, two.stderr
    assert cli.main([*args, "--out", str(tmp_path / "one")]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "two" / "strides.parquet"),
                                  pd.read_parquet(tmp_path / "one" / "strides.parquet"))
    bad = subprocess.run([sys.executable, "-m", "locad_jax.cli", *args, "--devices", "0"],
                         env=env, capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and "devices=0" in bad.stderr


def test_the_command_s_arrays_are_in_ordinary_pages():
    """``locad`` turns numpy's transparent huge pages off for its process (they stalled the
    table's first touches), unless the user sets ``NUMPY_MADVISE_HUGEPAGE``."""
    import os
    import subprocess
    import sys

    probe = ("import locad_jax.cli, numpy; core = getattr(numpy, '_core', None) or numpy.core; "
             "print(core.multiarray._set_madvise_hugepage(True))")
    env = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    for given, expect in ((None, "False"), ("1", "True")):
        run_env = env if given is None else {**env, "NUMPY_MADVISE_HUGEPAGE": given}
        out = subprocess.run([sys.executable, "-c", probe], env=run_env, capture_output=True,
                             text=True, check=True)
        assert out.stdout.split() == [expect], out.stderr
