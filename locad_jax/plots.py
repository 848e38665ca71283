"""Figures of a run: belt speeds, asymmetry (or stride frequency), metabolic rate."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from . import writing  # noqa: E402


def _band(ax, df, col, color):
    g = df.groupby("stride")[col]
    q = g.quantile([0.25, 0.5, 0.75]).unstack()
    ax.fill_between(q.index, q[0.25], q[0.75], color=color, alpha=0.3, lw=0)
    ax.plot(q.index, q[0.5], color=color, lw=1)
    ax.set_ylabel(col.replace("_", " "))


def save_panels(df, exp, path):
    """Population median and interquartile band against stride (PNG at ``path``)."""
    split = (df["v_belt1"] != df["v_belt2"]).any()
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    first = df[df.participant == 0]
    axes[0].plot(first.stride, -first.v_belt1, label="belt 1")
    axes[0].plot(first.stride, -first.v_belt2, label="belt 2", ls="--")
    axes[0].set_ylabel("belt speed (non-dim)")
    axes[0].legend(loc="upper right", fontsize=8)
    _band(axes[1], df, "step_length_asymmetry" if split else "stride_frequency_hz", "C0")
    _band(axes[2], df, "metabolic_rate_calorimetry", "C3")
    axes[2].set_xlabel("stride")
    axes[0].set_title(f"{exp.name} ({exp.figure}), {df.participant.nunique()} participants")
    fig.tight_layout()
    writing.save_figure(fig, path)
    plt.close(fig)
    return path
