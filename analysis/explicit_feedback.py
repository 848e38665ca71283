"""Explicit feedback (paper Fig. 10): the protocols with feedback against protocol 0.

Windows are in time (``time_s``), so that a protocol with feedback and
protocol 0 (the same belts) are compared over the same stretch of the
protocol: the feedback window ``[t_on, t_off)`` (the strides labelled
``explicit-feedback``) and stretches just before and after it.
"""

import numpy as np
import pandas as pd

from locad_jax.model import constants as C
from locad_jax.workflows.experiments import EXPLICIT_LABEL as LABEL

SLA = "step_length_asymmetry"


def window_s(protocol):
    """``(t_on, t_off)`` in seconds of a protocol's ``explicit-feedback`` phases."""
    span = protocol.span(LABEL)
    if span is None:
        raise ValueError(f"protocol has no phase labelled {LABEL!r}")
    tu = C.time_unit(protocol.leg_length)
    return span[0] * tu, span[1] * tu


def window_mean(df: pd.DataFrame, a: float, b: float, column: str = SLA) -> np.ndarray:
    """Per-participant mean of ``column`` over strides starting in ``[a, b)`` seconds (P,)."""
    s = df[(df.time_s >= a) & (df.time_s < b) & ~df.fallen]
    return s.groupby("participant")[column].mean().to_numpy()


#: Stretches compared, in seconds relative to the window ``(t_on, t_off)``.
STRETCHES = {
    "before (last 30 s)": lambda a, b: (a - 30.0, a),
    "on: first 60 s": lambda a, b: (a, a + 60.0),
    "on: whole window": lambda a, b: (a, b),
    "on: last 60 s": lambda a, b: (b - 60.0, b),
    "off: first 30 s": lambda a, b: (b, b + 30.0),
    "off: 30-120 s": lambda a, b: (b + 30.0, b + 120.0),
    "off: 120-300 s": lambda a, b: (b + 120.0, b + 300.0),
}


def summary(with_feedback: pd.DataFrame, reference: pd.DataFrame, protocol) -> pd.DataFrame:
    """Population medians of the step length asymmetry over :data:`STRETCHES`, with
    feedback and in protocol 0; ``closer`` = |reference| - |with feedback| (positive:
    nearer symmetry with feedback)."""
    a, b = window_s(protocol)
    rows = []
    for name, f in STRETCHES.items():
        x, y = f(a, b)
        m1 = float(np.median(window_mean(with_feedback, x, y)))
        m0 = float(np.median(window_mean(reference, x, y)))
        rows.append({"stretch": name, "start_s": x, "end_s": y, "with_feedback": m1,
                     "protocol_0": m0, "closer": abs(m0) - abs(m1)})
    return pd.DataFrame(rows)


def implicit_asymmetry(df: pd.DataFrame) -> pd.Series:
    """The implicit part's step length asymmetry of each stride: that of the learner's
    nominal step lengths ``D = 2 |sin p|`` (``p_1``: odd step, ``p_4``: even step),
    ``(D_even - D_odd) / (D_even + D_odd)``, the sign of ``step_length_asymmetry`` when
    belt 1 is fast (the explicit protocols' belts). The explicit module's correction
    is not in it: it is what the implicit learner has learned."""
    d_odd, d_even = np.abs(np.sin(df.p_1)), np.abs(np.sin(df.p_4))
    return (d_even - d_odd) / (d_even + d_odd)


def progress(df: pd.DataFrame, a: float, b: float) -> np.ndarray:
    """Per participant (P,): the least-squares slope of :func:`implicit_asymmetry`
    against the stride index over strides starting in ``[a, b)`` s (per stride)."""
    s = df[(df.time_s >= a) & (df.time_s < b) & ~df.fallen]
    return np.asarray([np.polyfit(g.stride.to_numpy(float), implicit_asymmetry(g).to_numpy(),
                                  1)[0] for _, g in s.groupby("participant")])


def implicit_summary(with_feedback: pd.DataFrame, reference: pd.DataFrame,
                     protocol) -> dict:
    """The implicit learner while the module is on, against protocol 0 (the same
    participants: the same seed). Signs are those of learning: ``direction`` is the
    sign of protocol 0's median :func:`progress` over the window (the way the
    implicit part moves as it learns), and every number is multiplied by it.

    * ``progress_with``, ``progress_0``: median :func:`progress` over the window
      (per stride), ``progress_ratio`` their ratio (below 1: learning slower);
    * ``deficit``: median over participants of protocol 0's implicit asymmetry minus
      that with feedback over the window's last 30 s (positive: learned less);
    * ``deficit_p``: one-sided paired t-test p-value that the deficit is > 0.
    """
    from scipy import stats

    a, b = window_s(protocol)
    pw, p0 = progress(with_feedback, a, b), progress(reference, a, b)
    direction = float(np.sign(np.median(p0)))
    end = lambda df: window_mean(df.assign(imp=implicit_asymmetry(df)),  # noqa: E731
                                 b - 30.0, b, "imp")
    deficit = direction * (end(reference) - end(with_feedback))
    return {"direction": direction, "progress_with": direction * float(np.median(pw)),
            "progress_0": direction * float(np.median(p0)),
            "progress_ratio": float(np.median(pw) / np.median(p0)),
            "deficit": float(np.median(deficit)),
            "deficit_p": float(stats.ttest_1samp(deficit, 0.0, alternative="greater").pvalue),
            "participants": len(deficit)}


def figure(panels, path, title=""):
    """Fig. 10c-d style figure: one panel per ``(label, df_feedback, df_0, protocol,
    (x0_s, x1_s))``, population median step length asymmetry against time with and
    without feedback, the feedback window shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from locad_jax.workflows import writing

    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 2.6 * len(panels) + 0.6))
    axes = np.atleast_1d(axes)
    for ax, (label, d1, d0, protocol, (x0, x1)) in zip(axes, panels):
        a, b = window_s(protocol)
        for df, name, color in ((d0, "protocol 0 (no feedback)", "0.4"),
                                (d1, label, "C3")):
            s = df[(df.time_s >= x0) & (df.time_s < x1) & ~df.fallen]
            q = s.groupby("stride").agg(t=("time_s", "median"), m=(SLA, "median"))
            ax.plot(q.t / 60.0, q.m, color=color, lw=1, label=name)
        ax.axvspan(a / 60.0, b / 60.0, color="C2", alpha=0.15, lw=0, label="explicit feedback on")
        ax.axhline(0, color="0.5", lw=0.5)
        ax.set_ylabel("step length asymmetry\n(population median)", fontsize=8)
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("time (min)")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    writing._atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=100))
    plt.close(fig)
    return path
