"""Per-participant parameter distributions (issue 13): parsing, range validation,
draws from the participant's own key (size and chunk invariance), their statistics,
the recorded columns, and the TOML / sweep / command interfaces."""

import json
import math

import jax
import numpy as np
import pandas as pd
import pytest

from locad_jax import cli
from locad_jax.workflows import experiments as ex
from locad_jax.workflows import runner
from locad_jax.workflows import sweep
from locad_jax.workflows import variability as va
from locad_jax.model.params import flat_params
from locad_jax import participant_keys
from locad_jax.numerics import portable


def _draws(exp, n, first=0, seed=0, **overrides):
    p, _ = exp.population(participant_keys(seed, n, start=first), **overrides)
    return {k: np.asarray(v) for k, v in flat_params(p).items()}


# --- parsing -----------------------------------------------------------------------

def test_parse_forms():
    d = va.parse("learning_rate", "lognormal:0.25")
    assert (d.kind, d.scale, d.text) == ("lognormal", 0.25, "lognormal:0.25")
    assert va.parse("learning_rate", 0.25) == d._replace(text="lognormal:0.25")
    n = va.parse("nominal_energy", "normal:10%")
    # Default rel 1e-6: "10%" parsed as 10 / 100 (one rounding).
    assert n.kind == "normal" and n.relative and n.scale == pytest.approx(0.1)
    t = va.parse("memory_rate", "truncnormal:0.005:0:0.05")
    assert (t.scale, t.lo, t.hi, t.relative) == (0.005, 0.0, 0.05, False)
    u = va.parse("memory_rate", "uniform:0.005:0.02")
    assert (u.lo, u.hi) == (0.005, 0.02)
    assert va.parse("learning_rate", "none").none and va.parse("learning_rate", 0).none


@pytest.mark.parametrize("text, match", [
    ("gamma:0.2", "unknown distribution 'gamma'"),
    ("lognormal:x", "the CV 'x' is not a number"),
    ("lognormal:-0.1", "CV must be >= 0"),
    ("lognormal:25%", "expected lognormal:CV"),
    ("normal:1:2", "expected normal:SD"),
    ("truncnormal:0.1:0.2", "expected truncnormal:SD or"),
    ("truncnormal:0.1:0.3:0.2", "needs LO < HI"),
    ("uniform:1", "expected uniform:LO:HI"),
    ("uniform:2:1", "needs LO < HI"),
    ("uniform:0:inf", "must be finite"),
])
def test_parse_errors_name_the_parameter(text, match):
    with pytest.raises(ValueError, match=match) as err:
        va.parse("learning_rate", text)
    assert "vary learning_rate" in str(err.value)


def test_parse_items_and_names():
    got = va.parse_items(["learning_rate=lognormal:0.3", "exo.magnitude = uniform:0:0.1"])
    assert got["learning_rate"].scale == 0.3 and got["exo.magnitude"].hi == 0.1
    with pytest.raises(ValueError, match="expected NAME=DIST"):
        va.parse_items(["learning_rate"])
    with pytest.raises(ValueError, match="unknown parameter"):
        va.parse_items(["no_such=lognormal:0.2"])
    with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
        va.parse_items(["gains=lognormal:0.2"])


# --- range validation: rejected or truncated -----------------------------------------

@pytest.mark.parametrize("name, text, match", [
    ("learning_rate", "normal:1e-5", r"normal can cross.*learning_rate's allowed range \[0.0, inf\]"),
    ("memory_rate", "lognormal:0.2", r"log-normal.*memory_rate's allowed range \[0.0, 1.0\]"),
    ("energy_noise_add", "lognormal:0.2", "positive nominal value"),
    ("memory_rate", "uniform:-0.1:0.5", r"lower bound -0.1 is outside memory_rate's allowed range"),
    ("memory_rate", "truncnormal:0.01:0:2", r"upper bound 2.0 is outside memory_rate's"),
    ("memory_rate", "truncnormal:0.01:0.5:0.9", "nominal value 0.01 of memory_rate is outside"),
])
def test_out_of_range_distributions_are_rejected(name, text, match):
    exp = ex.get("classic-split-belt").with_vary({name: text})
    with pytest.raises(ValueError, match=match):
        exp.population(participant_keys(0, 2))


def test_truncnormal_truncates_to_the_range_and_normal_is_fine_unbounded():
    exp = ex.get("classic-split-belt").with_vary({"memory_rate": "truncnormal:200%",
                                                 "nominal_energy": "normal:0.01"})
    d = _draws(exp, 2000)
    m = d["memory_rate"]
    assert m.min() >= 0.0 and m.max() <= 1.0 and (m < 0.005).mean() > 0.1   # truncated at 0
    e = d["nominal_energy"]
    nominal = float(flat_params(ex.get("classic-split-belt").params())["nominal_energy"])
    assert abs(e.mean() - nominal) < 4 * 0.01 / math.sqrt(2000)
    # 2000 draws: the SD's relative standard error is 1/sqrt(2 N) = 0.016; 0.08 is 5 SE.
    assert e.std(ddof=1) == pytest.approx(0.01, rel=0.08)


# --- draws: statistics, size invariance, legacy numbers ---------------------------------

def test_draw_statistics_match_the_distributions():
    exp = ex.get("classic-split-belt").with_vary({
        "learning_rate": "lognormal:0.25", "exploration": "truncnormal:30%:1e-4:3e-4",
        "memory_rate": "uniform:0.005:0.02"})
    d = _draws(exp, 4000)
    lr = d["learning_rate"]
    # Monte-Carlo bounds, N = 4000, in standard errors: lognormal mean (SE 0.25/sqrt(N) =
    # 0.004) 6 SE; CV (SE ~0.014, kurtosis 4.1) 4 SE; median (SE 1.25 s/sqrt(N) = 0.005) 6 SE;
    # log SD (SE 0.011) 4.5 SE; truncated-normal mean (SE 0.0035) 5.7 SE; uniform mean (SE
    # 0.0055) 3.7 SE and SD (SE 0.007) 7 SE; correlations (SE 1/sqrt(N) = 0.016) 3.8 SE.
    assert lr.mean() == pytest.approx(1.2e-4, rel=0.025)            # mean at the nominal
    assert lr.std(ddof=1) / lr.mean() == pytest.approx(0.25, rel=0.06)
    assert np.median(lr) == pytest.approx(1.2e-4 / math.sqrt(1 + 0.25 ** 2), rel=0.03)
    s = math.sqrt(math.log1p(0.0625))
    assert np.log(lr).std(ddof=1) == pytest.approx(s, rel=0.05)
    x = d["exploration"]
    assert x.min() >= 1e-4 and x.max() <= 3e-4 and x.mean() == pytest.approx(2e-4, rel=0.02)
    m = d["memory_rate"]
    assert m.min() >= 0.005 and m.max() < 0.02
    assert m.mean() == pytest.approx(0.0125, rel=0.02)
    assert m.std(ddof=1) == pytest.approx(0.015 / math.sqrt(12), rel=0.05)
    assert np.abs(np.corrcoef([lr, x, m])[np.triu_indices(3, 1)]).max() < 0.06   # independent


def test_draws_do_not_depend_on_population_size_or_position():
    dists = {"learning_rate": va.parse("learning_rate", "lognormal:0.4"),
             "memory_rate": va.parse("memory_rate", "truncnormal:50%")}
    nominal = {"learning_rate": 1.2e-4, "memory_rate": 0.01}
    exp = ex.get("classic-split-belt").with_vary(dists)
    big = _draws(exp, 17)
    for n in (1, 3, 17):
        keys = participant_keys(0, n)
        for k, d in dists.items():
            np.testing.assert_array_equal(np.asarray(va.draw(keys, k, d, nominal[k])),
                                          big[k][:n])
    tail = va.draw(participant_keys(0, 5, start=12), "learning_rate", dists["learning_rate"],
                   1.2e-4)
    np.testing.assert_array_equal(np.asarray(tail), big["learning_rate"][12:17])
    # A parameter's draw does not depend on which other parameters vary.
    alone = _draws(ex.get("classic-split-belt").with_vary({"learning_rate": "lognormal:0.4"}), 17)
    np.testing.assert_array_equal(alone["learning_rate"], big["learning_rate"])


def test_legacy_uniform_varied_and_learning_rate_spread_keep_their_numbers():
    keys = participant_keys(0, 5)
    e = ex.get("periodic-exo-phase") if "periodic-exo-phase" in ex.REGISTRY else next(
        x for x in ex.REGISTRY.values() if x.varied)
    (name, (lo, hi)), = e.varied.items()
    u = jax.vmap(lambda k: jax.random.uniform(jax.random.fold_in(k, 1_000_003)))(keys)
    np.testing.assert_array_equal(_draws(e, 5)[name], np.asarray(lo + (hi - lo) * u))
    i = ex.get("interference-tatbta")
    z = jax.vmap(lambda k: portable.normal(jax.random.fold_in(k, 1_000_001)))(keys)
    np.testing.assert_array_equal(_draws(i, 5)["learning_rate"],
                                  np.asarray(1.2e-4 * (1.0 + 0.25 * z)))
    assert i.varied_names == ("learning_rate",)
    # A distribution of the learning rate replaces the spread.
    v = i.with_vary({"learning_rate": "lognormal:0.25"})
    assert v.learning_rate_spread == 0.0
    np.testing.assert_array_equal(
        _draws(v, 5)["learning_rate"],
        np.asarray(va.draw(keys, "learning_rate", va.parse("learning_rate", "lognormal:0.25"),
                           1.2e-4)))
    assert i.with_vary({"learning_rate": "none"}).learning_rate_spread == 0.0
    assert ex.Experiment.from_dict(v.to_dict()) == v


def test_distribution_is_centred_on_the_overridden_value():
    exp = ex.get("classic-split-belt").with_vary({"learning_rate": "lognormal:0.25"})
    a = _draws(exp, 6)["learning_rate"]
    b = _draws(exp, 6, learning_rate=2.4e-4)["learning_rate"]
    # 2.4e-4 is 2 x 1.2e-4 to the bit (doubling is exact): one rounding apart at most.
    np.testing.assert_allclose(b, 2 * a, rtol=1e-15)


# --- interfaces ------------------------------------------------------------------------

TOML = """
name = "vary-test"
strides = 5
[vary]
learning_rate = "lognormal:0.25"
[[phase]]
seconds = 60
v1 = 0.35
"""


def test_toml_experiment_vary(tmp_path):
    p = tmp_path / "e.toml"
    p.write_text(TOML)
    e = ex.load_toml(p)
    assert e.varied["learning_rate"].text == "lognormal:0.25" and e.varied_names == ("learning_rate",)
    p.write_text(TOML.replace("lognormal:0.25", "normal:1e-5"))
    with pytest.raises(ValueError, match=r"e.toml: \[vary\] .*learning_rate.*allowed range"):
        ex.load_toml(p)
    p.write_text(TOML.replace('learning_rate = "lognormal:0.25"', 'bogus = "lognormal:0.2"'))
    with pytest.raises(ValueError, match=r"\[vary\] vary bogus: unknown parameter"):
        ex.load_toml(p)


SWEEP = """
experiment = "tied-speed-changes"
participants = 3
seed = 1
strides = 4
[grid]
learning_rate = [1.2e-4, 2.4e-4]
"vary.learning_rate" = [0, 0.5]
[vary]
memory_formation_rate = "truncnormal:20%"
"""


def test_sweep_spec_vary_validation(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SWEEP)
    spec = sweep.load_spec(p)
    assert len(spec["points"]) == 4
    p.write_text(SWEEP.replace("truncnormal:20%", "normal:0.01"))
    with pytest.raises(ValueError, match=r"s.toml: \[vary\]|s.toml: sweep point"):
        sweep.load_spec(p)
    p.write_text(SWEEP.replace('"vary.learning_rate" = [0, 0.5]', '"vary.memory_rate" = [0.2]'))
    with pytest.raises(ValueError, match=r"sweep point .*memory_rate's allowed range"):
        sweep.load_spec(p)
    p.write_text(SWEEP.replace('"vary.learning_rate"', '"vary.nope"'))
    with pytest.raises(ValueError, match="sweep parameter nope: unknown parameter"):
        sweep.load_spec(p)


def test_sweep_command_vary_joins_the_spec(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(SWEEP)
    spec = sweep.load_spec(p, {"exploration": "lognormal:0.1"})
    assert spec["vary"] == {"memory_formation_rate": "truncnormal:20%",
                            "exploration": "lognormal:0.1"}
    assert sweep._fingerprint(spec) != sweep._fingerprint(sweep.load_spec(p))
    over = sweep.load_spec(p, {"memory_formation_rate": "none"})
    assert over["vary"] == {"memory_formation_rate": "none"}
    out = tmp_path / "o"
    assert cli.main(["sweep", str(p), "--vary", "exploration=normal:1e-5", "--out",
                     str(out)]) == 2
    assert "exploration" in capsys.readouterr().err and not out.exists()


def test_command_rejects_bad_vary_before_running(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(["run", "classic-split-belt", "--vary", "learning_rate=normal:1e-5",
                     "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "learning_rate" in err and "[0.0, inf]" in err and not out.exists()
    assert cli.main(["run", "classic-split-belt", "--vary", "learning_rate", "--out",
                     str(out)]) == 2
    assert "expected NAME=DIST" in capsys.readouterr().err
    assert cli.main(["report", "--vary", "memory_rate=lognormal:0.2", "--participants", "3",
                     "--out", str(out)]) == 2
    assert "memory_rate" in capsys.readouterr().err and not (out / "table_s1.csv").exists()


# --- simulations (slow): recorded columns, chunk invariance, run.json, report --------------

@pytest.mark.slow
def test_sweep_records_draws_and_chunking_is_bitwise(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SWEEP)
    srt = ["point", "participant", "stride"]
    a = sweep.load(sweep.run_sweep(p, tmp_path / "a", False, chunk_rows=1) and tmp_path / "a")
    b = sweep.load(sweep.run_sweep(p, tmp_path / "b", False, chunk_rows=2) and tmp_path / "b")
    a, b = (x.sort_values(srt).reset_index(drop=True) for x in (a, b))
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert {"learning_rate_nominal", "vary.learning_rate", "learning_rate",
            "memory_formation_rate"} <= set(a.columns)
    first = a.groupby(["point", "participant"]).first().reset_index()
    exp = ex.get("tied-speed-changes").with_vary({"memory_formation_rate": "truncnormal:20%"})
    for g, point in enumerate(sweep.load_spec(p)["points"]):
        rows = first[first.point == g]
        e = exp.with_vary({"learning_rate": point["vary.learning_rate"]})
        d = _draws(e, 3, seed=1, learning_rate=point["learning_rate"])
        np.testing.assert_array_equal(rows.learning_rate.to_numpy(), d["learning_rate"])
        np.testing.assert_array_equal(rows.memory_formation_rate.to_numpy(),
                                      d["memory_formation_rate"])
        assert (rows.learning_rate_nominal == point["learning_rate"]).all()
    # At CV 0 the learning rate is the nominal one; the same participant's
    # memory-formation rate is the same at every point (common random numbers).
    assert (first[first["vary.learning_rate"] == 0].learning_rate
            == first[first["vary.learning_rate"] == 0].learning_rate_nominal).all()
    assert first.groupby("participant").memory_formation_rate.nunique().eq(1).all()


@pytest.mark.slow
def test_run_command_records_vary_and_reruns_from_run_json(tmp_path):
    out, again = tmp_path / "r", tmp_path / "r2"
    assert cli.main(["run", "tied-speed-changes", "--participants", "3", "--strides", "4",
                     "--vary", "learning_rate=lognormal:0.3", "--vary",
                     "exploration=truncnormal:10%", "--quiet", "--out", str(out)]) == 0
    df = pd.read_parquet(out / "strides.parquet")
    rec = json.loads((out / "run.json").read_text())
    assert rec["vary"] == {"exploration": "truncnormal:10%", "learning_rate": "lognormal:0.3"}
    d = _draws(ex.get("tied-speed-changes").with_vary(rec["vary"]), 3)
    per = df.groupby("participant")[["learning_rate", "exploration"]]
    assert (per.nunique() == 1).all().all()
    np.testing.assert_array_equal(per.first().learning_rate.to_numpy(), d["learning_rate"])
    np.testing.assert_array_equal(per.first().exploration.to_numpy(), d["exploration"])
    import pyarrow.parquet as pq

    meta = json.loads(pq.read_schema(out / "strides.parquet").metadata[b"locad.columns"])
    assert "drawn per participant" in meta["learning_rate"]["description"]
    assert cli.main(["run", "--from", str(out / "run.json"), "--quiet", "--out", str(again)]) == 0
    pd.testing.assert_frame_equal(df, pd.read_parquet(again / "strides.parquet"),
                                  check_exact=True)


@pytest.mark.slow
def test_report_with_vary_states_it(tmp_path):
    from locad_jax.analysis import report

    rows = [r for r in report.ROWS if r.comparison.startswith("perturbation size")]
    vary = va.parse_items(["learning_rate=lognormal:0.5"])
    table = report.run_report(str(tmp_path), participants=3, rows=rows, n_strides=400, vary=vary)
    assert len(table) == 2
    md = (tmp_path / "report.md").read_text()
    assert "learning_rate ~ lognormal:0.5" in md
    groups = list((tmp_path / "groups").glob("*.parquet"))
    assert len(groups) == 2 and all("-v" in g.name for g in groups)
    df = pd.read_parquet(groups[0])
    lr = df.groupby("participant").learning_rate.first().to_numpy()
    assert lr.std() > 0 and np.all(lr > 0)
