"""Sensitivity figures of a sweep: measures against each swept parameter.

Per grid point and participant: final step length asymmetry (last 50
strides of adaptation), after-effect (first 8 strides tied again minus
baseline), energy reduction during adaptation (first minus last energy
rate, as a fraction of the first) and whether the walker fell.
"""

import os

import numpy as np
import pandas as pd

from locad_jax import writing

SLA = "step_length_asymmetry"


def point_measures(df: pd.DataFrame, adapt="adaptation", post="post-adaptation",
                   base="baseline") -> pd.DataFrame:
    """One row per (point, participant) with the measures above and the grid columns."""
    grid = [c for c in df.columns[1:df.columns.get_loc("participant")]]
    out = []
    for (point, part), g in df.groupby(["point", "participant"], sort=True):
        g = g.sort_values("stride")
        a, p, b = (g[g.phase == adapt], g[g.phase == post], g[g.phase == base])
        e0 = a.energy_rate.iloc[:5].mean() if len(a) else np.nan
        e1 = a.energy_rate.dropna().iloc[-10:].mean() if a.energy_rate.notna().any() else np.nan
        rec = {"point": point, "participant": part, **{k: g[k].iloc[0] for k in grid},
               "final_asymmetry": a[SLA].iloc[-10:].mean() if len(a) else np.nan,
               "after_effect": (p[SLA].iloc[:2].mean() - b[SLA].iloc[-10:].mean())
               if len(p) and len(b) else np.nan,
               "energy_reduction": (e0 - e1) / e0 if np.isfinite(e0) else np.nan,
               "fallen": bool(g.fallen.any())}
        out.append(rec)
    return pd.DataFrame(out)


def figures(df: pd.DataFrame, out: str, **phases) -> list:
    """Write one PNG per swept parameter into ``out``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = point_measures(df, **phases)
    grid = [c for c in m.columns if c not in ("point", "participant", "final_asymmetry",
                                              "after_effect", "energy_reduction", "fallen")]
    paths = []
    for x in grid:
        if m[x].nunique() < 2:
            continue
        fig, axes = plt.subplots(1, 4, figsize=(15, 3.2))
        for ax, col in zip(axes[:3], ["final_asymmetry", "after_effect", "energy_reduction"]):
            q = m.groupby(x)[col].quantile([0.25, 0.5, 0.75]).unstack()
            ax.fill_between(q.index, q[0.25], q[0.75], alpha=0.3, lw=0)
            ax.plot(q.index, q[0.5], "o-", ms=3)
            ax.set_xlabel(x)
            ax.set_ylabel(col.replace("_", " "))
        rate = m.groupby(x)["fallen"].mean()
        axes[3].plot(rate.index, rate.values, "o-", color="C3", ms=3)
        axes[3].set_xlabel(x)
        axes[3].set_ylabel("fall rate")
        axes[3].set_ylim(-0.05, 1.05)
        vals = m[x].to_numpy(float)
        if vals.min() > 0 and vals.max() / vals.min() > 20:
            for ax in axes:
                ax.set_xscale("log")
        fig.tight_layout()
        path = os.path.join(out, f"sensitivity_{x}.png")
        writing.save_figure(fig, path)
        plt.close(fig)
        paths.append(path)
    return paths
