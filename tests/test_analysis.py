import numpy as np
import pandas as pd
import pytest
from scipy.optimize import curve_fit

from locad_jax.analysis import fits, measures as am


def _curves(rng, n=12, N=400):
    t = np.arange(N, dtype=float)
    a0 = rng.uniform(-0.1, 0.1, n)
    a1 = rng.uniform(-0.3, -0.05, n)
    tau = rng.uniform(15, 150, n)
    y = a0[:, None] + a1[:, None] * np.exp(-t[None] / tau[:, None])
    return t, y + rng.normal(0, 0.004, y.shape), tau


def test_exponential_fit_matches_scipy():
    rng = np.random.default_rng(0)
    t, y, tau_true = _curves(rng)
    fit = fits.fit_exponential(t, y)
    for i in range(y.shape[0]):
        popt, _ = curve_fit(lambda t, a0, a1, tau: a0 + a1 * np.exp(-t / tau), t, y[i],
                            p0=[y[i, -1], y[i, 0] - y[i, -1], 50.0], maxfev=20000)
        # Two optimisers on one minimum: curve_fit's stopping (xtol 1.5e-8 on its steps) leaves
        # tau up to ~5e-7 relative from L-BFGS's; the bounds (tau 1e-4, a0/a1 ~1e-5 of their
        # size) are loose, still 1/60 of tau's smallest standard error here (0.6%).
        assert fit.tau[i] == pytest.approx(popt[2], rel=1e-4)
        assert fit.a0[i] == pytest.approx(popt[0], abs=1e-6)
        assert fit.a1[i] == pytest.approx(popt[1], abs=1e-5)
    # Statistical: noise 0.004 on these amplitudes over 400 strides gives tau standard
    # errors of 0.6-2.6% (curve_fit's covariance); 20% is 8 of the worst one.
    assert np.all(np.abs(fit.tau / tau_true - 1) < 0.2)


def test_exponential_fit_exact_and_nan():
    t = np.arange(300.0)
    y = 0.05 - 0.2 * np.exp(-t / 40.0)
    y_nan = y.copy()
    y_nan[[5, 17, 250]] = np.nan
    fit = fits.fit_exponential(t, np.stack([y, y_nan]))
    # Noise-free data: the fit recovers the generating tau and a0 up to L-BFGS's
    # convergence (rounding level, ~1e-15); 1e-6 / 1e-8 are loose bounds on it.
    np.testing.assert_allclose(fit.tau, 40.0, rtol=1e-6)
    np.testing.assert_allclose(fit.a0, 0.05, atol=1e-8)


def test_measures_on_synthetic_curves():
    base = np.zeros((3, 100)) + np.array([[0.0], [0.01], [-0.01]])
    post = base[:, :1] + 0.2 * np.exp(-np.arange(200) / 20.0)[None]
    ae = am.after_effect(post, base)
    # Default rtol 1e-7: the same 8- to 50-term means computed two ways, which differ by
    # rounding (n eps, ~1e-15 relative).
    np.testing.assert_allclose(ae, np.mean(0.2 * np.exp(-np.arange(8) / 20.0)))
    adapt = -0.15 + 0.18 * (1 - np.exp(-np.arange(1000) / 100.0))[None].repeat(3, 0)
    np.testing.assert_allclose(am.initial_transient(adapt), np.mean(adapt[0, :5]))
    np.testing.assert_allclose(am.plateau(adapt), np.mean(adapt[0, -50:]))
    np.testing.assert_allclose(am.early_change(adapt), adapt[0, 5:30].mean() - adapt[0, :5].mean())
    # Noise-free curve: the fit's convergence error (as above), bounded loosely at 1e-6.
    np.testing.assert_allclose(am.time_constant(adapt), 100.0, rtol=1e-6)
    second = -0.1 + 0.13 * (1 - np.exp(-np.arange(1000) / 40.0))[None].repeat(3, 0)
    dtau, dtrans = am.savings(adapt, second)
    # Difference of two fits each within 1e-6 relative: (100 + 40) x 1e-6 / 60 = 2.3e-6.
    np.testing.assert_allclose(dtau, 60.0, rtol=1e-5)
    np.testing.assert_allclose(dtrans, am.initial_transient(adapt) - am.initial_transient(second))
    f = 0.9 + 0.1 * (1 - np.exp(-np.arange(100) / 2.0)) + 0.02 * (1 - np.exp(-np.arange(100) / 40))
    fast, slow = am.frequency_change(f[None])
    # Exact values of this curve: fast 0.0994 (the 0.1 step, mostly done by strides 5-10),
    # slow 0.0185 (the 0.02 step's remainder); the bounds bracket them, 0.02 being the whole
    # slow step.
    assert fast[0] > 0.09 and 0.005 < slow[0] < 0.02


def test_phase_matrix():
    df = pd.DataFrame({"participant": np.repeat([0, 1], 4), "stride": np.tile(np.arange(4), 2),
                       "phase": np.tile(["a", "a", "b", "b"], 2), "x": np.arange(8.0)})
    m, n = am.phase_matrix(df, "b", "x")
    np.testing.assert_array_equal(m, [[2, 3], [6, 7]])
    np.testing.assert_array_equal(n, [2, 2])
    # Participants reaching a phase at different strides are aligned on their own start.
    df2 = df.copy()
    df2.loc[5, "phase"] = "b"          # participant 1 enters "b" one stride earlier
    m, n = am.phase_matrix(df2, "b", "x")
    np.testing.assert_array_equal(m[0], [2, 3, np.nan])
    np.testing.assert_array_equal(m[1], [5, 6, 7])
    np.testing.assert_array_equal(am.plateau(m, 2), [2.5, 6.5])
    with pytest.raises(ValueError, match="phase"):
        am.phase_matrix(df, "c", "x")


def test_stats_against_scipy():
    from scipy import stats as ss

    from locad_jax.analysis import stats

    rng = np.random.default_rng(3)
    a, b = rng.normal(1.0, 1.0, 12), rng.normal(0.2, 1.5, 14)
    c = stats.compare(a, b, paired=False, alternative="greater")
    ref = ss.ttest_ind(a, b, alternative="greater")
    # Default rel 1e-6: the same t-test formulas as scipy's (rounding, ~1e-15).
    assert c.statistic == pytest.approx(ref.statistic) and c.p_value == pytest.approx(ref.pvalue)
    assert c.df == 24 and c.test == "unpaired t-test, one-tailed"
    pooled = np.sqrt((11 * a.var(ddof=1) + 13 * b.var(ddof=1)) / 24)
    assert c.effect_size == pytest.approx((a.mean() - b.mean()) / pooled)
    assert c.ci_low < a.mean() - b.mean() < c.ci_high
    x, y = rng.normal(0, 1, 10), rng.normal(0, 1, 10)
    d = stats.compare(x, x + 0.5 + 0.1 * y, paired=True)
    ref = ss.ttest_rel(x, x + 0.5 + 0.1 * y)
    # Default rel 1e-6: scipy's own ttest_rel on the same data (rounding only).
    assert d.p_value == pytest.approx(ref.pvalue) and d.df == 9
    assert stats.direction(d) == "a < b"
    assert stats.direction(stats.compare(x, y, paired=False)) == "no significant difference"


def test_small_end_to_end_report(tmp_path):
    from locad_jax.analysis import report

    rows = [r for r in report.ROWS if r.comparison.startswith("perturbation size")]
    table = report.run_report(str(tmp_path), participants=3, rows=rows, n_strides=400)
    assert {"comparison", "measure", "test", "statistic", "df", "p_value", "effect_size",
            "ci_low", "ci_high", "paper_direction", "found_direction",
            "agrees"} <= set(table.columns)
    assert len(table) == 2 and (table.df == 4).all()
    assert table.iloc[0].found_direction == "a > b"           # larger split, larger transient
    csv = pd.read_csv(tmp_path / "table_s1.csv")
    assert list(csv.comparison) == list(table.comparison)
    md = (tmp_path / "report.md").read_text()
    assert "Supplementary Table 1" in md and "perturbation size" in md
    assert (tmp_path / "comparisons.png").stat().st_size > 1000
    assert len(list((tmp_path / "groups").glob("*.parquet"))) == 2


def _sweep_table(every):
    """A one-point, one-participant sweep table recorded every ``every`` strides."""
    s = np.arange(0, 200, every)
    phase = np.where(s < 100, "baseline", "post-adaptation")
    k = s - 100
    sla = np.where(k < 0, 0.0, np.where(k < 2, 1.0, np.where(k < 8, 0.5, 0.0)))
    return pd.DataFrame({"point": 0, "learning_rate": 1e-4, "participant": 0, "stride": s,
                         "phase": phase, "step_length_asymmetry": sla, "energy_rate": 1.0,
                         "fallen": False})


def test_sensitivity_windows_count_strides_not_rows():
    from locad_jax.analysis import sensitivity

    for every in (1, 2):
        m = sensitivity.point_measures(_sweep_table(every))
        # First 8 strides of post-adaptation: 2 at 1.0 and 6 at 0.5, whatever is recorded.
        # Default rel 1e-6: a mean of 8 dyadic values, exact in binary.
        assert m.after_effect.iloc[0] == pytest.approx(0.625)
    with pytest.raises(ValueError, match="every stride"):
        am.phase_matrix(_sweep_table(2), "post-adaptation", "step_length_asymmetry")


def test_table_energy_rate_is_the_models():
    from locad_jax.workflows import experiments as ex
    from locad_jax.workflows import measures
    from locad_jax.model.components import objectives as objective
    from locad_jax.workflows import runner

    e = ex.get("classic-split-belt")
    r = runner.run(e, 2, seed=1, n_strides=6, record=runner.TABLE_RECORDS)
    df = r.table(e.protocol)
    np.testing.assert_array_equal(df.energy_rate.to_numpy(),
                                  np.asarray(r.records["f_energy"]).reshape(-1))
    assert measures.energy_rate is objective.energy_rate   # one definition
