"""``locad compare PROTOCOL``: theories as data, the comparison table and figure, and
the command's errors."""

import os

import numpy as np
import pandas as pd
import pytest

from locad_jax.model.params import flat_params

from locad_jax import cli
from locad_jax.workflows import compare
from locad_jax.workflows import experiments as ex
from locad_jax.workflows import protocols as pr
from locad_jax.workflows import theories as th

SHORT = """
name = "short-split"
description = "short split belt for the compare tests"
strides = 300
[[phase]]
seconds = 60
v1 = 0.375
label = "baseline"
[[phase]]
seconds = 120
v1 = 0.5
v2 = 0.25
label = "adaptation"
[[phase]]
seconds = 100
v1 = 0.375
label = "post-adaptation"
"""


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    d = tmp_path_factory.mktemp("compare")
    path = d / "short.toml"
    path.write_text(SHORT)
    out = d / "out"
    rc = cli.main(["compare", str(path), "--participants", "3", "--quiet", "--out", str(out),
                   "--no-compile-cache"])
    return rc, out, path


def test_theories_are_config_and_settings_over_any_experiment():
    e = ex.get("classic-split-belt-pure-symmetry")
    for name, t in th.THEORIES.items():
        a = th.apply(e, name)
        assert a.name == f"{e.name}@{name}"
        assert a.config == {**e.config, **t.config}
        p = flat_params(a.params())
        for k, v in t.settings.items():
            assert float(np.asarray(p[k])) == v
        assert set(t.records) <= set(a.records)
    with pytest.raises(ValueError, match="unknown theory 'nope'; known: energy"):
        th.apply(e, "nope")
    assert {"energy", "energy-plus-symmetry", "symmetry"} <= set(th.THEORIES)


def test_stretches_merge_phases_at_unchanged_speeds():
    st = compare.stretches(pr.EXPLICIT_FEEDBACK_ADAPTATION)
    assert [s.label for s in st] == ["baseline", "adaptation", "post-adaptation"]
    whole = compare.stretches(pr.CLASSIC_SPLIT_BELT)
    # Default rtol 1e-7: the same boundaries as sums of differently split phase durations
    # (rounding of a few-term sum, ~1e-16 relative).
    np.testing.assert_allclose([(s.t_start, s.t_end) for s in st],
                               [(s.t_start, s.t_end) for s in whole])


def test_energy_monotonicity():
    falling = np.linspace(1, 0, 100)[None]
    rising = falling[:, ::-1]
    np.testing.assert_array_equal(compare.energy_monotonicity(np.vstack([falling, rising])),
                                  [1.0, 0.0])


def test_compare_writes_its_table_and_figure(short):
    rc, out, _ = short
    assert rc == 0
    df = pd.read_csv(out / "compare.csv")
    assert list(df.columns) == list(compare.COLUMNS)
    assert list(df.theory) == list(th.THEORIES)
    assert (df.participants == 3).all() and (df.falls == 0).all()
    # Measures are numbers where the short protocol defines them.
    for c in ("initial_transient", "final_asymmetry", "after_effect", "energy_change",
              "energy_monotonicity"):
        assert np.isfinite(df[c]).all(), c
    assert (df.initial_transient < -0.1).all()          # the split's negative transient
    assert (df.final_asymmetry > df.initial_transient).all()   # adapting toward symmetry
    assert (df.after_effect > 0).all()
    png = out / "compare-short-split.png"
    assert png.stat().st_size > 10_000
    assert (out / "compare.json").exists()


def test_compare_rows_are_the_theories_runs(short):
    """A row's measures are the run's: the same experiment run alone under the theory."""
    _, out, path = short
    df = pd.read_csv(out / "compare.csv").set_index("theory")
    res = compare.run_compare(ex.find(str(path)), ["symmetry"], 3, 0)
    row = res.table.set_index("theory").loc["symmetry"]
    for c in ("initial_transient", "final_asymmetry", "after_effect", "energy_change"):
        # Same seed and block program, read back from a round-trip CSV (pandas writes 17
        # digits): equal bits expected; 1e-9 is a loose bound on rounding of the window means.
        np.testing.assert_allclose(row[c], df.loc["symmetry", c], rtol=1e-9)


@pytest.mark.parametrize("argv, message", [
    (["--theories", "energy,nope"], "--theories: unknown theory 'nope'"),
    (["--theories", "energy,,symmetry"], "--theories 'energy,,symmetry': an empty name"),
    (["--theories", "energy,energy"], "named twice"),
    (["--participants", "0"], "--participants=0: must be >= 1"),
    (["--strides", "0"], "--strides=0: must be >= 1"),
])
def test_bad_input_is_one_line_naming_the_option(argv, message, capsys, tmp_path):
    rc = cli.main(["compare", "classic-split-belt", "--out", str(tmp_path / "o"), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and err.count("\n") == 1


def test_unknown_experiment(capsys, tmp_path):
    assert cli.main(["compare", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown experiment 'nope'" in capsys.readouterr().err


@pytest.mark.slow
def test_run_ending_before_the_perturbation(capsys, tmp_path, short):
    _, _, path = short
    rc = cli.main(["compare", str(path), "--strides", "40", "--participants", "1",
                   "--theories", "energy", "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "--strides: the run ends" in err and not os.path.exists(tmp_path / "o")


@pytest.mark.slow
def test_compare_classic_split_belt_end_to_end(tmp_path):
    """The paper's Figs. 2a/8a argument in one command: energy theories adapt to positive
    asymmetry and lower energy; symmetry alone ends nearer zero. (Every theory runs in the
    short protocol's comparison; the rival theories' claims are tests of their own.)"""
    out = tmp_path / "classic"
    rc = cli.main(["compare", "classic-split-belt", "--participants", "4", "--quiet",
                   "--theories", "energy,energy-plus-symmetry,symmetry",
                   "--out", str(out), "--no-compile-cache"])
    assert rc == 0
    df = pd.read_csv(out / "compare.csv").set_index("theory")
    assert (out / "compare-classic-split-belt.png").exists()
    for t in ("energy", "energy-plus-symmetry"):
        # The energy theories end near +0.033 (the README's run, last 50 strides); 0.01 is a
        # third of it and clearly positive.
        assert df.loc[t, "final_asymmetry"] > 0.01
        assert df.loc[t, "energy_change"] < 0
    assert abs(df.loc["symmetry", "final_asymmetry"]) < df.loc["energy", "final_asymmetry"]
    assert (df.after_effect > 0).all()


def test_columns_page_is_current():
    here = os.path.dirname(__file__)
    with open(os.path.join(here, "..", "docs", "COMPARE.md")) as f:
        assert f.read() == compare.columns_markdown()
