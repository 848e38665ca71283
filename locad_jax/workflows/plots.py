"""Figures of a run: belt speeds, asymmetry (or stride frequency), metabolic rate, survivors.

Every panel is the population's median and interquartile band against
stride, over the participants still walking; phases are shaded and labelled;
a survivors panel (with a tick per fall) is added when anyone fell.
"""

from typing import Callable, NamedTuple

import numpy as np

from ..model import constants as C
from . import writing
from .table import run_shape


def _band(ax, df, col, color, **kw):
    if df.empty:   # every participant fell at stride 0
        return
    strides, q = quartiles(df, col)
    ax.fill_between(strides, q[0], q[2], color=color, alpha=0.3, lw=0)
    ax.plot(strides, q[1], color=color, lw=1, **kw)


def quartiles(df, col):
    """``(strides (S,), quartiles (3, S))``: the 25th, 50th and 75th percentiles of
    ``col`` over each stride's rows, NaN left out (linear interpolation, as pandas').
    A run's table (participants in order, each with the same strides) is read as one
    (participants, strides) array; any other is grouped by stride."""
    shape = run_shape(df)
    if shape is not None:
        return (df["stride"].to_numpy()[:shape[1]],
                _quartiles(df[col].to_numpy(np.float64).reshape(shape).T))
    q = df.groupby("stride")[col].quantile(list(_QUARTILES)).unstack()
    return q.index.to_numpy(), q.to_numpy().T


_QUARTILES = (0.25, 0.5, 0.75)


def _quartiles(x):
    """(3, S) quartiles of each row of ``x`` (S, P), NaN left out (all NaN: NaN): pandas'
    linear interpolation, vectorised (``np.nanquantile`` loops over the rows in Python)."""
    x = np.sort(x, axis=1)                                   # NaN last
    n = np.count_nonzero(~np.isnan(x), axis=1)
    pos = np.asarray(_QUARTILES)[:, None] * np.maximum(n - 1, 0)
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, np.maximum(n - 1, 0))
    a, b = np.take_along_axis(x, lo.T, 1).T, np.take_along_axis(x, hi.T, 1).T
    return np.where(n > 0, a + (b - a) * (pos - lo), np.nan)


def _phases(ax_top, axes, df):
    """Shade the phases (from the strides' protocol phase) and label them above ``ax_top``
    where the label fits."""
    phase = df[df.phase != "fallen"].groupby("stride")["phase"].first()
    if phase.empty:
        return
    strides, labels = phase.index.to_numpy(), phase.to_numpy()
    span = df.stride.max() - df.stride.min() + 1
    starts = [0] + [i for i in range(1, len(labels)) if labels[i] != labels[i - 1]]
    shade, right, last = 0, -np.inf, None
    for a, b in zip(starts, starts[1:] + [len(labels)]):
        x0, x1, label = strides[a] - 0.5, strides[b - 1] + 0.5, labels[a]
        ramp = label == "ramp"
        repeat = label == last   # the same phase again after a ramp at unchanged speeds
        if not ramp and not repeat:
            shade, last = shade + 1, label
        for ax in axes:
            ax.axvspan(x0, x1, color="0.6" if ramp else ("0.93" if shade % 2 == 0 else "white"),
                       alpha=0.5 if ramp else 1.0, lw=0, zorder=0)
        width = 0.011 * span * (len(label) + 1)   # about the label's width at 7 pt
        mid = (x0 + x1) / 2
        if not repeat and (width < x1 - x0 or not ramp) and mid - width / 2 > right:
            ax_top.text(mid, 1.02, label, transform=ax_top.get_xaxis_transform(),
                        ha="center", va="bottom", fontsize=7, color="0.4" if ramp else "k")
            right = mid + width / 2


class Panel(NamedTuple):
    """An experiment-specific panel, drawn below the first two when ``when(df, exp)``.

    Attributes:
      columns: table columns plotted against stride.
      ylabel: the panel's y label (with the unit).
      when: ``(df, exp) -> bool``: whether the run shows this panel.
      lines: one line per participant (True) or the median and interquartile
        band of each column (False).
      ref: ``exp -> (y, label)`` of a dashed reference line, or None (a
        banded single column gets a thin zero line).
    """

    columns: tuple
    ylabel: str
    when: Callable
    lines: bool = False
    ref: Callable | None = None


def _has(column):
    return lambda df, exp: column in df.columns and bool(np.isfinite(df[column]).any())


def _periodic_exo(df, exp) -> bool:
    return float(np.max(exp.settings.get("exo_periodic.magnitude", 0.0))) != 0.0


#: Experiment-specific panels, in order (add one entry for a new mechanism's columns).
EXTRA_PANELS = [
    Panel(("foot_mass_1", "foot_mass_2"), "foot mass\n(body masses)", _has("foot_mass_1")),
    Panel(("step_length_asymmetry",), "step length asymmetry,\n(loaded - unloaded)/\n"
          "(loaded + unloaded)", _has("foot_mass_1")),
    Panel(("step_time_asymmetry",), "step time asymmetry\n(stance, eq. 9),\n"
          "(loaded - unloaded)/(sum)", _has("foot_mass_1")),
    Panel(("stride_period",), "stride period (s)", _periodic_exo, lines=True,
          ref=lambda exp: (exp.settings["exo_periodic.period"]
                           * C.time_unit(exp.protocol.leg_length), "impulse period")),
    Panel(("impulse_phase",), "impulse phase\n(fraction of stride,\n0: heel strike)",
          _has("impulse_phase"), lines=True, ref=lambda exp: (0.0, "heel strike")),
    Panel(("impulse_lead",), "learned nominal lead\n(fraction of\nthe period)",
          _has("impulse_lead"), lines=True),
    Panel(("proprio_correction_1", "proprio_correction_2"),
          "proprioceptive\ncorrection dv_k\n(non-dim sqrt(g L))", _has("proprio_correction_1")),
]


def _panel(ax, df, panel: Panel, exp):
    if panel.lines:
        for _, part in df.groupby("participant"):
            ax.plot(part.stride, part[panel.columns[0]], lw=0.7, alpha=0.8)
    else:
        for c, col in enumerate(panel.columns):
            _band(ax, df, col, f"C{4 + c}", label=col, ls="-" if c == 0 else "--")
        if len(panel.columns) > 1:
            ax.legend(loc="best", fontsize=7, ncol=len(panel.columns))
            ax.margins(y=0.3)
    if panel.ref is not None:
        y, label = panel.ref(exp)
        ax.axhline(y, color="k", ls="--", lw=1, label=label)
        ax.legend(loc="best", fontsize=7)
    elif not panel.lines and len(panel.columns) == 1:
        ax.axhline(0, color="0.5", lw=0.5)
    ax.set_ylabel(panel.ylabel, fontsize=8)


def save_panels(df, exp, path, overrides=None):
    """Write the run's figure (PNG at ``path``); returns ``path``.

    Args:
      df: the run's table (:func:`locad_jax.workflows.table.population_table`).
      exp: the experiment (name, figure, protocol).
      path: PNG file.
      overrides: the ``--set`` changes, shown in the title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    walking = df[~df.fallen] if df.fallen.any() else df
    n_part = df.participant.nunique()
    fall_at = df[df.fallen].groupby("participant")["stride"].min()
    extra = [p for p in EXTRA_PANELS if p.when(df, exp)]
    n_ax = 3 + len(extra) + bool(len(fall_at))
    fig, axes = plt.subplots(n_ax, 1, figsize=(8, 2.2 * n_ax + 1.2), sharex=True)
    su = C.speed_unit(exp.protocol.leg_length)
    speeds = walking.assign(belt1=-walking.v_belt1 * su, belt2=-walking.v_belt2 * su)
    _band(axes[0], speeds, "belt1", "C0", label="belt 1")
    _band(axes[0], speeds, "belt2", "C1", label="belt 2", ls="--")
    axes[0].set_ylabel("treadmill speed (m/s),\npositive (the model's\nbelt speeds are "
                       "negative)", fontsize=8)
    axes[0].margins(y=0.3)
    if not walking.empty:
        axes[0].legend(loc="best", fontsize=7, ncol=2)
    if exp.tied:
        _band(axes[1], walking, "stride_frequency_hz", "C2")
        axes[1].set_ylabel("stride frequency (Hz)")
    else:
        _band(axes[1], walking, "step_length_asymmetry", "C2")
        axes[1].axhline(0, color="0.5", lw=0.5)
        axes[1].set_ylabel("step length asymmetry,\n(fast - slow)/(fast + slow)\n(non-dim)",
                           fontsize=8)
    for j, panel in enumerate(extra):
        _panel(axes[2 + j], walking, panel, exp)
    k = 2 + len(extra)
    _band(axes[k], walking, "metabolic_rate_calorimetry", "C3")
    axes[k].set_ylabel("metabolic rate,\ncalorimetry (non-dim,\nM g^1.5 L^0.5)", fontsize=8)
    if len(fall_at):
        alive = (~df.fallen).groupby(df.stride).sum()
        axes[k + 1].step(alive.index, alive.to_numpy(), where="post", color="k", lw=1)
        axes[k + 1].plot(fall_at.to_numpy(), [-0.1 * n_part] * len(fall_at), "|", color="C3",
                         ms=8, label="a fall")
        axes[k + 1].set_ylim(-0.2 * n_part, 1.1 * n_part)
        axes[k + 1].set_ylabel("participants\nwalking")
        axes[k + 1].legend(loc="lower left", fontsize=7)
    axes[-1].set_xlabel("stride")
    _phases(axes[0], axes, df)
    sets = ", ".join(f"{k}={v:g}" for k, v in (overrides or {}).items())
    falls = f", {len(fall_at)} fell (medians over survivors)" if len(fall_at) else ", no falls"
    fig.suptitle(f"{exp.name} ({exp.figure}): {n_part} participants{falls}\n"
                 f"median and interquartile range" + (f"; --set {sets}" if sets else ""),
                 fontsize=9)
    fig.tight_layout()
    writing.save_figure(fig, path)
    plt.close(fig)
    return path
