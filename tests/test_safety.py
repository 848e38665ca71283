"""The follow-up model's fall-risk objective, fall detection by centre-of-mass height and
the safety-split experiments (issue 24; docs/beyond/safety.md)."""

import os

import jax.numpy as jnp
import numpy as np
import pytest

from locad_jax.model.components import fall_risk as fr
from locad_jax.model.config import Config
from locad_jax.workflows import experiments, runner
from locad_jax.workflows.experiments import catalogue

N = 40   # strides of the quick runs


def _run(name="classic-split-belt", n=N, config=None, **settings):
    e = experiments.get(name)
    e = e._replace(settings={**e.settings, **settings}, config={**e.config, **(config or {})},
                   records=tuple(dict.fromkeys(e.records + ("com_height_min",
                                                            "fall_risk_penalty", "J"))))
    return runner.run(e, 2, 0, n)


def test_segment_heights_are_the_cosines_of_the_extreme_angles():
    """The stride's three stance segments (mid-stance -> end of leg 1, the whole stance of
    leg 2 from -theta_e1 to theta_e2, leg 1 from -theta_e2 to mid-stance): within a half
    step theta is monotonic, so each segment's lowest height is at its extreme angle."""
    th = jnp.array([[0.3, 0.32], [0.35, 0.2]])
    h = np.asarray(fr.segment_heights(th))
    np.testing.assert_array_equal(h, np.cos([[0.3, 0.32, 0.32], [0.35, 0.35, 0.2]]))


def test_penalty_is_the_clipped_power_of_the_height_margin():
    p = fr.FallRiskParams()
    th = jnp.array([np.arccos(0.96), np.arccos(0.93)])        # above h_safe, between
    want = np.mean([0.0, ((0.95 - 0.93) / 0.05) ** 2, ((0.95 - 0.93) / 0.05) ** 2])
    # cos(arccos h) then 0.95 - h cancels ~50-fold and is squared: ~100 eps; 1e-12 is loose.
    np.testing.assert_allclose(float(fr.margin_penalty(th, p)), want, rtol=1e-12)
    low = jnp.array([np.arccos(0.85), np.arccos(0.85)])       # below h_ground: clipped at 1
    assert float(fr.margin_penalty(low, p)) == 1.0
    flat = p._replace(h_ground=0.95)                           # zero width: eps keeps it finite
    # Default rel 1e-6: the mean of 0, 1, 1 (the clipped margins), exact up to one rounding.
    assert float(fr.margin_penalty(th, flat)) == pytest.approx(2 / 3)


def test_capture_points_take_each_segment_at_its_half_steps_ends():
    th, end, mid = jnp.array([0.3, 0.32]), jnp.array([0.5, 0.55]), jnp.array([0.36, 0.34])
    x = np.asarray(fr.capture_points(th, end, mid))
    e = np.sin([0.3, 0.32]) + np.array([0.5, 0.55]) * np.cos([0.3, 0.32])
    # numpy's and XLA's sin/cos may each differ by a few ulp (numpy has its own vectorised
    # float64 sin/cos on some CPUs): a few eps on each of two terms; 1e-14 is ~45 eps.
    np.testing.assert_allclose(x, [e[0], max(0.36, e[1]), 0.34], rtol=1e-14)


def test_zero_weight_leaves_every_record_of_the_release_bitwise():
    base = _run()
    off = _run(config={"objective": "fall_risk"})
    for k, v in base.records.items():
        if k not in ("com_height_min", "fall_risk_penalty"):
            np.testing.assert_array_equal(np.asarray(off.records[k]), np.asarray(v), err_msg=k)
    assert np.all(np.isnan(np.asarray(base.records["com_height_min"])))   # not selected
    h = np.asarray(off.records["com_height_min"])
    assert np.all((0.9 < h) & (h < 0.96))


def test_the_cost_adds_w_times_the_penalty():
    """Stride 0 walks the same controller at any weight: the cost differs by w Phi (the
    sensed cost without noise), and by w Phi f_energy when Phi is energy-scaled."""
    quiet = dict(energy_noise_mult=0.0)
    j0 = _run(n=2, **quiet).records
    j = _run(n=2, config={"objective": "fall_risk"}, **quiet, **{"fall_risk.weight": 10.0}).records
    phi = float(np.asarray(j["fall_risk_penalty"])[0, 0])
    assert phi > 0
    # Stride 0 walks the same controller: J0 + w Phi formed once in the model (perhaps fused)
    # and once here, one or two roundings apart; 1e-13 is ~500 eps.
    np.testing.assert_allclose(float(np.asarray(j["J"])[0, 0]),
                               float(np.asarray(j0["J"])[0, 0]) + 10.0 * phi, rtol=1e-13)
    s = _run(n=2, config={"objective": "fall_risk"}, **quiet,
             **{"fall_risk.weight": 10.0, "fall_risk.energy_scaled": 1.0}).records
    f = float(np.asarray(s["f_energy"])[0, 0])
    # As above, with one more product (w Phi f): a few roundings; 1e-13 is loose.
    np.testing.assert_allclose(float(np.asarray(s["J"])[0, 0]),
                               float(np.asarray(j0["J"])[0, 0]) + 10.0 * phi * f, rtol=1e-13)


def test_the_default_gait_keeps_the_penalty_active():
    """At the default controller the lowest height is just under h_safe = 0.95 (the issue:
    about 0.947): the penalty is active in normal walking, tied or split."""
    h = np.asarray(_run(config={"objective": "fall_risk"}).records["com_height_min"])
    assert 0.940 < h.min() and h.max() < 0.95


def test_a_fall_by_centre_of_mass_height_is_reported_with_its_stride_and_cause():
    res = _run(config={"fall_com_height": 0.95})       # above the gait's lowest height
    assert list(res.fall_stride) == [0, 0] and list(res.fall_cause) == [5, 5]
    ground = _run(config={"fall_com_height": 0.0})     # the engine's ground: never here
    base = _run()
    for k, v in base.records.items():
        np.testing.assert_array_equal(np.asarray(ground.records[k]), np.asarray(v), err_msg=k)


@pytest.mark.parametrize("h", [1.0, -0.1, "0.5", True])
def test_fall_com_height_outside_its_range_is_refused(h):
    with pytest.raises(ValueError, match=r"config fall_com_height=.*: must be None \(off\) "
                                         r"or a height in \[0, 1\) leg lengths"):
        Config(fall_com_height=h)


@pytest.mark.parametrize("d", catalogue.SAFETY_SPEED_DIFFERENCES)
def test_safety_experiments_state_the_follow_ups_protocol_and_settings(d):
    e = experiments.get(f"safety-split-{d:.1f}")
    k = e.protocol.knots()                    # (t, v1, v2), non-dimensional
    T = np.sqrt(1.0 / 9.81)                   # their time unit, sqrt(1 m / g), in s
    # The knots are the stated seconds over sqrt(1 m / g): two roundings; 1e-3 is loose.
    np.testing.assert_allclose(k[:, 0] * T, [0, 60, 85, 2760], rtol=1e-3)
    np.testing.assert_allclose(k[0, 1:], [-0.5, -0.5])
    np.testing.assert_allclose(k[-1, 1:], [-0.5 * (1 + d / 2), -0.5 * (1 - d / 2)])
    assert e.protocol.leg_length == 1.0 and e.n_strides == 2161
    p = e.params()
    assert (p.learning_rate, p.exploration, p.lambda_energy, p.trust_region) == (
        0.02, 0.01, 0.5, 0.5)
    assert (p.energy_noise_mult, p.memory_rate, p.memory_formation_rate, p.vfoot_nominal) == (
        0.01, 0.0, 0.0, -0.5)
    assert e.config == {"objective": "fall_risk", "fall_com_height": 0.0}
    assert float(p.fall_risk.weight) == 0.0
    for words in ("45 min", "25 s ramp", "speed divisor 2", "leg length 1 m", "memory off"):
        assert words in e.description


# --- the follow-up's claims (issue 24, item 5), small populations --------------------------

#: Learning rates at the two ends of the follow-up's grid (0.005 to 0.05), with and without
#: a fall-risk term (w = 10); d = 0.7 m/s, 16 participants, the whole 2,161
#: strides (docs/beyond/safety.md has the numbers and a finer probe).
CLAIM_LR, CLAIM_P = (0.005, 0.05), 16


@pytest.fixture(scope="module")
def safety_runs():
    out = {}
    for lr, w in ((0.005, 0.0), (0.005, 10.0), (0.05, 0.0)):
        e = experiments.get("safety-split-0.7")
        e = e._replace(settings={**e.settings, "learning_rate": lr, "fall_risk.weight": w})
        res = runner.run(e, CLAIM_P, 0)
        t = res.table(e.protocol)
        last = t[t.stride >= e.n_strides - 100].groupby("participant").mean(numeric_only=True)
        out[lr, w] = (np.asarray(res.fall_stride) >= 0, last)
    return out


@pytest.mark.slow
def test_a_fall_risk_term_keeps_a_larger_height_margin_at_a_higher_energy(safety_runs):
    """At the same learning rate, the walkers still walking over the last 100 strides keep
    their centre of mass higher with w > 0 and spend more energy (the follow-up's claim)."""
    _, off = safety_runs[0.005, 0.0]
    _, on = safety_runs[0.005, 10.0]
    print("h_min", off.com_height_min.mean(), on.com_height_min.mean(),
          "energy", off.metabolic_rate_calorimetry.mean(), on.metabolic_rate_calorimetry.mean())
    assert on.com_height_min.mean() > off.com_height_min.mean()
    assert on.metabolic_rate_calorimetry.mean() > off.metabolic_rate_calorimetry.mean()


@pytest.mark.slow
def test_fall_probability_rises_with_the_learning_rate(safety_runs):
    low, high = (safety_runs[lr, 0.0][0].mean() for lr in CLAIM_LR)
    print(f"fall probability: learning rate {CLAIM_LR[0]} {low:.3f}, {CLAIM_LR[1]} {high:.3f}")
    assert high > low


# --- the grid: an axis of experiments, a row per trial (issue 24, item 4) -------------------

def test_a_grid_of_experiments_must_share_their_timing(tmp_path):
    from locad_jax.workflows import sweep

    p = tmp_path / "s.toml"
    p.write_text('experiment = "safety-split-0.7"\n[grid]\n'
                 'experiment = ["safety-split-0.4", "classic-split-belt"]\n')
    with pytest.raises(ValueError, match=r"s\.toml: experiment 'classic-split-belt': its "
                                         r"components differ from 'safety-split-0.7'"):
        sweep.load_spec(str(p))
    p.write_text('experiment = "safety-split-0.7"\noutput = "rows"\n[grid]\n'
                 'learning_rate = [0.01]\n')
    with pytest.raises(ValueError, match=r'output \'rows\': must be "strides" or "summary"'):
        sweep.load_spec(str(p))


def test_the_shipped_fall_risk_grid_is_the_follow_ups():
    from locad_jax import sweeps
    from locad_jax.workflows import sweep

    spec = sweep.load_spec(sweeps.path("fall-risk-grid"))
    g = spec["grid"]
    # The shipped grid prints 10 significant digits: <= 5e-11 relative (or absolute, for
    # lambda <= 1); 1e-9 is 20x that.
    np.testing.assert_allclose(g["learning_rate"], np.linspace(0.005, 0.05, 20), rtol=1e-9)
    np.testing.assert_allclose(g["lambda_energy"], np.linspace(0, 1, 20), atol=1e-9)
    assert g["experiment"] == [f"safety-split-{d:.1f}" for d in catalogue.SAFETY_SPEED_DIFFERENCES]
    assert g["fall_risk.weight"] == [0.0, 10.0, 100.0]
    assert len(spec["points"]) == 3600 and spec["participants"] == 50
    assert spec["output"] == "summary"


@pytest.mark.slow
def test_a_summary_sweep_over_experiments_is_each_experiments_own_run(tmp_path):
    """Each row walks its own experiment's belts; a trial's summary is the mean of its
    run's last strides (participant j's key at every point: the runner's participant j)."""
    from locad_jax.analysis import cells as cl
    from locad_jax.workflows import sweep

    p = tmp_path / "s.toml"
    p.write_text('experiment = "safety-split-0.7"\nparticipants = 2\nstrides = 160\n'
                 'output = "summary"\nsummary_strides = 20\n[grid]\n'
                 'experiment = ["safety-split-0.4", "safety-split-1.0"]\n'
                 'learning_rate = [0.005, 0.05]\n')
    sweep.run_sweep(str(p), str(tmp_path / "out"), progress=False, chunk_rows=3)
    df = sweep.load(str(tmp_path / "out"))
    assert len(df) == 8 and df.fallen.dtype == bool and (df.fall_stride >= -1).all()
    walked = 0
    for d in (0.4, 1.0):
        e = experiments.get(f"safety-split-{d:.1f}")
        e = e._replace(settings={**e.settings, "learning_rate": 0.005})
        t = runner.run(e, 2, 0, 160).table(e.protocol)
        want = t[t.stride >= 140].groupby("participant").step_length_asymmetry.mean()
        got = df[(df.experiment == e.name) & (df.learning_rate == 0.005)].sort_values(
            "participant")
        ok = ~got.fallen.to_numpy()
        walked += ok.sum()
        # Belt speed: the protocol's product, one rounding; the asymmetry: the same block program
        # per row, its 20-stride mean summed in another order (~20 eps); 1e-12 is loose.
        np.testing.assert_allclose(got.v_belt1.to_numpy()[ok], -0.5 * (1 + d / 2), rtol=1e-12)
        np.testing.assert_allclose(got.step_length_asymmetry.to_numpy()[ok],
                                   want.to_numpy()[ok], rtol=1e-12)
        assert np.isnan(got.step_length_asymmetry.to_numpy()[~ok]).all()
    assert walked >= 2
    table = cl.cells(df, ["experiment", "learning_rate"])
    assert len(table) == 4 and table.trials.eq(2).all()
    assert table.fall_probability.between(0, 1).all()
    paths = cl.heatmaps(table.assign(lambda_energy=0.75), str(tmp_path), "learning_rate",
                        "lambda_energy", panels="experiment")
    assert len(paths) == 1 and os.path.getsize(paths[0]) > 1000


# --- fits with and without the fall term to an energy time course (issue 24, item 6) ------

@pytest.mark.slow
def test_an_energy_fit_with_the_fall_term_explains_data_walked_with_one(tmp_path):
    """The follow-up's model comparison on synthetic data: 4 participants walk the worked
    example's split belt (docs/FITTING.md) under the fall-risk theory (w = 10, learning
    rate 4e-5); their 1 Hz energy time course alone is fitted by the theories with and
    without the fall term (learning rate, energy weight and w free; leave-one-participant-
    out units). The generating theory must have the lower held-out error (at w > 0 the
    learner trades energy for height margin, so the energy falls further than the
    energy-plus-symmetry learner's; docs/beyond/safety.md has the numbers)."""
    from locad_jax.tools import fitting_example as fx
    from locad_jax.workflows import theories, theory_comparison

    paths = fx.copy_to(str(tmp_path))
    e = experiments.find(paths["example-split.toml"])
    truth = theories.apply(e, "fall-risk")
    truth = truth._replace(settings={**truth.settings, "learning_rate": 4e-5})
    t = runner.run(truth, 4, fx.SEED, fx.STRIDES).table(truth.protocol)
    onset = int(t[t.phase == "adaptation"].stride.min())
    # the fitted experiments' own strides end a little earlier or later: 15 s inside
    energy = fx.energy_course(t, onset, end_s=t.time_s.max() - 15)
    table, fits = theory_comparison.compare(
        energy, e, ["energy-plus-symmetry", "fall-risk"], target="energy",
        energy_onset="adaptation", seed=1, participants_model=4, starts=1, iterations=20,
        start_values={"learning_rate": 6e-5})
    print(table.drop(columns="parameters").to_string())
    held = dict(zip(table.theory, table.held_out_mse))
    assert table.theory.iloc[0] == "fall-risk", held
    assert fits["fall-risk"].values["fall_risk.weight"] > 0
