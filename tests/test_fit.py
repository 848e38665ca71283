"""Fitting to observed curves (`locad fit`, locad_jax.workflows.fitting): the loader's checks,
the command line, and recovery of known parameters (slow).

Recovery: observed curves are simulated at known parameters with one noise seed
(4 participants, `runner.run(...).table()`, written to CSV and read back), and
fitted with another seed (K=4 model participants, common random numbers),
starting away from the truth. The protocol is the classic split belt's with the
baseline shortened to 30 s, so that the split comes at stride 36 (the classic
protocol's comes at stride ~555) and 400 strides show the adaptation. Recovery from
each lab format (windows of per-leg lengths, wide tables, energy, several conditions) is
docs/FITTING.md's worked example (tests/test_fitting_docs.py).
"""

import json
import os
import time

import numpy as np
import pandas as pd
import pytest

from locad_jax import cli
from locad_jax.model import constants
from locad_jax.workflows import experiments
from locad_jax.workflows import fitting
from locad_jax.workflows import protocols as pr
from locad_jax.workflows.measures import CALORIMETRY_TAU_S

N_STRIDES = 400
SHORT = pr.Protocol([pr._P(30, pr.TIED, label="baseline"),
                     pr._P(1790, pr.FAST, pr.SLOW, "adaptation")])


def _write(tmp_path, name, df):
    path = tmp_path / name
    df.to_csv(path, index=False)
    return str(path)


def _good(n=12, participants=(0, 1)):
    return pd.DataFrame({"participant": np.repeat(participants, n),
                         "stride": np.tile(np.arange(n), len(participants)),
                         "step_length_asymmetry": np.linspace(-0.1, 0.0, n * len(participants))})


# --- The loader (fast) -----------------------------------------------------------

def test_load_observed_keeps_valid_rows_and_ignores_empty_ones(tmp_path):
    df = _good()
    df["speed"] = 1.0                                  # optional columns are kept
    df.loc[3, "step_length_asymmetry"] = np.nan        # an empty value: ignored
    df = pd.concat([df, pd.DataFrame({"participant": [1], "stride": [np.nan],
                                      "step_length_asymmetry": [0.2]})])
    out = fitting.load_observed(_write(tmp_path, "obs.csv", df.sample(frac=1, random_state=0)))
    assert len(out) == 23 and "speed" in out.columns
    assert out.stride.dtype == np.int64
    assert list(out.participant) == sorted(out.participant)
    assert 3 not in set(out[out.participant == 0].stride)


@pytest.mark.parametrize("change, words", [
    (lambda d: d.drop(columns="stride"), ["'stride'", "missing"]),
    (lambda d: d.drop(columns="step_length_asymmetry"), ["'step_length_asymmetry'", "missing"]),
    (lambda d: d.assign(step_length_asymmetry=d.step_length_asymmetry.astype(object)
                        .where(d.index != 5, "abc")), ["'step_length_asymmetry'", "non-numeric",
                                                       "'abc'"]),
    (lambda d: d.assign(stride=d.stride.astype(object).where(d.index != 2, "x")),
     ["'stride'", "non-numeric"]),
    (lambda d: d.assign(stride=d.stride + 0.5), ["'stride'", "integers"]),
    (lambda d: pd.concat([d, d.iloc[[4]]]), ["'participant', 'stride'", "twice"]),
    (lambda d: d[(d.participant == 0) | (d.stride < 5)], ["participant 1", "5 valid strides",
                                                         f"at least {fitting.MIN_STRIDES}"]),
])
def test_load_observed_rejects_bad_data_naming_file_and_column(tmp_path, change, words):
    path = _write(tmp_path, "bad.csv", change(_good()))
    with pytest.raises(ValueError) as err:
        fitting.load_observed(path)
    msg = str(err.value)
    assert path in msg
    for w in words:
        assert w in msg, msg


def test_load_observed_rejects_unreadable_files(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        fitting.load_observed(str(tmp_path / "none.csv"))
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(ValueError, match="empty.csv"):
        fitting.load_observed(str(empty))


def test_fitted_names_are_checked_and_mapped_to_free_space():
    trs = fitting.transforms(["learning_rate", "memory_rate", "nominal_energy"])
    trs.append(fitting.transforms(["learning_rate"], {"learning_rate": (1e-6, 1e-2)})[0])
    assert [t.kind for t in trs] == ["log", "logit", "identity", "log-logit"]
    for t, x in zip(trs, (1.2e-4, 0.01, 0.3, 4e-5)):
        # log/exp and logit/logistic round trips: rounding ~ eps |z| (free value z); 1e-12 loose.
        assert float(t.from_free(t.to_free(x))) == pytest.approx(x, rel=1e-12)
    with pytest.raises(ValueError, match="learnin_rate: unknown"):
        fitting.transforms(["learnin_rate"])
    with pytest.raises(ValueError, match="gains: only scalar"):
        fitting.transforms(["gains"])
    with pytest.raises(ValueError, match="twice"):
        fitting.transforms(["learning_rate", "learning_rate"])


def test_locad_fit_rejects_bad_input_before_simulating(tmp_path, capsys):
    good = _write(tmp_path, "good.csv", _good())
    bad = _write(tmp_path, "bad.csv", _good().drop(columns="step_length_asymmetry"))
    out = str(tmp_path / "out")
    assert cli.main(["fit", bad, "--experiment", "classic-split-belt", "--out", out]) == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err and "'step_length_asymmetry' is missing" in err
    assert cli.main(["fit", good, "--experiment", "classic-split-belt", "--fit",
                     "learning_rate,explorat", "--out", out]) == 2
    assert "explorat: unknown parameter" in capsys.readouterr().err
    assert cli.main(["fit", good, "--experiment", "no-such", "--out", out]) == 2
    assert cli.main(["fit", good, "--experiment", "classic-split-belt",
                     "--participants-model", "0", "--out", out]) == 2
    assert "--participants-model=0" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# --- End to end (slow) -----------------------------------------------------------

def _short(name):
    return experiments.find(name)._replace(protocol=SHORT, n_strides=N_STRIDES,
                                           name=f"{name}-short-baseline")


@pytest.fixture(scope="module")
def observed(tmp_path_factory):
    """Observed curves of 4 participants (noise seed 0) at two settings: the
    learning-rate-lower experiment (learning rate 4e-5) and the classic split belt's
    defaults; written to CSV and loaded back. Also the runner's records."""
    from locad_jax.workflows import runner

    d = tmp_path_factory.mktemp("observed")
    out = {}
    for name in ("learning-rate-lower", "classic-split-belt"):
        exp = _short(name)
        res = runner.run(exp, 4, 0, N_STRIDES)
        table = res.table(exp.protocol)
        path = d / f"{name}.csv"
        table[table.stride >= 20][["participant", "stride", "step_length_asymmetry",
                                   "phase"]].to_csv(path, index=False)
        out[name] = (exp, fitting.load_observed(str(path)), res, table)
    return out


@pytest.mark.slow
def test_model_asymmetry_is_the_tables(observed):
    _, _, res, table = observed["classic-split-belt"]
    sla = np.asarray(fitting.model_sla(res.records)).reshape(-1)
    # The same JAX function on the same records (eager against the table's jit; x2 is exact,
    # nothing else fuses): equal bits expected; 1e-14 is ~45 eps.
    np.testing.assert_allclose(sla, table.step_length_asymmetry.to_numpy(), rtol=1e-14, atol=0)
    curve = np.asarray(fitting.population_curve(res.records))[:, 0]
    # A 4-term mean summed in another order: <= 4 eps max|x| ~ 2e-16 absolute (|SLA| < 0.3);
    # atol 1e-15 covers it where the mean cancels, rtol 1e-13 elsewhere.
    np.testing.assert_allclose(curve, table.groupby("stride").step_length_asymmetry.mean(),
                               rtol=1e-13, atol=1e-15)


def _recover(exp, obs, names, start, iterations=30):
    t0 = time.perf_counter()
    res = fitting.fit(obs, exp, names, seed=1, participants_model=4, starts=2,
                      iterations=iterations, start_values=start)
    return res, time.perf_counter() - t0


@pytest.fixture(scope="module")
def lr_fit(observed):
    exp, obs, _, _ = observed["learning-rate-lower"]
    true = float(exp.params().learning_rate)
    res, wall = _recover(exp, obs, ["learning_rate"], {"learning_rate": 1.5 * true})
    return true, res, wall


@pytest.mark.slow
def test_recovers_the_learning_rate_within_10_percent(lr_fit):
    true, res, wall = lr_fit
    fitted = res.values["learning_rate"]
    lo, hi = res.ci["learning_rate"]
    print(f"learning rate: true {true:.4g}, fitted {fitted:.4g}, CI {lo:.4g}..{hi:.4g}, "
          f"participants {res.participants.learning_rate.round(7).tolist()}, {wall:.0f} s")
    # Measured over fit seeds 1-3: +2.4%, -3.3%, -4.3% (docs/FITTING.md); 10% is ~2x the
    # worst. The loss must at least halve from the best start: a loose progress criterion.
    assert abs(fitted / true - 1) < 0.10
    assert lo < fitted < hi                       # participants' fits differ: a real interval
    assert res.loss < 0.5 * min(res.info["group_initial_losses"])
    assert len(res.participants) == 4 and res.participants.learning_rate.between(
        0.5 * true, 2 * true).all()


@pytest.mark.slow
def test_joint_fit_recovers_learning_rate_and_gain_scaling_within_25_percent(observed):
    """Two parameters that shape different parts of the curve: the feedback gains'
    scaling sets the jump at the split, the learning rate the adaptation after it
    (recovery errors over three fit seeds: docs/DIFFERENTIABLE.md). The learning rate and
    exploration at the default rate are not jointly identifiable over 400 strides."""
    exp, obs, _, _ = observed["learning-rate-lower"]
    p = exp.params()
    true = {"learning_rate": float(p.learning_rate), "gain_scaling": float(p.gain_scaling)}
    start = {"learning_rate": 1.5 * true["learning_rate"], "gain_scaling": true["gain_scaling"] / 1.3}
    res, wall = _recover(exp, obs, list(true), start)
    print("joint:", {n: (true[n], res.values[n], res.ci[n]) for n in true}, f"{wall:.0f} s")
    for n in true:
        # Measured over fit seeds 1-3: learning rate -0.3% to -3.7%, gain_scaling -0.4% to +0.6%
        # (docs/FITTING.md); 25% is a loose bound, below the starts' 50% and 30% offsets.
        assert abs(res.values[n] / true[n] - 1) < 0.25, n
    assert res.loss < 0.5 * min(res.info["group_initial_losses"])


@pytest.mark.slow
def test_locad_fit_writes_json_table_and_figure(lr_fit, tmp_path, capsys, monkeypatch):
    """The command's files and summary, with the recovery fit's result (the whole
    command runs end to end in docs/DIFFERENTIABLE.md's example)."""
    _, res, _ = lr_fit
    obs = res.observed
    path = _write(tmp_path, "obs.csv", obs)
    seen = {}

    def fake_fit(observed, exp, names, **kw):
        seen.update(kw, names=names, exp=exp.name, rows=len(observed))
        return res

    monkeypatch.setattr(fitting, "fit", fake_fit)
    out = tmp_path / "fit"
    rc = cli.main(["fit", path, "--experiment", "learning-rate-lower", "--fit", "learning_rate",
                   "--strides", "400", "--participants-model", "4", "--starts", "2",
                   "--iterations", "30", "--seed", "1", "--out", str(out), "--quiet"])
    assert rc == 0
    assert seen["names"] == ["learning_rate"] and seen["n_strides"] == 400
    assert seen["seed"] == 1 and seen["participants_model"] == 4 and seen["rows"] == len(obs)
    rec = json.loads((out / "fit.json").read_text())
    lr = rec["parameters"]["learning_rate"]
    assert set(lr) == {"value", "ci_low", "ci_high", "participants"}
    assert lr["value"] == res.values["learning_rate"]
    assert set(lr["participants"]) == {"0", "1", "2", "3"}
    assert rec["experiment"] == "learning-rate-lower-short-baseline" and rec["strides"] == 400
    assert rec["seed"] == 1 and rec["iterations"] == 30 and "bootstrap" in rec["interval"]
    assert "Adam" in rec["method"] and "jax" in rec["versions"] and np.isfinite(rec["loss"])
    assert rec["command"][:2] == ["locad", "fit"]
    fits = pd.read_csv(out / "fits.csv")
    assert list(fits.columns) == ["participant", "learning_rate", "loss", "converged"]
    # Written by pandas with 17 digits (round trip): equal bits expected; 1e-12 is loose.
    np.testing.assert_allclose(fits.learning_rate, res.participants.learning_rate, rtol=1e-12)
    assert 1000 < (out / "fit.png").stat().st_size < 300_000
    assert not list(out.glob(".tmp*"))
    assert "learning_rate: group" in capsys.readouterr().out


# --- observations aligned to a phase or a time (issue 23, item 1) -----------------------

@pytest.fixture(scope="module")
def speed_changes():
    """tied-speed-changes, its stride timing and one participant's table."""
    from locad_jax.workflows import runner

    e = experiments.get("tied-speed-changes")
    return e, fitting.stride_times(e), runner.run(e, 1, 0).table(e.protocol)


def _aligned(rows):
    return pd.DataFrame(rows).assign(step_length_asymmetry=0.01)


def test_phase_aligned_rows_are_the_tables_strides(speed_changes, tmp_path):
    """Windows as labs record them (the last strides of one phase, the first of the next),
    read from a file: each row lands on the stride the table labels so."""
    e, times, table = speed_changes
    rows = [{"participant": p, "phase": ph, "phase_stride": k} for p in ("a", "b")
            for ph, ks in (("baseline", range(-6, 0)), ("speed 1", range(6)),
                           ("speed 3", range(-3, 3))) for k in ks]
    obs = fitting.load_observed(_write(tmp_path, "w.csv", _aligned(rows)), e)
    want = []
    for ph, ks in (("baseline", range(-6, 0)), ("speed 1", range(6)), ("speed 3", range(-3, 3))):
        st = table[table.phase == ph].stride.to_numpy()
        want += sorted(st[k] for k in ks)
    got = obs[obs.participant == "a"].stride.tolist()
    assert got == sorted(want) and obs[obs.participant == "b"].stride.tolist() == got


def test_time_aligned_rows_take_the_stride_under_way(speed_changes):
    e, times, table = speed_changes
    t = table.time_s.to_numpy()
    obs = _aligned({"participant": 0, "time_s": [t[0], t[5] + 1e-6, t[400] - 1e-6,
                                                  t[999]]}).assign(source_row=range(1, 5))
    assert fitting.align(obs, e, times=times).stride.tolist() == [0, 5, 399, 999]


@pytest.mark.parametrize("rows, match", [
    ({"participant": 0, "phase": "speed 9", "phase_stride": 0},
     r"^w\.csv: column 'phase': 'speed 9' in row 1 is not a phase of experiment "
     r"'tied-speed-changes' \(its phases: baseline, speed 1, "),
    ({"participant": 0, "phase": "speed 1", "phase_stride": 100000},
     r"^w\.csv: column 'phase_stride': 100000 in row 1 is beyond phase 'speed 1', which has "
     r"\d+ strides \(0 to \d+, or -\d+ to -1 from its end\)$"),
    ({"participant": 0, "phase": "speed 1", "phase_stride": 1.5},
     r"^w\.csv: column 'phase_stride' must hold integers, got 1\.5 in row 1$"),
    ({"participant": 0, "time_s": -3.0},
     r"^w\.csv: column 'time_s': -3\.0 in row 1 is not a time within experiment "
     r"'tied-speed-changes' \(0 to \d+\.\d s\)$"),
])
def test_alignment_errors_name_file_row_and_column(speed_changes, tmp_path, rows, match):
    e, times, _ = speed_changes
    path = _write(tmp_path, "w.csv", _aligned([rows] * 12))
    with pytest.raises(ValueError, match=match.replace("w\\.csv", ".*w\\.csv")):
        fitting.load_observed(path, e)


def test_rows_without_a_stride_need_an_alignment_and_the_experiment(tmp_path):
    path = _write(tmp_path, "w.csv", _aligned([{"participant": 0, "phase": "baseline",
                                                "phase_stride": 0}] * 12))
    with pytest.raises(ValueError, match=r"w\.csv: rows aligned by phase\+phase_stride or "
                                         r"time_s need the experiment \(--experiment\)"):
        fitting.load_observed(path)
    bare = _write(tmp_path, "b.csv", _aligned([{"participant": 0}] * 12))
    with pytest.raises(ValueError, match=r"b\.csv: column 'stride' is missing \(each row needs "
                                         r"its stride: stride or phase\+phase_stride or time_s"):
        fitting.load_observed(bare, experiments.get("tied-speed-changes"))


# --- wide tables (issue 23, item 3) ----------------------------------------------------

def test_wide_table_is_the_long_one(tmp_path):
    """One row per participant: an id, a condition, a count and stride0..strideN,
    blank-padded; strides at or beyond the count and blanks are dropped."""
    long = _good(12, participants=(7, 8))
    wide = long.pivot(index="participant", columns="stride", values="step_length_asymmetry")
    wide.columns = [f"stride{k}" for k in wide.columns]
    wide = wide.reset_index().rename(columns={"participant": "subject"})
    wide["condition"] = "2:1"
    wide["num_strides"] = [12, 11]
    wide.loc[1, "stride11"] = np.nan          # padding beyond the count
    wide.loc[0, "stride3"] = np.nan           # a gap
    path = _write(tmp_path, "wide.csv", wide)
    got = fitting.load_observed(path, format="wide", id_column="subject",
                                count_column="num_strides")
    want = long[(long.participant == 7) & (long.stride != 3)
                | (long.participant == 8) & (long.stride < 11)]
    np.testing.assert_array_equal(got.stride, want.stride)
    np.testing.assert_array_equal(got.participant, want.participant)
    # Default rtol 1e-7: the same values reshaped through a CSV (exact round trip).
    np.testing.assert_allclose(got.step_length_asymmetry, want.step_length_asymmetry)
    assert (got.condition == "2:1").all() and fitting.ROW in got


@pytest.mark.parametrize("edit, kw, match", [
    (None, {}, r"wide\.csv: a wide table needs --id-column"),
    (None, {"id_column": "who"}, r"wide\.csv: --id-column 'who' is not a column"),
    (("stride4", 0, "x1"), {"id_column": "subject"},
     r"wide\.csv: column 'stride4' has a non-numeric value 'x1' in row 1$"),
    (("num_strides", 1, 2.5), {"id_column": "subject", "count_column": "num_strides"},
     r"wide\.csv: column 'num_strides' must hold integers >= 0, got 2\.5 in row 2$"),
])
def test_wide_table_errors_name_file_row_and_column(tmp_path, edit, kw, match):
    wide = pd.DataFrame({"subject": [1, 2], "num_strides": [12, 12],
                         **{f"stride{k}": [0.01 * k, 0.02 * k] for k in range(12)}})
    if edit:
        col, row, value = edit
        wide[col] = wide[col].astype(object)
        wide.loc[row, col] = value
    with pytest.raises(ValueError, match=match):
        fitting.load_observed(_write(tmp_path, "wide.csv", wide), format="wide", **kw)


def test_fit_command_reads_wide_tables(tmp_path, capsys, no_simulation):
    wide = pd.DataFrame({"subject": [1], **{f"stride{k}": [0.01] for k in range(12)}})
    path = _write(tmp_path, "wide.csv", wide)
    argv = ["fit", path, "--experiment", "classic-split-belt", "--format", "wide",
            "--out", str(tmp_path / "o")]
    assert cli.main(argv) == 2
    assert "wide.csv: a wide table needs --id-column" in capsys.readouterr().err
    assert cli.main(argv + ["--id-column", "nobody"]) == 2
    assert "--id-column 'nobody' is not a column" in capsys.readouterr().err


# --- step lengths per leg in metres (issue 23, item 2) ---------------------------------

def _lengths(n=12, participants=(0, 1)):
    df = _good(n, participants).drop(columns="step_length_asymmetry")
    df["step_length_fast"] = np.linspace(0.60, 0.66, len(df))
    df["step_length_slow"] = np.linspace(0.70, 0.64, len(df))
    return df


def test_per_leg_step_lengths_make_the_asymmetry(tmp_path):
    """(D_fast - D_slow) / (D_fast + D_slow) from fast/slow lengths, or from left/right ones
    with the fast leg named by --fast-leg or a fast_leg column (fitting.SLA_CONVENTION)."""
    df = _lengths()
    want = (df.step_length_fast - df.step_length_slow) / (df.step_length_fast + df.step_length_slow)
    got = fitting.load_observed(_write(tmp_path, "fs.csv", df))
    # the same three IEEE operations on the same numbers: equal to a few ulp
    np.testing.assert_allclose(got.step_length_asymmetry, want, rtol=1e-15)
    lr = df.rename(columns={"step_length_fast": "step_length_right",
                            "step_length_slow": "step_length_left"})
    got = fitting.load_observed(_write(tmp_path, "lr.csv", lr), fast_leg="right")
    np.testing.assert_allclose(got.step_length_asymmetry, want, rtol=1e-15)
    # Default rtol 1e-7: the column copied through a CSV (exact).
    np.testing.assert_allclose(got.step_length_fast, df.step_length_fast)
    lr["fast_leg"] = "left"            # a column per row; the left leg fast: the sign flips
    got = fitting.load_observed(_write(tmp_path, "lc.csv", lr))
    np.testing.assert_allclose(got.step_length_asymmetry, -want, rtol=1e-15)


@pytest.mark.parametrize("edit, kw, match", [
    ("rename", {}, r"lr\.csv: columns 'step_length_left', 'step_length_right': name the leg "
                   r"on the faster belt \(--fast-leg left\|right"),
    ("rename", {"fast_leg": "up"}, r"lr\.csv: fast leg 'up' in row 1: must be left or right"),
    ("zero", {}, r"lr\.csv: column 'step_length_slow' must hold step lengths > 0 \(m\), got "
                 r"0\.0 in row 3"),
    ("drop", {}, r"lr\.csv: column 'step_length_asymmetry' is missing \(or per-leg step "
                 r"lengths in metres"),
])
def test_per_leg_step_length_errors_name_file_row_and_column(tmp_path, edit, kw, match):
    df = _lengths()
    if edit == "rename":
        df = df.rename(columns={"step_length_fast": "step_length_right",
                                "step_length_slow": "step_length_left"})
    elif edit == "zero":
        df.loc[2, "step_length_slow"] = 0.0
    else:
        df = df.drop(columns="step_length_slow")
    with pytest.raises(ValueError, match=match):
        fitting.load_observed(_write(tmp_path, "lr.csv", df), **kw)


def test_step_lengths_target_needs_per_leg_lengths():
    exp = experiments.get("classic-split-belt")
    with pytest.raises(ValueError, match=r"fit target='step_lengths': the observations have "
                                         r"no column 'step_length_fast'"):
        fitting.fit(_good(), exp, target="step_lengths", iterations=1)
    with pytest.raises(ValueError, match=r"fit target='length'"):
        fitting.fit(_good(), exp, target="length", iterations=1)


@pytest.mark.slow
def test_model_step_lengths_are_the_tables_in_metres(observed):
    """The fast leg's step is the one landing on the faster belt (the table's
    step_length_even while belt 1 is fast), times the protocol's leg length."""
    exp, _, res, table = observed["classic-split-belt"]
    L = exp.protocol.leg_length
    got = np.asarray(fitting.model_step_lengths(res.records, L)).reshape(-1, 2)
    belt2 = np.abs(table.v_belt2) > np.abs(table.v_belt1)
    fast = np.where(belt2, table.step_length_odd, table.step_length_even) * L
    slow = np.where(belt2, table.step_length_even, table.step_length_odd) * L
    # one product by L of the same D (the table's from the same records): a few ulp
    np.testing.assert_allclose(got[:, 0], fast, rtol=1e-15)
    np.testing.assert_allclose(got[:, 1], slow, rtol=1e-15)
    sla = (got[:, 0] - got[:, 1]) / (got[:, 0] + got[:, 1])
    # (f - s)/(f + s) of lengths times L against the table's of unscaled lengths: the
    # cancellation in f - s (|asymmetry| >~ 1e-4) amplifies the ulp of f, s ~1e4-fold
    np.testing.assert_allclose(sla, table.step_length_asymmetry, rtol=1e-12, atol=1e-15)


# --- fits that survive a rough objective (issue 23, item 7) ----------------------------

@pytest.mark.slow
def test_cmaes_and_the_grid_find_the_learning_rate_the_gradient_misses_from_far_away(observed):
    """Started at 100x the true learning rate (bounds 1e-6..1e-2, searched in log), where
    the loss is flat in it, Adam (10 iterations) stays there; CMA-ES (15 generations)
    finds the truth in nearly every seed and a 20-cell grid (log-spaced over the bounds:
    neighbouring cells a factor 1.58 apart) finds it."""
    exp, obs, _, _ = observed["learning-rate-lower"]
    true = float(exp.params().learning_rate)
    kw = dict(seed=1, participants_model=4, start_values={"learning_rate": 100 * true},
              bounds={"learning_rate": (1e-6, 1e-2)}, starts=1)
    got = {m: fitting.fit(obs, exp, ["learning_rate"], method=m, **kw, **extra)
           for m, extra in (("gradient", {"iterations": 10}), ("cmaes", {"iterations": 15}),
                            ("grid", {"grid": 20}))}
    err = {m: got[m].values["learning_rate"] / true - 1 for m in got}
    cma = [got["cmaes"].values["learning_rate"] / true - 1] + [
        fitting.fit(obs, exp, ["learning_rate"], method="cmaes", iterations=15,
                    **{**kw, "seed": s}).values["learning_rate"] / true - 1 for s in range(2, 7)]
    print("far start, relative error:", err, "CMA-ES seeds 1-6:", np.round(cma, 3),
          {m: round(r.info["wall_s"]) for m, r in got.items()})
    assert abs(err["gradient"]) > 1.0                 # it stays near its start
    # Loose recovery bound: fitted alone the learning rate comes within 2-4% (docs/
    # FITTING.md); 15% is the docs' recovery bound, far below the start's 99x error.
    # CMA-ES is random: on the flat plateau a run can drift to the upper bound instead
    # (measured over seeds 1-12: 1 run did; with a first step of 1 instead of 2, 5 did),
    # so 5 of 6.
    assert sum(abs(e) < 0.15 for e in cma) >= 5
    # the grid's best cell: the one nearest the truth, within half a cell (0.1 decades)
    assert abs(np.log10(1 + err["grid"])) < 0.1 + 0.02 and got["grid"].converged
    assert got["grid"].info["grid_points"] == 20
    cells = np.asarray(got["grid"].info["grid_axes"]["learning_rate"])
    # Ratios of log-spaced cells: exp/log rounding, ~eps |log x| ~ 2e-15; 1e-9 is loose.
    np.testing.assert_allclose(cells[1:] / cells[:-1], 10 ** 0.2, rtol=1e-9)
    assert "CMA-ES" in got["cmaes"].info["method"] and got["cmaes"].iterations == 15


# --- metabolic energy time courses (issue 23, item 4) ----------------------------------

def test_energy_samples_in_one_stride_are_averaged(speed_changes, tmp_path):
    exp, times, _ = speed_changes
    t0, t1, _ = times
    ts = np.concatenate([np.linspace(t0[k], t1[k], 4)[1:3] for k in range(5, 17)])  # 2 per stride
    df = pd.DataFrame({"participant": 3, "time_s": ts, "energy_rate": np.arange(len(ts), dtype=float)})
    got = fitting.load_energy(_write(tmp_path, "e.csv", df), exp)
    np.testing.assert_array_equal(got.stride, np.arange(5, 17))
    # Default rtol 1e-7: means of two small integers (exact).
    np.testing.assert_allclose(got.energy, np.arange(12) * 2 + 0.5)
    assert "energy_rate" in got and fitting.ROW in got


@pytest.mark.parametrize("df, match", [
    (pd.DataFrame({"participant": [0], "time_s": [1.0]}), r"e\.csv: an energy table needs "
     r"exactly one of the columns energy_percent_change, energy_rate"),
    (pd.DataFrame({"participant": [0] * 12, "time_s": np.arange(12.0),
                   "energy_rate": ["x"] + [1.0] * 11}),
     r"e\.csv: column 'energy_rate' has a non-numeric value 'x' in row 1"),
    (pd.DataFrame({"participant": [0] * 3, "time_s": np.arange(3.0), "energy_rate": 1.0}),
     r"e\.csv: column 'energy_rate': participant 0 has 2 strides with a sample, needs at "
     r"least 10"),                     # samples at 0, 1, 2 s: two strides of ~1.15 s
    (pd.DataFrame({"participant": [0] * 3, "energy_rate": 1.0}),
     r"e\.csv: column 'time_s' is missing"),
])
def test_energy_table_errors_name_file_row_and_column(speed_changes, tmp_path, df, match):
    with pytest.raises(ValueError, match=match):
        fitting.load_energy(_write(tmp_path, "e.csv", df), speed_changes[0])


def test_energy_percent_change_needs_its_onset_phase():
    exp = _short("classic-split-belt")
    e = pd.DataFrame({"participant": 0, "stride": np.arange(12),
                      "energy_percent_change": np.linspace(0, -5, 12)})
    with pytest.raises(ValueError, match=r"energy_percent_change: name the phase it is "
                                         r"relative to \(--energy-onset PHASE"):
        fitting.fit(e, exp, target="energy", iterations=1)
    with pytest.raises(ValueError, match=r"--energy-onset 'split': not a phase"):
        fitting.fit(e, exp, target="energy", energy_onset="split", iterations=1)


@pytest.mark.slow
def test_model_energy_is_the_tables_calorimetry(observed):
    exp, _, res, table = observed["classic-split-belt"]
    tau = CALORIMETRY_TAU_S / constants.time_unit(exp.protocol.leg_length)
    got = np.asarray(fitting.model_energy(res.records, -1, tau)).reshape(-1)
    # the same lag recursion (vmapped against per participant): rounding of ~1e3 steps of
    # a contraction, ~1e3 eps at most
    np.testing.assert_allclose(got, table.metabolic_rate_calorimetry, rtol=1e-13)
    pct = np.asarray(fitting.model_energy(res.records, 40, tau))
    lag = got.reshape(pct.shape)
    # 100 (x / x0 - 1) of the same lagged rates: its cancellation near x0 needs an atol
    np.testing.assert_allclose(pct, 100 * (lag / lag[:, 40:41] - 1), rtol=1e-12, atol=1e-12)


# --- which theory explains the data (issue 23, item 8) ---------------------------------

@pytest.fixture(scope="module")
def theory_data():
    """Observations simulated under two theories (4 participants, noise seed 0) of the
    short-baseline classic split belt."""
    from locad_jax.workflows import runner, theories

    out = {}
    for th in ("energy-plus-symmetry", "symmetry"):
        exp = theories.apply(_short("classic-split-belt"), th)
        table = runner.run(exp, 4, 0, N_STRIDES).table(exp.protocol)
        out[th] = fitting.check_observed(
            table[table.stride >= 20][["participant", "stride", "step_length_asymmetry"]])
    return out


@pytest.mark.slow
@pytest.mark.parametrize("truth", ["energy-plus-symmetry", "symmetry"])
def test_theory_comparison_ranks_the_generating_theory_first(theory_data, truth, tmp_path):
    from locad_jax.workflows import theory_comparison as tc

    names = ["energy-plus-symmetry", "symmetry"]
    table, fits = tc.compare(theory_data[truth], _short("classic-split-belt"), names, seed=1,
                             participants_model=4, starts=1, iterations=20)
    print(truth, table[["theory", "held_out_mse", "in_sample_mse", "aic", "p_vs_best"]])
    assert table.theory.iloc[0] == truth
    assert list(table["rank"]) == [1, 2] and set(table.theory) == set(names)
    assert (table.held_out_mse >= table.in_sample_mse * 0.5).all()
    assert table.k.tolist() == [len(fits[t].names) + 1 for t in table.theory]
    ll = table.log_likelihood
    # Default rtol 1e-7: the same formulas (rounding of a two-term sum).
    np.testing.assert_allclose(table.aic, 2 * table.k - 2 * ll)
    np.testing.assert_allclose(table.bic, table.k * np.log(table.n_observations) - 2 * ll)
    assert "lambda_energy" in table.columns and np.isnan(
        table.set_index("theory").loc["symmetry", "lambda_energy"])
    paths = tc.write(table, fits, str(tmp_path))
    assert pd.read_csv(paths[0]).theory.tolist() == table.theory.tolist()
    assert all(os.path.getsize(p) > 500 for p in paths)


# --- several conditions (issue 23, item 5) ----------------------------------------------

def test_condition_errors_name_the_row(tmp_path):
    df = pd.concat([_good().assign(condition="a"), _good().assign(condition="c")])
    conds = {"a": _short("classic-split-belt"), "b": _short("classic-split-belt")}
    with pytest.raises(ValueError, match=r"o\.csv: column 'condition': 'c' in row 25 is not a "
                                         r"condition given \(--condition LABEL=EXPERIMENT: a, b\)"):
        fitting.fit(fitting.load_observed(_write(tmp_path, "o.csv", df), conds), conds)
    with pytest.raises(ValueError, match=r"columns 'participant', 'stride', 'condition': "
                                         r"participant 0 has stride 3 twice in condition a"):
        fitting.check_observed(pd.concat([_good(), _good().iloc[3:4]]).assign(condition="a"),
                               experiment=conds)
    with pytest.raises(ValueError, match=r"--per-condition memory_rate: not a fitted parameter"):
        fitting.fit(_good().assign(condition="a"), conds, per_condition=["memory_rate"])
