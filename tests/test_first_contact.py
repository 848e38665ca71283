"""Issue 22: first contact, round two. User protocols in treadmill units, falls with a
reason, size guards, a strict ``--from``, one rule for phases, sweeps from the command
line, fits that say when they mislead, smaller edges, formats a researcher can find,
tests without the golden data.

One short protocol in m/s (``MPS``, 2 participants, 40 strides) is run once for the
module; the other tests check input before anything runs.
"""

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from cli_checks import one_line_error

from locad_jax import cli
from locad_jax.model import constants as C
from locad_jax.workflows import experiments as ex
from locad_jax.workflows import fitting, plots, runner
from locad_jax.workflows.experiments import formats

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: 15 s tied at 1.0 m/s, a 10 s ramp, 8 s split 1.4/0.7: 33 s, shorter than its 40 strides.
MPS = """
name = "mps"
strides = 40
speeds_in = "m/s"
ramp_s = 10
[[phase]]
seconds = 15
v1 = 1.0
label = "tied"
[[phase]]
seconds = 8
v1 = 1.4
v2 = 0.7
label = "split"
"""


@pytest.fixture(scope="module")
def mps(tmp_path_factory):
    p = tmp_path_factory.mktemp("exp") / "mps.toml"
    p.write_text(MPS)
    return p


@pytest.fixture(scope="module")
def mps_run(mps, tmp_path_factory):
    """``(out folder, printed summary)`` of the m/s protocol, 2 participants."""
    out = tmp_path_factory.mktemp("run") / "mps"
    import contextlib
    import io

    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert cli.main(["run", str(mps), "--participants", "2", "--out", str(out),
                         "--quiet"]) == 0
    return out, text.getvalue()


def _write(tmp_path, text, name="exp.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# --- 1: protocols in treadmill units ---------------------------------------------

def test_mps_speeds_are_positive_treadmill_speeds(mps, mps_run):
    k = ex.load_toml(mps).protocol.knots()
    # m/s to model units and back: two roundings (~2 eps); 1e-12 is loose.
    np.testing.assert_allclose(k[-1, 1:] * C.speed_unit(), [-1.4, -0.7], rtol=1e-12)
    out, text = mps_run
    rec = json.loads((out / "run.json").read_text())
    assert rec["falls"] == 0, text   # positive speeds walked, not belts running forward
    df = pd.read_parquet(out / "strides.parquet")
    assert set(df.phase) >= {"tied", "split"}
    assert (out / "mps.png").exists()


@pytest.mark.parametrize("v1, needles", [
    (0, ["phase 2 v1 = 0", "0.1 to 3 m/s", "allow_any_speed"]),
    (-1.4, ["phase 2 v1 = -1.4", "positive", "write v1 = 1.4"]),
    (-10, ["phase 2 v1 = -10", "0.1 to 3 m/s"]),
    (10, ["phase 2 v1 = 10"]),
])
def test_implausible_speeds_are_rejected_naming_phase_and_field(v1, needles, tmp_path, capsys,
                                                                no_simulation):
    p = _write(tmp_path, MPS.replace("v1 = 1.4", f"v1 = {v1}"))
    assert cli.main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, str(p), *needles)
    assert not (tmp_path / "o").exists()


def test_nondim_speeds_are_checked_in_mps_too(tmp_path):
    p = _write(tmp_path, MPS.replace('speeds_in = "m/s"', 'speeds_in = "nondim"'))
    with pytest.raises(ValueError, match="non-dimensional, 0.0328 to 0.983"):
        ex.load_toml(p)   # 1.0 and 1.4 non-dimensional are 3.05 and 4.27 m/s


def test_allow_any_speed_is_the_explicit_override(tmp_path):
    p = _write(tmp_path, "allow_any_speed = true\n" + MPS.replace("v1 = 1.4", "v1 = 0"))
    assert ex.load_toml(p).protocol.knots()[-1, 1] == 0.0


@pytest.mark.parametrize("edit, needles", [
    (("seconds = 8\nv1 = 1.4", "seconds = 0\nramp_s = 0\nv1 = 1.4"),
     ["phase 2", "seconds = 0 with no ramp"]),
    (("seconds = 15\nv1 = 1.0", "seconds = 0\nv1 = 1.0"), ["phase 1", "the first phase"]),
])
def test_zero_length_phases_are_rejected(edit, needles, tmp_path, capsys, no_simulation):
    p = _write(tmp_path, MPS.replace(*edit))
    assert cli.main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, str(p), *needles)


def test_a_run_past_the_protocols_end_says_so(mps_run):
    out, text = mps_run
    rec = json.loads((out / "run.json").read_text())
    assert len(rec["warnings"]) == 1 and "the protocol ends at 33.0 s" in rec["warnings"][0]
    assert "warning: the protocol ends at 33.0 s; strides" in text


# --- 2: falls need a reason ----------------------------------------------------------

def test_falls_name_phase_time_belts_and_cause(tmp_path, capsys):
    """A 3:1 split whose fast belt outruns the walker on the ramp: every participant
    falls, and the summary and run.json say where, at what speeds and why."""
    p = _write(tmp_path, MPS.replace("v1 = 1.4\nv2 = 0.7", "v1 = 3.0\nv2 = 1.0"))
    out = tmp_path / "o"
    assert cli.main(["run", str(p), "--participants", "2", "--out", str(out), "--quiet"]) == 3
    cap = capsys.readouterr()
    assert "every participant fell (exit 3)" in cap.err
    rec = json.loads((out / "run.json").read_text())
    assert rec["falls"] == 2 and (out / "mps.png").exists()
    d = rec["fall_details"][0]
    assert d["phase"] in ("ramp into 'split'", "split") and "stalled" in d["cause"]
    # The ramp and the split span 15-33 s; belt 2 stays at 1.0 m/s (default rel 1e-6: a unit
    # round trip, ~eps) and belt 1 lies between the ramp's ends.
    assert 15.0 <= d["time_s"] <= 33.0 and d["belt_speeds_mps"][1] == pytest.approx(1.0)
    assert 1.0 < d["belt_speeds_mps"][0] <= 3.0
    assert f"fall: participant 0 at stride {d['stride']} (t = {d['time_s']:.1f} s" in cap.out
    assert "every participant fell" in " ".join(rec["warnings"])


def test_a_figure_even_when_everyone_fell_at_stride_0(mps, mps_run, tmp_path):
    df = pd.read_parquet(mps_run[0] / "strides.parquet")
    keep = ["participant", "stride", "fallen", "phase"]
    df = df.assign(**{c: np.nan for c in df.columns if c not in keep},
                   fallen=True, phase="fallen")
    path = plots.save_panels(df, ex.load_toml(mps), str(tmp_path / "f.png"))
    assert os.path.getsize(path) > 1000


# --- 3: size and memory guards ---------------------------------------------------

def test_runs_too_big_for_memory_are_refused_with_the_estimate(capsys, tmp_path, no_simulation):
    assert cli.main(["run", "classic-split-belt", "--participants", "1000000000",
                     "--strides", "20", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "--participants 1000000000 x --strides 20", "needs about",
                    "available memory", "--max-memory")
    assert cli.main(["run", "classic-split-belt", "--participants", "8", "--max-memory", "1MB",
                     "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "more than 0.000977 GB (--max-memory)")
    assert cli.main(["run", "classic-split-belt", "--max-memory", "8",
                     "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "--max-memory '8'", "with a unit")


def test_memory_estimate_bounds_the_measured_peak():
    # Measured (docs/PERFORMANCE.md): 1.12 GB peak for 256 x 1000, 0.58 GB for 16 x 1000.
    assert runner.estimate_bytes(256, 1000) >= 1.12 * 2**30
    assert runner.estimate_bytes(16, 1000) >= 0.58 * 2**30
    assert runner.estimate_bytes(256, 1000) < 3 * 1.12 * 2**30   # not absurdly cautious


def test_observed_strides_beyond_the_experiment_name_the_row(tmp_path, capsys):
    rows = [(0, s, 0.0) for s in range(12)] + [(0, 999999, 0.1)]
    df = pd.DataFrame(rows, columns=["participant", "stride", "step_length_asymmetry"])
    with pytest.raises(ValueError, match="observed row 13: stride 999999 is beyond "
                                         "experiment 'classic-split-belt'"):
        fitting.fit(df, "classic-split-belt")


# --- 4: --from checks the file ------------------------------------------------------

@pytest.mark.parametrize("edit, needles", [
    (lambda r: r.update(participants="abc"), ["participants = 'abc' is not an integer"]),
    (lambda r: r.update(seed=1.5), ["seed = 1.5 is not an integer"]),
    (lambda r: r.update(strides=0), ["strides = 0 must be >= 1"]),
    (lambda r: r.update(colour="red"), ["unknown field 'colour'", "reruns from"]),
    (lambda r: r["settings"].update(learning_rate=[1.0, 1.0]),
     ["settings learning_rate differs", "reruns from those fields only"]),
    (lambda r: r["experiment_spec"]["settings"].update(learning_rate="fast"),
     ["experiment_spec", "settings learning_rate = 'fast' is not a number"]),
    (lambda r: r["experiment_spec"]["protocol"]["phases"][0].update(seconds=-5),
     ["experiment_spec", "protocol phase 1 seconds = -5 must be >= 0"]),
])
def test_from_checks_run_json_strictly(edit, needles, mps_run, tmp_path, capsys,
                                       no_simulation):
    rec = json.loads((mps_run[0] / "run.json").read_text())
    edit(rec)
    f = tmp_path / "run.json"
    f.write_text(json.dumps(rec))
    assert cli.main(["run", "--from", str(f), "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, f"--from {f}", *needles)


def test_from_an_unedited_run_json_passes_the_checks(mps_run):
    from locad_jax.cli.arguments import read_run

    exp, overrides, participants, seed, strides = read_run(mps_run[0] / "run.json")
    assert (exp.name, participants, seed, strides) == ("mps", 2, 0, 40)


# --- 5: phases by belt speed, labels only name them --------------------------------

def test_sweep_measures_find_the_stretches_by_belt_speed(mps):
    from locad_jax.analysis import sensitivity

    exp = ex.load_toml(mps)
    t = np.arange(0, 40.0, 0.5)
    df = pd.DataFrame({"point": 0, "learning_rate": 1e-4, "participant": 0,
                       "stride": np.arange(len(t)), "time_s": t, "phase": "whatever",
                       "step_length_asymmetry": np.where(t > 20, 0.1, 0.0),
                       "energy_rate": np.where(t > 20, 1.0, 2.0), "fallen": False})
    by_label = sensitivity.point_measures(df)
    assert np.isnan(by_label.final_asymmetry.iloc[0])   # no phase labelled "adaptation"
    m = sensitivity.point_measures(df, exp.protocol)
    # Default rel 1e-6: a mean of equal values (n eps).
    assert m.final_asymmetry.iloc[0] == pytest.approx(0.1)
    roles, names = sensitivity.stretch_roles(df, exp.protocol)
    assert names == {"baseline": "tied", "perturbation": "split"}
    assert set(roles) == {"baseline", "perturbation", ""}


# --- 6: sweeps from the command line --------------------------------------------------

def test_sweep_takes_participants_strides_and_seed(tmp_path, capsys):
    out = tmp_path / "sw"
    assert cli.main(["sweep", "learning-rate", "--participants", "1", "--strides", "4",
                     "--seed", "3", "--chunk-rows", "8", "--out", str(out)]) == 0
    man = json.loads((out / "manifest.json").read_text())
    assert (man["participants"], man["strides"], man["spec"]["seed"]) == (1, 4, 3)
    cap = capsys.readouterr()
    last = cap.out.strip().splitlines()[-1]
    assert last.startswith(f"wrote {out}/strides/") and not last.endswith(",")
    assert "participant-strides" in cap.err   # the progress within a chunk


def test_progress_clock_restarts_after_compiling():
    from tqdm import tqdm

    with tqdm(total=100, disable=False, file=open(os.devnull, "w")) as bar:
        bar.update(10)
        t0 = bar.start_t
        runner.restart_clock(bar, "simulating")
        assert bar.n == bar.initial == 10 and bar.start_t >= t0
        assert bar.format_dict["rate"] is None and bar.desc.startswith("simulating")


# --- 7: fits that mislead say so --------------------------------------------------------

def test_starts_span_the_parameters_range():
    trs = fitting.transforms(["learning_rate", "memory_rate"])
    z0 = [np.log(1e-4), 0.0]
    pts = fitting.start_points(z0, 3, trs)
    # exp(log 1e-4 +- log 10): rounding ~ eps |log x| ~ 2e-15 relative; 1e-12 is loose.
    np.testing.assert_allclose(np.exp(pts[:, 0]), [1e-4, 1e-5, 1e-3], rtol=1e-12)
    b = fitting.transforms(["learning_rate"], {"learning_rate": (1e-5, 1e-3)})[0]
    assert (b.kind, b.lo, b.hi) == ("log-logit", 1e-5, 1e-3)        # two decades: in log
    vals = [float(b.from_free(z)) for z in fitting.start_points([0.0], 5, [b])[1:, 0]]
    # Default rtol 1e-7: a logistic transform and its inverse (a few eps).
    np.testing.assert_allclose(vals, 1e-5 * 100.0 ** (np.array([1, 3, 5, 7]) / 8))
    m = fitting.transforms(["memory_rate"], {"memory_rate": (0.2, 0.6)})[0]
    assert m.kind == "logit"                                           # less than a decade
    vals = [float(m.from_free(z)) for z in fitting.start_points([0.0], 5, [m])[1:, 0]]
    np.testing.assert_allclose(vals, 0.2 + 0.4 * np.array([1, 3, 5, 7]) / 8)
    with pytest.raises(ValueError, match="bounds learning_rate=-1:1"):
        fitting.transforms(["learning_rate"], {"learning_rate": (-1, 1)})


@pytest.mark.parametrize("argv, needles", [
    (["--start", "learning_rate=abc"], ["--start learning_rate: value 'abc'"]),
    (["--start", "memory_rate=0.1"], ["--start memory_rate: not a fitted parameter"]),
    (["--bounds", "learning_rate=1e-3"], ["--bounds", "NAME=LO:HI"]),
    (["--bounds", "learning_rate=1e-3:1e-5"], ["need LO < HI"]),
])
def test_fit_start_and_bounds_options_are_checked(argv, needles, tmp_path, capsys,
                                                  no_simulation):
    csv = tmp_path / "obs.csv"
    pd.DataFrame({"participant": 0, "stride": range(12),
                  "step_length_asymmetry": 0.0}).to_csv(csv, index=False)
    assert cli.main(["fit", str(csv), "--experiment", "classic-split-belt",
                     "--out", str(tmp_path / "o"), *argv]) == 2
    one_line_error(capsys, *needles)


def test_a_fit_that_did_not_converge_is_flagged_and_its_interval_unreliable(tmp_path):
    rng = np.random.default_rng(0)
    df = pd.DataFrame([(p, s, 0.01 * rng.standard_normal()) for p in (0, 1)
                       for s in range(12)],
                      columns=["participant", "stride", "step_length_asymmetry"])
    res = fitting.fit(df, "classic-split-belt", participants_model=1, iterations=2,
                      starts=1, bootstrap=10, start_values={"learning_rate": 3e-4})
    assert not res.converged
    # Default rel 1e-6: a log transform and back (~eps |log x|).
    assert res.info["start_values"]["learning_rate"] == pytest.approx(3e-4)
    rec = fitting.record(res)
    assert rec["ci_reliable"] is False and "did not converge" in rec["warnings"][0]


# --- 8: smaller edges ---------------------------------------------------------------

@pytest.mark.parametrize("argv, needles", [
    (["run", "classic-split-belt", "--seed", "99999999999999999999"], ["--seed=", "2^63 - 1"]),
    (["run", "classic-split-belt", "--seed", "-1"], ["--seed=-1"]),
    (["run", "classic-split-belt", "--out", "/proc/x"], ["--out /proc/x", "cannot write"]),
    (["run", "classic-split-belt", "--out", ""], ["--out ''"]),
    (["run", "classic-split-belt", "--set", "learning_rate=1e-4", "--set",
      "learning_rate=2e-4"], ["--set learning_rate: given twice"]),
    (["sweep", "learning-rate", "--seed", "99999999999999999999"], ["--seed="]),
])
def test_edges_are_one_line_before_anything_runs(argv, needles, capsys, no_simulation):
    assert cli.main(argv) == 2
    one_line_error(capsys, *needles)


def test_ctrl_c_while_writing_finishes_the_files(mps, tmp_path, capsys, monkeypatch):
    real = plots.save_panels

    def interrupted(*a, **k):
        os.kill(os.getpid(), signal.SIGINT)
        return real(*a, **k)

    monkeypatch.setattr(plots, "save_panels", interrupted)
    out = tmp_path / "o"
    assert cli.main(["run", str(mps), "--participants", "2", "--out", str(out),
                     "--quiet"]) == 130
    err = capsys.readouterr().err
    assert "writing the results first" in err
    assert "interrupted: after the simulation; every file was written" in err
    assert {"run.json", "strides.parquet", "mps.png"} <= set(os.listdir(out))


def test_fit_messages_show_plain_values(tmp_path):
    df = pd.DataFrame({"participant": [0.0] * 3, "stride": [0, 1, 2],
                       "step_length_asymmetry": 0.0})
    with pytest.raises(ValueError, match=r"participant 0 has 3 valid strides"):
        fitting.check_observed(df)
    df = pd.DataFrame({"participant": 0, "stride": [0, -5], "step_length_asymmetry": 0.0})
    with pytest.raises(ValueError, match=r"got -5.0 in row 2"):
        fitting.check_observed(df)


# --- 9: formats a researcher can find ------------------------------------------------

def test_help_points_to_installed_pages(capsys):
    for cmd in (["run", "--help"], ["sweep", "--help"], ["compare", "--help"]):
        with pytest.raises(SystemExit):
            cli.main(cmd)
        text = capsys.readouterr().out
        assert "locad docs" in text and "docs/" not in text, cmd
    assert cli.main(["docs", "experiments"]) == 0
    assert capsys.readouterr().out == formats.EXPERIMENT_FORMAT
    assert cli.main(["docs", "theories"]) == 0
    assert "## Theories" in capsys.readouterr().out


def test_the_format_examples_load_and_run(tmp_path, capsys):
    from locad_jax.workflows import sweep

    toml = formats.EXPERIMENT_FORMAT.split("```toml\n")[1].split("```")[0]
    p = _write(tmp_path, toml, "my.toml")
    exp = ex.load_toml(p)
    # Default rel 1e-6: m/s to model units and back (two roundings).
    assert exp.protocol.knots()[-1, 1] * C.speed_unit() == pytest.approx(-1.5)
    out = tmp_path / "o"
    assert cli.main(["run", str(p), "--participants", "2", "--strides", "3", "--out", str(out),
                     "--quiet"]) == 0
    assert (out / "run.json").exists()
    spec = formats.SWEEP_FORMAT.split("```toml\n")[1].split("```")[0]
    s = sweep.load_spec(_write(tmp_path, spec, "sweep.toml"))
    assert len(s["points"]) == 6 and s["record_every"] == 5


def test_experiments_list_release_and_beyond_with_the_papers_figures(capsys):
    assert cli.main(["experiments"]) == 0
    text = capsys.readouterr().out
    head, beyond = text.split("Beyond the release")
    assert head.startswith("The release's 45 run types")
    assert "figure2aRegularSplitBelt" in head and "periodic-exo-faster" in beyond
    assert "(paper 4" not in text and "Fig. 4a" in head   # the release's figure3a
    assert ex.paper_figure("Fig. 3b (paper 4b)") == "Fig. 4b"


# --- 10: tests without the golden data ------------------------------------------------

def test_golden_tests_without_the_data_fail_with_one_line(tmp_path):
    env = {**os.environ, "LOCAD_REFERENCE_DIR": str(tmp_path / "nowhere")}
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        os.path.join(ROOT, "tests", "test_golden_onestep.py")],
                       capture_output=True, text=True, env=env, cwd=ROOT, timeout=600)
    assert r.returncode == 1, r.stdout[-2000:]
    assert "set LOCAD_REFERENCE_DIR" in r.stdout and "Traceback" not in r.stdout
    assert "FileNotFoundError" not in r.stdout
