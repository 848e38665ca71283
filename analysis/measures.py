"""Per-participant measures of adaptation from per-stride tables.

All functions take a long table (one row per participant and stride, as
written by ``locad run``: columns ``participant``, ``stride``, ``phase`` and
the measure) or a (P, N) array, and return one value per participant.

Definitions (paper Methods and Supplementary Table 1):

* initial transient: mean of the first ``n`` (5) strides of a phase;
* early change: mean of strides ``n .. n + m`` (5..30) minus the initial transient;
* plateau: mean of the last ``n`` (50) strides of a phase;
* after-effect: mean of the first 8 strides after the belts are tied again,
  minus the baseline (mean of the last 50 baseline strides);
* time constant: single-exponential fit over a phase (:mod:`analysis.fits`);
* savings: first minus second adaptation's time constant (positive: faster
  re-adaptation), and the reduction of the initial transient.
"""

import numpy as np
import pandas as pd

from .fits import fit_exponential


def phase_matrix(df: pd.DataFrame, phase: str, column: str):
    """(P, n) values of ``column`` during ``phase``, each row from that participant's
    own first stride of the phase (participants reach a phase at different strides),
    padded with NaN on the right; and the number of strides per participant (P,).

    A phase label that occurs in two stretches must be told apart by the
    caller (protocols label each stretch differently). The measures below
    count strides as columns, so the table must hold every stride.
    """
    sub = df[df["phase"] == phase]
    if sub.empty:
        raise ValueError(f"no strides in phase {phase!r}; phases: {sorted(df['phase'].unique())}")
    sub = sub.sort_values(["participant", "stride"])
    recorded = np.unique(df["stride"].to_numpy())
    if np.any(np.diff(recorded) != 1):
        raise ValueError(f"phase {phase!r}: the table does not hold every stride (recorded "
                         "every k-th?); these measures count strides, use stride_window")
    groups = [g[column].to_numpy(np.float64) for _, g in sub.groupby("participant", sort=True)]
    n = np.asarray([len(g) for g in groups])
    out = np.full((len(groups), n.max()), np.nan)
    for i, g in enumerate(groups):
        out[i, :len(g)] = g
    return out, n


def stride_window(g: pd.DataFrame, n: int, end: str = "first") -> pd.DataFrame:
    """Rows of one participant's table ``g`` (sorted by stride) in its first or last
    ``n`` strides, counted in strides whatever the recording interval."""
    if g.empty:
        return g
    s = g["stride"].to_numpy()
    keep = s < s[0] + n if end == "first" else s > s[-1] - n
    return g[keep]


def _last(y, n):
    """Last ``n`` finite values of each row (NaN-padded rows)."""
    y = np.asarray(y, np.float64)
    out = np.full((y.shape[0], n), np.nan)
    for i, row in enumerate(y):
        r = row[np.isfinite(row)][-n:]
        out[i, n - len(r):] = r
    return out


def initial_transient(y, n: int = 5):
    """Mean of the first ``n`` strides of each row of (P, N) ``y``."""
    return np.nanmean(np.asarray(y)[:, :n], axis=1)


def early_change(y, n: int = 5, m: int = 25):
    """Mean of strides ``n .. n + m`` minus the initial transient (P,)."""
    y = np.asarray(y)
    return np.nanmean(y[:, n:n + m], axis=1) - initial_transient(y, n)


def plateau(y, n: int = 50):
    """Mean of the last ``n`` (finite) strides of each row (P,)."""
    return np.nanmean(_last(y, n), axis=1)


def after_effect(post, baseline, n: int = 8, n_base: int = 50):
    """Mean of the first ``n`` post-adaptation strides minus the baseline (P,)."""
    return np.nanmean(np.asarray(post)[:, :n], axis=1) - plateau(baseline, n_base)


def time_constant(y, skip: int = 0, max_ratio: float = 10.0):
    """Time constant (strides) of a single-exponential fit to each row, after ``skip`` strides.

    A time constant above ``max_ratio`` times the fitted span is not
    identifiable from the data (the curve is a straight line there): NaN.
    """
    y = np.asarray(y)[:, skip:]
    tau = fit_exponential(np.arange(y.shape[1], dtype=np.float64), y).tau
    span = np.sum(np.isfinite(y), axis=1)
    return np.where(tau <= max_ratio * span, tau, np.nan)


def savings(first, second, skip: int = 0):
    """``(tau_first - tau_second, transient_first - transient_second)`` per participant."""
    return (time_constant(first, skip) - time_constant(second, skip),
            initial_transient(first) - initial_transient(second))


def frequency_change(freq, n_fast: int = 5, n_end: int = 20):
    """Tied-belt step-frequency measures of a phase: (fast change, slow change).

    fast: mean of strides ``n_fast .. 2 n_fast`` minus the first stride of the
    phase; slow: last ``n_end`` strides minus strides ``n_fast .. 2 n_fast``.
    """
    f = np.asarray(freq)
    early = np.nanmean(f[:, n_fast:2 * n_fast], axis=1)
    return early - f[:, 0], plateau(f, n_end) - early
