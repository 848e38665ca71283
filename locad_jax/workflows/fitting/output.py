"""A fit's files: ``fit.json`` (:func:`record`), ``fits.csv`` and ``fit.png``
(:func:`figure`), written atomically."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from ... import __version__
from .. import summary, writing

if TYPE_CHECKING:
    from .fitter import FitResult


def record(res: FitResult) -> dict:
    """The content of ``fit.json``: per fitted parameter the group ``value``, its
    ``ci_low`` / ``ci_high`` and the ``participants``' values; the method, the
    interval's method, the experiment, strides, seed, loss, iterations, versions."""
    import optax

    parts = res.participants
    return {
        "parameters": {n: {"value": res.values[n], "ci_low": res.ci[n][0], "ci_high": res.ci[n][1],
                           "participants": {str(p): float(v) for p, v in
                                            zip(parts["participant"], parts[n])}}
                       for n in res.names},
        "method": res.info["method"], "interval": res.info["interval"],
        "experiment": res.info["experiment"], "experiment_spec": res.info["experiment_spec"],
        "strides": res.info["strides"],
        "seed": res.info["seed"], "participants_model": res.info["participants_model"],
        "loss": res.loss, "target": res.info["target"], "energy": res.info["energy"],
        "loss_unit": {"step_length_asymmetry": "mean squared difference of step length asymmetry",
                      "step_lengths": "mean squared difference of the fast and slow step "
                                      "lengths (m^2)",
                      "energy": "mean squared difference of the energy"}[res.info["target"]]
        + (" plus energy_weight x the energy's" if res.info["energy"] and
           res.info["target"] != "energy" else ""),
        "converged": res.converged, "iterations": res.iterations,
        "ci_reliable": res.converged and len(parts) >= 2,
        "warnings": res.info["warnings"],
        "participant_loss": {str(p): float(v) for p, v in zip(parts["participant"], parts["loss"])},
        "participant_converged": {str(p): bool(v) for p, v in
                                  zip(parts["participant"], parts["converged"])},
        "settings": {k: v for k, v in res.info.items()
                     if k not in ("method", "interval", "experiment", "experiment_spec",
                                  "strides", "seed", "warnings", "target", "energy",
                                  "participants_model", "wall_s")},
        "wall_s": res.info["wall_s"], "version": __version__,
        "versions": {**summary.versions(), "optax": optax.__version__},
    }


def figure(res: FitResult):
    """Fitted against observed curves: one small panel per participant (its
    observations and its fitted curve) and a group panel (every observation, the
    per-stride mean, the group fit)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parts = list(res.participants["participant"])
    n = len(parts) + 1
    cols = min(n, 4)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.0 * rows), squeeze=False,
                             sharex=True, sharey=True)
    obs, cur = res.observed, res.curves
    lengths = res.info.get("target") == "step_lengths"
    energy = res.info.get("target") == "energy"
    series = ([("step_length_fast", "model_step_length_fast", "fast"),
               ("step_length_slow", "model_step_length_slow", "slow")] if lengths
              else [("energy", "model_energy", None)] if energy
              else [("step_length_asymmetry", "model", None)])
    label = ", ".join(f"{k}={v:.3g}" for k, v in res.values.items())
    pairs = _by_condition(obs, cur)
    ax = axes[0, 0]
    for i, (cond, oc, cc) in enumerate(pairs):
        g = cc[cc.unit == "group"]
        for k, (o_col, m_col, leg) in enumerate(series):
            ax.plot(oc.stride, oc[o_col], ".", ms=1.5, color="0.6")
            mean = oc.groupby("stride")[o_col].mean()
            ax.plot(mean.index, mean.values, color="k", lw=0.8,
                    label="observed mean" if k == i == 0 else None)
            ax.plot(g.stride, g[m_col], color=f"C{3 + k + 2 * i}", lw=1.2,
                    label="fit" + "".join(f" ({x})" for x in (cond, leg) if x))
    ax.set_title(f"group: {label}", fontsize=7)
    ax.legend(fontsize=6, frameon=False)
    for j, p in enumerate(parts, start=1):
        ax = axes[j // cols, j % cols]
        for i, (_, oc, cc) in enumerate(pairs):
            o = oc[oc.participant == p]
            c = cc[cc.unit.astype(str) == str(p)]
            for k, (o_col, m_col, _) in enumerate(series):
                ax.plot(o.stride, o[o_col], ".", ms=1.5, color="0.5")
                ax.plot(c.stride, c[m_col], color=f"C{k + 2 * i}", lw=1.0)
        r = res.participants.iloc[j - 1]
        ax.set_title(f"{p}: " + ", ".join(f"{k}={r[k]:.3g}" for k in res.names), fontsize=7)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("stride", fontsize=7)
    for ax in axes[:, 0]:
        ax.set_ylabel("step length (m)" if lengths else
                      res.info["energy"]["column"].replace("_", " ") if energy else
                      "step length asymmetry", fontsize=7)
    for ax in axes.flat:
        ax.tick_params(labelsize=6)
    fig.suptitle(f"locad fit {res.info['experiment']}: {', '.join(res.names)} "
                 f"(K={res.info['participants_model']} model participants)", fontsize=8)
    fig.tight_layout()
    return fig


def _by_condition(obs, cur) -> list:
    """``[(label, observed, curves)]`` per condition (one, labelled "", without)."""
    if "condition" not in cur.columns:
        return [("", obs, cur)]
    return [(lab, obs[obs["condition"].astype(str) == lab], cur[cur["condition"] == lab])
            for lab in dict.fromkeys(cur["condition"])]


def write(res: FitResult, out: str, extra: dict | None = None) -> list:
    """Write ``fit.json``, ``fits.csv`` and ``fit.png`` into ``out`` atomically;
    returns their paths."""
    import matplotlib.pyplot as plt

    paths = [os.path.join(out, f) for f in ("fit.json", "fits.csv", "fit.png")]
    writing.write_json({**(extra or {}), **record(res)}, paths[0])
    writing.write_csv(res.participants, paths[1])
    fig = figure(res)
    try:
        writing.save_figure(fig, paths[2])
    finally:
        plt.close(fig)
    return paths
