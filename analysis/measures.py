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
    """(P, n) values of ``column`` during ``phase`` (strides in order) and the strides (n,).

    A phase label that occurs in two stretches must be told apart by the
    caller (protocols label each stretch differently).
    """
    sub = df[df["phase"] == phase]
    if sub.empty:
        raise ValueError(f"no strides in phase {phase!r}; phases: {sorted(df['phase'].unique())}")
    wide = sub.pivot(index="participant", columns="stride", values=column)
    return wide.to_numpy(), wide.columns.to_numpy()


def initial_transient(y, n: int = 5):
    """Mean of the first ``n`` strides of each row of (P, N) ``y``."""
    return np.nanmean(np.asarray(y)[:, :n], axis=1)


def early_change(y, n: int = 5, m: int = 25):
    """Mean of strides ``n .. n + m`` minus the initial transient (P,)."""
    y = np.asarray(y)
    return np.nanmean(y[:, n:n + m], axis=1) - initial_transient(y, n)


def plateau(y, n: int = 50):
    """Mean of the last ``n`` strides (P,)."""
    return np.nanmean(np.asarray(y)[:, -n:], axis=1)


def after_effect(post, baseline, n: int = 8, n_base: int = 50):
    """Mean of the first ``n`` post-adaptation strides minus the baseline (P,)."""
    return np.nanmean(np.asarray(post)[:, :n], axis=1) - plateau(baseline, n_base)


def time_constant(y, skip: int = 0):
    """Time constant (strides) of a single-exponential fit to each row, after ``skip`` strides."""
    y = np.asarray(y)[:, skip:]
    return fit_exponential(np.arange(y.shape[1], dtype=np.float64), y).tau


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
    return early - f[:, 0], np.nanmean(f[:, -n_end:], axis=1) - early
