"""Issue 8: data after a fall, bad input, Ctrl-C, reproducibility, what a researcher reads.

Most tests share one short TOML experiment (split at stride ~11, 80 strides),
so the whole module compiles only a few programs.
"""

import json
import os
import shlex
import signal
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from cli_checks import one_line_error

import locad_jax as lj
from locad_jax import cli
from locad_jax.workflows import experiments as ex
from locad_jax.workflows import plots, summary
from locad_jax.workflows import runner
from locad_jax.workflows import sweep
from locad_jax.workflows import writing
from locad_jax.workflows import table
from locad_jax.workflows.table import columns, columns_markdown, population_table

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHORT = """
name = "short-split"
description = "split at stride ~11, washout at ~55"
strides = 80
[settings]
learning_rate = 2e-4
[[phase]]
seconds = 12
v1 = 0.375
label = "baseline"
[[phase]]
seconds = 40
v1 = 0.5
v2 = 0.25
label = "adaptation"
[[phase]]
seconds = 30
v1 = 0.375
label = "post-adaptation"
"""


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    p = tmp_path_factory.mktemp("exp") / "short.toml"
    p.write_text(SHORT)
    return p


@pytest.fixture(scope="module")
def short_run(short, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "a"
    assert cli.main(["run", str(short), "--participants", "3", "--out", str(out), "--quiet"]) == 0
    return out




# --- 1, 2: data after a fall, falls visible ----------------------------------

def test_rows_after_a_fall_are_nan_and_labelled_fallen(short, tmp_path, capsys):
    out = tmp_path / "fall"
    assert cli.main(["run", str(short), "--participants", "2", "--set", "gain_scaling=0",
                     "--out", str(out), "--quiet"]) == 3   # every participant fell
    text = capsys.readouterr().out
    df = pd.read_parquet(out / "strides.parquet")
    fall = df[df.fallen].groupby("participant").stride.min()
    assert len(fall) == 2
    for j, s in fall.items():
        rows = df[df.participant == j]
        after, before = rows[rows.stride >= s], rows[rows.stride < s]
        assert after.fallen.all() and (after.phase == "fallen").all()
        assert not before.fallen.any() and not (before.phase == "fallen").any()
        other = [c for c in df.columns if c not in ("participant", "stride", "fallen", "phase")]
        assert after[other].isna().all().all(), after[other].notna().sum()
        assert before.metabolic_rate_calorimetry.notna().all()
    assert "falls: 2 of 2" in text and f"fall: participant 0 at stride {fall[0]} (t = " in text
    assert "survivors" in text
    run = json.loads((out / "run.json").read_text())
    assert run["fall_strides"] == {str(j): int(s) for j, s in fall.items()}


def test_phases_come_from_the_stride_timing_not_a_frozen_time(short):
    e = ex.load_toml(short)
    r = runner.run(e, 1, n_strides=80)
    t = dict(r.records)
    t["fallen"] = t["fallen"].copy()
    t["fallen"][0, 70:] = True   # as if it fell at stride 70
    df = population_table(t, r.strides, e.protocol)
    assert (df.phase[:70] != "fallen").all() and (df.phase[70:] == "fallen").all()
    assert df.phase[69] == "post-adaptation" and np.isnan(df.time_s[70:]).all()


def _mixed_population(short, gain0=(0.0, 1.0, 1.0)):
    """Participant 0 falls (no feedback gains), the others walk on."""
    e = ex.load_toml(short)
    keys = lj.participant_keys(0, 3)
    params, sched = e.population(keys, gain_scaling=np.asarray(gain0))
    r = runner.run_population(keys, params, sched, 80)
    return e, r, r.table(e.protocol)


def test_summary_and_figure_show_falls_and_keep_every_panel(short, monkeypatch):
    e, r, df = _mixed_population(short)
    assert r.fallen.tolist() == [True, False, False]
    text = summary.summary(e, df, 1.0, 3, 80, r.fallen, r.fall_stride)
    assert f"falls: 1 of 3 (participant 0 at stride {r.fall_stride[0]})" in text
    assert "over the survivors" in text
    figs = []
    monkeypatch.setattr(writing, "save_figure", lambda fig, path: figs.append(fig))
    plots.save_panels(df, e, "x.png", {"gain_scaling": 0.5})
    ax = figs[0].axes
    assert len(ax) == 4 and "walking" in ax[3].get_ylabel()
    belt = [ln.get_ydata() for ln in ax[0].get_lines()]
    assert len(belt) == 2 and all(np.isfinite(y).all() and len(y) == 80 for y in belt)
    # Default allclose (rtol 1e-5): the same unit conversion, rounding only.
    assert np.allclose(belt[0][:5], 0.375 * np.sqrt(9.81 * 0.95))   # m/s, positive
    assert "(m/s)" in ax[0].get_ylabel()
    assert "(fast - slow)/(fast + slow)" in ax[1].get_ylabel()
    assert "non-dim" in ax[2].get_ylabel() and ax[3].get_xlabel() == "stride"
    labels = {t.get_text() for t in ax[0].texts}
    assert {"baseline", "adaptation", "post-adaptation"} <= labels
    title = figs[0]._suptitle.get_text()
    assert "--set gain_scaling=0.5" in title and "1 fell" in title


def test_figure_quartiles_are_pandas_quantiles_per_stride(short):
    """The figure reads a run's table as a (participants, strides) array; the bands are
    pandas' per-stride quantiles of it (NaN rows left out: a fall, stride 0's stance times)."""
    _, _, df = _mixed_population(short)
    for col in ("step_length_asymmetry", "step_time_asymmetry", "energy_rate"):
        want = df.groupby("stride")[col].quantile([0.25, 0.5, 0.75]).unstack()
        for rows in (df, df.sample(frac=1.0, random_state=0)):   # a run's, then any order
            strides, q = plots.quartiles(rows, col)
            np.testing.assert_array_equal(strides, want.index)
            # the same linear interpolation between the same order statistics, written
            # two ways (numpy, pandas): a few ulps
            np.testing.assert_allclose(q, want.to_numpy().T, rtol=1e-13, atol=1e-15)
    assert np.isnan(plots.quartiles(df, "step_time_asymmetry")[1][:, 0]).all()
    assert table.run_shape(df) == (3, 80)
    twice = pd.concat([df[df.participant == 0]] * 2)       # one participant, strides again
    assert table.run_shape(twice) is None and table.run_shape(df.iloc[:0]) is None


def test_noisy_belts_are_plotted_as_the_population_spread(monkeypatch):
    e = ex.get("abrupt-noisy")
    r = runner.run(e, 4, n_strides=80)
    df = r.table(e.protocol)
    figs = []
    monkeypatch.setattr(writing, "save_figure", lambda fig, path: figs.append(fig))
    plots.save_panels(df, e, "x.png")
    bands = figs[0].axes[0].collections   # interquartile bands of both belts
    assert len(bands) >= 2


# --- 3, 4, 5: bad input -------------------------------------------------------

@pytest.mark.parametrize("argv, needle", [
    (["run", "classic-split-belt", "--strides", "0"], "--strides=0"),
    (["run", "classic-split-belt", "--participants", "0"], "--participants=0"),
    (["sweep", "sweeps/learning_rate.toml", "--chunk-rows", "0"], "--chunk-rows=0"),
    (["sweep", "sweeps/learning_rate.toml", "--chunk-rows", "-3"], "--chunk-rows=-3"),
])
def test_zero_and_negative_counts_rejected(argv, needle, tmp_path, capsys, no_simulation,
                                           monkeypatch):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "out"
    assert cli.main(argv + ["--out", str(out)]) == 2
    one_line_error(capsys, needle)
    assert not out.exists()
    with pytest.raises(ValueError, match="chunk_rows"):
        sweep.run_sweep(os.path.join(ROOT, "sweeps", "learning_rate.toml"), str(out), False, 0)
    assert not out.exists()


def test_output_location_checked_before_simulating(tmp_path, capsys, no_simulation, short):
    f = tmp_path / "file"
    f.write_text("x")
    for out in (f, f / "sub"):
        for argv in (["run", str(short)], ["sweep", os.path.join(ROOT, "sweeps",
                                                                 "learning_rate.toml")],
                     ["report"]):
            assert cli.main(argv + ["--out", str(out), "--quiet"]) == 2
            one_line_error(capsys, str(out), "file, not a folder")
    assert f.read_text() == "x"


@pytest.mark.parametrize("text, needles", [
    (None, ["No such file"]),
    ('name = "x"\nstrides = 10\n[[phase]\n', ["TOML syntax error"]),
    ('name = "x"\nstrides = 10\n[[phase]]\nseconds = 60\n', ["phase 1", "'v1'"]),
    ('name = "x"\nstrides = 10\n[[phase]]\nseconds = "sixty"\nv1 = 0.35\n',
     ["phase 1 seconds", "'sixty'"]),
    ('name = "x"\nstrides = 10\n[settings]\nlearnin_rate = 1\n[[phase]]\nseconds = 6\nv1 = 0.35\n',
     ["[settings]", "learnin_rate"]),
    ('name = "x"\nstrides = 10\n[settings]\nmemory_rate = 3\n[[phase]]\nseconds = 6\nv1 = 0.35\n',
     ["[settings]", "memory_rate", "[0.0, 1.0]"]),
    ('name = "x"\nstrides = 0\n[[phase]]\nseconds = 6\nv1 = 0.35\n', ["strides = 0"]),
])
def test_toml_errors_are_one_line_naming_file_and_field(text, needles, tmp_path, capsys,
                                                        no_simulation):
    p = tmp_path / "exp.toml"
    if text is not None:
        p.write_text(text)
    assert cli.main(["run", str(p), "--out", str(tmp_path / "out")]) == 2
    one_line_error(capsys, str(p), *needles)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("grid, needles", [
    ("learnin_rate = [1e-4]", ["learnin_rate"]),
    ("memory_rate = [0.01, 3.0]", ["memory_rate", "[0.0, 1.0]"]),
    ("learning_rate = [-1e-4]", ["learning_rate"]),
    ("belt_noise_sd = [0.01]", ["belt_noise_sd", "no belt noise"]),
    ('learning_rate = ["fast"]', ["learning_rate", "'fast'"]),
])
def test_bad_sweep_spec_leaves_no_folder(grid, needles, tmp_path, capsys, no_simulation):
    p = tmp_path / "spec.toml"
    p.write_text(f'experiment = "classic-split-belt"\n[grid]\n{grid}\n')
    out = tmp_path / "out"
    assert cli.main(["sweep", str(p), "--out", str(out)]) == 2
    one_line_error(capsys, str(p), *needles)
    assert not out.exists()


def test_a_bug_still_shows_its_traceback(monkeypatch, short, tmp_path):
    def bug(*a, **k):
        raise TypeError("a bug")

    monkeypatch.setattr(runner, "run", bug)
    with pytest.raises(TypeError):
        cli.main(["run", str(short), "--out", str(tmp_path / "o"), "--quiet"])


# --- 6: Ctrl-C ------------------------------------------------------------------

def test_ctrl_c_during_a_run_exits_130_with_one_line(monkeypatch, short, tmp_path, capsys):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run", interrupted)
    out = tmp_path / "o"
    assert cli.main(["run", str(short), "--out", str(out), "--quiet"]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("locad: interrupted") and "no files" in err
    assert not out.exists()


def test_ctrl_c_during_a_sweep_says_how_to_resume(monkeypatch, short, tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'experiment = "{short}"\nparticipants = 2\n[grid]\n'
                    'learning_rate = [1e-4, 2e-4, 3e-4]\n')
    real, calls = runner.run_population, {"n": 0}

    def flaky(*a, **k):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(runner, "run_population", flaky)
    out = tmp_path / "sw"
    assert cli.main(["sweep", str(spec), "--out", str(out), "--chunk-rows", "2", "--quiet"]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "1 of 3 chunks done" in err
    assert not list(out.rglob(".tmp*"))
    resume = shlex.split(err.split("resume with: ")[1])
    assert resume[:2] == ["locad", "sweep"]
    monkeypatch.setattr(runner, "run_population", real)
    assert cli.main(resume[1:] + ["--quiet"]) == 0
    assert len(sweep.load(out)) == 6 * 80


@pytest.mark.slow
def test_sigint_to_a_running_command(tmp_path):
    env = dict(os.environ, PYTHONPATH=ROOT, LOCAD_NO_COMPILE_CACHE="1")
    # A suite started in the background inherits SIGINT ignored, and so would the child;
    # with a handler here, the child starts with the default, as from a terminal.
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        p = subprocess.Popen([sys.executable, "-m", "locad_jax.cli", "run", "classic-split-belt",
                              "--participants", "2", "--out", str(tmp_path / "o")],
                             cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True)
    finally:
        signal.signal(signal.SIGINT, before)
    buf = ""
    while "simulating" not in buf:
        ch = p.stderr.read(1)
        assert ch, buf
        buf += ch
    p.send_signal(2)
    rest = p.stderr.read()
    assert p.wait(timeout=120) == 130
    assert "Traceback" not in rest and "locad: interrupted" in rest
    assert not (tmp_path / "o").exists()


# --- 7: bitwise reproducibility -----------------------------------------------

def test_bitwise_same_numbers_at_any_population_size(short):
    e = ex.load_toml(short)
    runs = {P: runner.run(e, P, seed=3) for P in (1, 3, 5)}
    for P, r in runs.items():
        for k, v in r.records.items():
            assert np.array_equal(v[:1], runs[1].records[k], equal_nan=True), (P, k)
    one = runner.run(e, 1, seed=3, first=4)
    assert all(np.array_equal(runs[5].records[k][4:], v, equal_nan=True)
               for k, v in one.records.items())
    tables = {P: r.table(e.protocol) for P, r in runs.items()}
    pd.testing.assert_frame_equal(tables[5][tables[5].participant == 0], tables[1],
                                  check_exact=True)
    assert np.nanmax(np.abs(tables[5].step_length_asymmetry)) > 0.05   # crosses the split


def test_a_row_has_the_same_bits_in_a_large_block_as_in_a_small_one(short):
    """A population of LARGE_ROWS + 2 rows runs its first rows as one large block, its
    last two in a small one: each row's numbers are its 1-row run's (a small block), its
    table too."""
    from locad_jax.workflows.blocks import BLOCK_ROWS, LARGE_ROWS, block_index

    assert [len(b) for b in block_index(LARGE_ROWS + 2)] == [LARGE_ROWS, BLOCK_ROWS]
    e = ex.load_toml(short)
    big = runner.run(e, LARGE_ROWS + 2, seed=3)
    table = big.table(e.protocol)
    for j in (0, LARGE_ROWS - 1, LARGE_ROWS + 1):
        one = runner.run(e, 1, seed=3, first=j)
        for k, v in one.records.items():
            assert np.array_equal(big.records[k][j:j + 1], v, equal_nan=True), (j, k)
        mine = table[table.participant == j].reset_index(drop=True)
        pd.testing.assert_frame_equal(mine.assign(participant=0), one.table(e.protocol),
                                      check_exact=True)


def test_bitwise_same_sweep_at_any_chunk_size(short, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'experiment = "{short}"\nparticipants = 3\nseed = 1\n[grid]\n'
                    'learning_rate = [1.2e-4, 2.4e-4]\n')
    dfs = []
    for rows in (1, 2, None):
        out = tmp_path / f"c{rows}"
        sweep.run_sweep(spec, str(out), False, chunk_rows=rows)
        dfs.append(sweep.load(out).sort_values(["point", "participant", "stride"])
                   .reset_index(drop=True))
    for d in dfs[1:]:
        pd.testing.assert_frame_equal(dfs[0], d, check_exact=True)


# --- 8: run.json --------------------------------------------------------------

def _strict(text):
    def bad(c):
        raise ValueError(f"non-standard JSON constant {c}")

    return json.loads(text, parse_constant=bad)


def test_write_json_is_strict(tmp_path):
    writing.write_json({"a": float("inf"), "b": [float("nan"), -float("inf")]}, tmp_path / "x")
    d = _strict((tmp_path / "x").read_text())
    assert d == {"a": "inf", "b": ["nan", "-inf"]} and float(d["a"]) == np.inf


@pytest.mark.parametrize("builtin", [False, True])
def test_from_run_json_reproduces_the_table_bitwise(builtin, short, tmp_path, capsys):
    exp_arg = "classic-split-belt" if builtin else str(tmp_path / "mine.toml")
    if not builtin:
        (tmp_path / "mine.toml").write_text(SHORT)
    a, b = tmp_path / "a", tmp_path / "b"
    assert cli.main(["run", exp_arg, "--participants", "2", "--strides", "40", "--seed", "7",
                     "--set", "memory_rate=0.02", "--out", str(a), "--quiet"]) == 0
    rec = _strict((a / "run.json").read_text())
    assert rec["settings"]["prediction_error_threshold"] == "inf"
    assert rec["command"][:2] == ["locad", "run"] and rec["seed"] == 7
    assert set(rec["versions"]) >= {"locad_jax", "jax", "jaxlib", "numpy"}
    assert rec["experiment_spec"]["protocol"]["phases"][0]["label"] == "baseline"
    if not builtin:
        (tmp_path / "mine.toml").unlink()   # run.json alone is enough
    assert cli.main(["run", "--from", str(a / "run.json"), "--out", str(b), "--quiet"]) == 0
    assert (a / "strides.parquet").read_bytes() == (b / "strides.parquet").read_bytes()
    capsys.readouterr()
    assert cli.main(["run", "--from", str(a / "run.json"), "--seed", "1"]) == 2
    one_line_error(capsys, "--seed")


def test_experiment_round_trips_through_json():
    for name in ("classic-split-belt", "abrupt-noisy", "exo-positive", "gelsy-gradual"):
        e = ex.get(name)
        d = _strict(json.dumps(writing.json_safe(e.to_dict()), allow_nan=False))
        assert ex.Experiment.from_dict(d) == e


# --- 9: report and sensitivity figures ----------------------------------------

def test_comparison_boxes_name_condition_phase_measure_and_unit(monkeypatch):
    from locad_jax.analysis import report

    figs = []
    monkeypatch.setattr(writing, "save_figure", lambda fig, path: figs.append(fig))
    row = report.ROWS[0]
    tables = {"savings": None}
    monkeypatch.setattr(report.am, "phase_matrix", lambda df, phase, col: (phase,))
    monkeypatch.setattr(report.am, "time_constant",
                        lambda phase, skip: np.array([1.0, 2, 4, 3]) * (1 + phase.endswith("2")))
    table, values = report.table_s1(tables, [row])
    report.box_plots(values, table, "x.png")
    ax = figs[0].axes[0]
    ticks = [t.get_text().replace("\n", " ") for t in ax.get_xticklabels()]
    assert ticks == ["a: savings, adaptation 2", "b: savings, adaptation 1"]
    assert row.comparison in ax.get_title().replace("\n", " ")
    assert "(strides)" in ax.get_ylabel() and "time constant" in ax.get_ylabel()


def test_sensitivity_figures_log_axis_title_and_undefined_note(monkeypatch):
    from locad_jax.analysis import sensitivity

    rows = [{"point": g, "learning_rate": lr, "participant": j, "stride": s, "phase": "baseline",
             "energy_rate": 0.07, "step_length_asymmetry": 0.0, "fallen": False}
            for g, lr in enumerate([0.0, 1e-5, 1e-4, 1e-3]) for j in range(2) for s in range(3)]
    figs = []
    monkeypatch.setattr(writing, "save_figure", lambda fig, path: figs.append(fig))
    sensitivity.figures(pd.DataFrame(rows), ".", title="sweep lr")
    ax = figs[0].axes
    assert ax[0].get_xscale() == "symlog" and "sweep lr" in figs[0]._suptitle.get_text()
    assert any("undefined" in t.get_text() for t in ax[1].texts)   # no post-adaptation phase
    assert [t.get_text() for t in ax[0].get_xticklabels()] == ["0", "1e-05", "0.0001", "0.001"]


def test_parquet_dictionary_encodes_labels_and_flags_not_floats(tmp_path):
    df = pd.DataFrame({"participant": np.repeat(np.arange(3), 4), "stride": np.tile(
        np.arange(4, dtype=np.int32), 3), "energy_rate": np.linspace(0.05, 0.1, 12),
        "fallen": np.zeros(12, bool), "phase": ["baseline"] * 6 + ["adaptation"] * 6})
    path = tmp_path / "t.parquet"
    writing.write_parquet(df, path, {"energy_rate": {"unit": "u", "description": "d"}})
    meta = pq.ParquetFile(path).metadata.row_group(0)
    dictionary = {meta.column(i).path_in_schema for i in range(meta.num_columns)
                  if any("DICTIONARY" in e for e in meta.column(i).encodings)}
    assert dictionary == {"participant", "stride", "phase"}     # (Parquet's booleans: bits)
    pd.testing.assert_frame_equal(pd.read_parquet(path), df)


# --- 10: columns ------------------------------------------------------------------

def test_every_column_is_described_in_the_file_and_the_docs(short_run):
    with open(os.path.join(ROOT, "docs", "COLUMNS.md")) as f:
        assert f.read() == columns_markdown()
    schema = pq.read_schema(short_run / "strides.parquet")
    meta = json.loads(schema.metadata[b"locad.columns"])
    assert set(schema.names) <= set(columns()) and set(meta) == set(schema.names)
    assert meta["stride_frequency_hz"]["unit"] == "Hz" and "stride 0" in \
        meta["stride_frequency_hz"]["description"]
    assert schema.field("time_s").metadata[b"unit"] == b"s"
    with open(os.path.join(ROOT, "README.md")) as f:
        assert "docs/COLUMNS.md" in f.read()


def test_run_help_shows_defaults_and_points_to_locad_params(capsys):
    with pytest.raises(SystemExit):
        cli.main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "default: 8" in text and "locad params" in text and "--no-compile-cache" in text
    assert "(default: None)" not in text


# --- 11: start-up and compilation ----------------------------------------------

def _env(**kw):
    env = {k: v for k, v in os.environ.items() if k != "LOCAD_NO_COMPILE_CACHE"}
    return dict(env, PYTHONPATH=ROOT, **kw)


def test_listing_and_help_do_not_import_jax_pandas_or_matplotlib():
    code = ("import sys\nfrom locad_jax import cli\n"
            "for argv in (['experiments'], ['--help'], ['run', '--help']):\n"
            "    try:\n        cli.main(argv)\n    except SystemExit:\n        pass\n"
            "sys.exit(sum(m in sys.modules for m in ('jax', 'pandas', 'matplotlib')))\n")
    p = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "figure7aAbruptNoisy" in p.stdout


def test_progress_bar_says_compiling_first(short, capsys):
    e = ex.load_toml(short)
    runner.run(e, 1, n_strides=80, progress=True)
    err = capsys.readouterr().err
    assert "compiling" in err and "simulating" in err


def test_second_identical_run_uses_the_compile_cache(short, tmp_path):
    cache = tmp_path / "cache"
    cmd = [sys.executable, "-m", "locad_jax.cli", "run", str(short), "--participants", "1",
           "--strides", "20", "--quiet"]
    counts = []
    for j in range(2):
        p = subprocess.run(cmd + ["--out", str(tmp_path / f"r{j}")], env=_env(
            XDG_CACHE_HOME=str(cache)), capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
        counts.append(len(list((cache / "locad_jax" / "jax").iterdir())))
    assert counts[0] > 0 and counts[1] == counts[0]
