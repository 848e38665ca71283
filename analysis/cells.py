"""Per-cell statistics of a summary sweep (``output = "summary"``) and heat maps over two
of its axes: the follow-up's fall-probability landscapes (docs/beyond/safety.md).

A cell is one grid point; its trials are the point's participants. Per cell:
``trials``, ``fall_probability`` (the fraction that fell) and, over the trials that did
not fall, the mean of each measure of :data:`MEASURES` (each already the mean over the
trial's last ``summary_strides`` strides).
"""

import os

import numpy as np
import pandas as pd

from locad_jax.workflows import writing

#: Measures averaged over a cell's surviving trials (when the sweep recorded them).
MEASURES = ("step_length_asymmetry", "metabolic_rate_calorimetry", "com_height_min",
            "fall_risk_penalty")


def cells(df: pd.DataFrame, axes) -> pd.DataFrame:
    """One row per cell of the summary table ``df`` (a row per point and participant):
    the ``axes`` columns, ``trials``, ``fall_probability`` and the survivors' means."""
    axes = list(axes)
    g = df.groupby(axes, sort=True)
    out = pd.DataFrame({"trials": g.size(), "fall_probability": g["fallen"].mean()})
    walking = df[~df["fallen"].astype(bool)]
    present = [m for m in MEASURES if m in df.columns]
    return out.join(walking.groupby(axes)[present].mean()).reset_index()


def heatmaps(table: pd.DataFrame, out: str, x: str, y: str, value: str = "fall_probability",
             panels: str | None = None) -> list:
    """One PNG per combination of the other axes (besides ``x``, ``y`` and ``panels``),
    each a row of heat maps of ``value`` over ``x`` x ``y``, one per value of
    ``panels``; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    others = [c for c in table.columns if c not in (x, y, panels, "trials", "fall_probability",
                                                    *MEASURES)]
    groups = table.groupby(others, sort=True) if others else [((), table)]
    paths = []
    for key, sub in groups:
        key = key if isinstance(key, tuple) else (key,)
        tag = "_".join(f"{n}-{v:g}" if isinstance(v, (int, float)) else f"{n}-{v}"
                       for n, v in zip(others, key))
        labels = list(dict.fromkeys(sub[panels])) if panels else [None]
        fig, axs = plt.subplots(1, len(labels), figsize=(4 * len(labels), 3.6), squeeze=False)
        for ax, lab in zip(axs[0], labels):
            s = sub if lab is None else sub[sub[panels] == lab]
            grid = s.pivot_table(index=y, columns=x, values=value)
            im = ax.imshow(grid.to_numpy(), origin="lower", aspect="auto", cmap="viridis",
                           vmin=0 if value == "fall_probability" else None,
                           vmax=1 if value == "fall_probability" else None,
                           extent=(-0.5, grid.shape[1] - 0.5, -0.5, grid.shape[0] - 0.5))
            for axis, values in ((ax.xaxis, grid.columns), (ax.yaxis, grid.index)):
                at = _ticks(len(values))
                axis.set_ticks(at, [f"{values[i]:.3g}" for i in at], fontsize=7)
            ax.set_xlabel(x, fontsize=8)
            ax.set_ylabel(y, fontsize=8)
            ax.set_title(f"{panels} {lab}" if panels else value, fontsize=8)
            fig.colorbar(im, ax=ax, label=value.replace("_", " "))
        fig.suptitle(", ".join(f"{n} {v}" for n, v in zip(others, key)) or value, fontsize=9)
        fig.tight_layout()
        path = os.path.join(out, f"{value}{'_' + tag if tag else ''}.png".replace("/", "-"))
        try:
            writing.save_figure(fig, path)
        finally:
            plt.close(fig)
        paths.append(path)
    return paths


def _ticks(n: int) -> np.ndarray:
    """At most 4 evenly spread tick positions of n cells."""
    return np.unique(np.linspace(0, n - 1, min(n, 4)).round().astype(int))
