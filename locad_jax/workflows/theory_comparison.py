"""Which theory explains the data: ``locad fit OBSERVED --experiment NAME --theories A,B,...``.

Each theory (:mod:`locad_jax.workflows.theories`, applied over the experiment) has its
free parameters (``Theory.free``) fitted to the same observations by
:func:`locad_jax.workflows.fitting.fit` with leave-one-participant-out units: the group
fit (every participant; in-sample error, likelihood) and, for each participant, the fit
without them, scored on them (held-out error). Per theory (``theories.csv``, one row):

* ``in_sample_mse``: the group fit's loss (mean squared difference, the fit's loss unit);
* ``held_out_mse``: the mean over participants of their loss at the fit without them;
* ``sd``, ``log_likelihood``: under independent Gaussian residuals with one SD, its
  maximum-likelihood value ``sqrt(RSS / n)`` over the n observations:
  ``LL = -n/2 (log(2 pi sd^2) + 1)``;
* ``aic = 2 k - 2 LL``, ``bic = k log(n) - 2 LL`` with ``k`` the fitted parameters plus
  the SD;
* ``rank`` by held-out error; ``p_vs_best``: a paired t-test over participants of the
  held-out errors against the best theory's (``scipy.stats.ttest_rel``, two-sided);
  ``within_noise``: ``p_vs_best >= 0.05`` (the difference is not resolved by these
  participants).
"""

from __future__ import annotations

import math
import os

import numpy as np

from . import fitting, theories, writing
from .experiments import Experiment, find

#: Columns of ``theories.csv`` (besides one column per fitted parameter).
COLUMNS = ("theory", "rank", "parameters", "in_sample_mse", "held_out_mse", "sd",
           "log_likelihood", "aic", "bic", "n_observations", "k", "p_vs_best", "within_noise",
           "converged")
#: The significance level of ``within_noise``.
ALPHA = 0.05


def compare(observed, experiment, names, **fit_kw):
    """Fit each theory of ``names`` to ``observed`` (see the module's docstring).

    Args:
      observed: observations (a DataFrame checked by :func:`fitting.load_observed`, or a
        path).
      experiment: the protocol the participants walked (an Experiment or its name).
      names: theory names (:data:`locad_jax.workflows.theories.THEORIES`).
      fit_kw: passed to :func:`fitting.fit` (``seed``, ``participants_model``,
        ``iterations``, ``method``, ...).

    Returns:
      ``(table, fits)``: the DataFrame of ``theories.csv`` ranked by held-out error, and
      ``{theory: FitResult}``.
    """
    import pandas as pd
    from scipy import stats

    exp = experiment if isinstance(experiment, Experiment) else find(experiment)
    names = list(dict.fromkeys(names))
    if not names:
        raise ValueError("--theories: name at least one theory")
    for n in names:
        theories.get(n)
    if not isinstance(observed, pd.DataFrame):
        observed = fitting.load_observed(observed, exp)
    fits, rows = {}, []
    for n in names:
        th = theories.get(n)
        res = fitting.fit(observed, theories.apply(exp, n), th.free, units="leave-one-out",
                          **fit_kw)
        fits[n] = res
        nobs = res.info["observations"]
        k = len(th.free) + 1
        sd = math.sqrt(res.info["residual_ss"] / nobs)
        ll = -0.5 * nobs * (math.log(2 * math.pi * sd ** 2) + 1.0)
        held = res.info["held_out"]
        rows.append({"theory": n, "parameters": ";".join(f"{p}={v:.6g}" for p, v in
                                                         res.values.items()),
                     **res.values, "in_sample_mse": res.loss,
                     "held_out_mse": float(np.mean(list(held.values()))), "sd": sd,
                     "log_likelihood": ll, "aic": 2 * k - 2 * ll,
                     "bic": k * math.log(nobs) - 2 * ll, "n_observations": nobs, "k": k,
                     "converged": res.converged, "_held": held})
    table = pd.DataFrame(rows).sort_values("held_out_mse", kind="stable").reset_index(drop=True)
    table.insert(1, "rank", np.arange(1, len(table) + 1))
    best = table["_held"].iloc[0]
    parts = list(best)
    p = [1.0 if i == 0 else float(stats.ttest_rel([h[q] for q in parts],
                                                  [best[q] for q in parts]).pvalue)
         for i, h in enumerate(table["_held"])]
    table["p_vs_best"] = p
    table["within_noise"] = [i == 0 or v >= ALPHA for i, v in enumerate(p)]
    table = table.drop(columns="_held")
    extra = [c for c in table.columns if c not in COLUMNS]
    return table[list(COLUMNS[:3]) + extra + list(COLUMNS[3:])], fits


def figure(table, fits):
    """Each theory's fitted group curve over the observations (per-stride mean)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = fits[table.theory.iloc[0]]
    obs = first.observed
    col = "energy" if first.info["target"] == "energy" else "step_length_asymmetry"
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(obs.stride, obs[col], ".", ms=1.5, color="0.7", label="observed")
    mean = obs.groupby("stride")[col].mean()
    ax.plot(mean.index, mean.values, color="k", lw=0.8, label="observed mean")
    for i, r in table.iterrows():
        cur = fits[r.theory].curves
        g = cur[cur.unit == "group"]
        ax.plot(g.stride, g.model, lw=1.2, color=f"C{i}",
                label=f"{r['rank']}. {r.theory} (held-out {r.held_out_mse:.3g})")
    ax.set_xlabel("stride")
    ax.set_ylabel(col.replace("_", " "))
    ax.legend(fontsize=6, frameon=False)
    ax.set_title(f"which theory: {first.info['experiment'].split('@')[0]}, ranked by "
                 "leave-one-participant-out error", fontsize=8)
    fig.tight_layout()
    return fig


def write(table, fits, out: str, extra: dict | None = None) -> list:
    """Write ``theories.csv``, ``theories.png`` and ``theories.json`` (each theory's
    ``fit.json`` record and the method) into ``out`` atomically; returns their paths."""
    import matplotlib.pyplot as plt

    paths = [os.path.join(out, f) for f in ("theories.csv", "theories.png", "theories.json")]
    writing.write_csv(table, paths[0])
    fig = figure(table, fits)
    try:
        writing.save_figure(fig, paths[1])
    finally:
        plt.close(fig)
    writing.write_json({**(extra or {}), "method": __doc__.split("\n\n", 1)[1].strip(),
                        "theories": {n: fitting.record(r) for n, r in fits.items()}}, paths[2])
    return paths
