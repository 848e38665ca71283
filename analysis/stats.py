"""Group comparisons as the paper reports them (Supplementary Table 1).

Each comparison is a t-test (paired or unpaired, one- or two-tailed) on a
per-participant measure, with the statistic, degrees of freedom, p-value,
Cohen's d and the 95% confidence interval of the mean difference (a - b).
"""

from typing import NamedTuple

import numpy as np
from scipy import stats


class Comparison(NamedTuple):
    """Result of :func:`compare` (a - b)."""

    test: str
    statistic: float
    df: float
    p_value: float
    effect_size: float
    ci_low: float
    ci_high: float
    mean_a: float
    mean_b: float


def compare(a, b, paired: bool, alternative: str = "two-sided") -> Comparison:
    """t-test of ``a`` against ``b``.

    Args:
      a, b: per-participant values (paired: same participants, same order).
      paired: paired (``ttest_rel``) or unpaired Student (``ttest_ind``) test.
      alternative: "two-sided", "less" (a < b) or "greater" (a > b).

    Returns:
      :class:`Comparison`; ``effect_size`` is Cohen's d (paired: mean of the
      differences over their SD; unpaired: over the pooled SD).
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if paired:
        keep = np.isfinite(a) & np.isfinite(b)
        a, b = a[keep], b[keep]
    else:
        a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    tails = "two-tailed" if alternative == "two-sided" else "one-tailed"
    if min(len(a), len(b)) < 2:
        nan = float("nan")
        return Comparison(f"{'paired' if paired else 'unpaired'} t-test, {tails}", nan, nan, nan,
                          nan, nan, nan, float(np.mean(a)) if len(a) else nan,
                          float(np.mean(b)) if len(b) else nan)
    if paired:
        res = stats.ttest_rel(a, b, alternative=alternative)
        d = a - b
        sd = d.std(ddof=1)
        effect = d.mean() / sd if sd > 0 else np.nan
        ci = stats.t.interval(0.95, len(d) - 1, loc=d.mean(), scale=sd / np.sqrt(len(d)))
        name = "paired t-test"
    else:
        res = stats.ttest_ind(a, b, alternative=alternative)
        na, nb = len(a), len(b)
        pooled = np.sqrt(((na - 1) * a.var(ddof=1) + (nb - 1) * b.var(ddof=1)) / (na + nb - 2))
        diff = a.mean() - b.mean()
        effect = diff / pooled if pooled > 0 else np.nan
        se = pooled * np.sqrt(1 / na + 1 / nb)
        ci = stats.t.interval(0.95, na + nb - 2, loc=diff, scale=se)
        name = "unpaired t-test"
    return Comparison(f"{name}, {tails}", float(res.statistic), float(res.df), float(res.pvalue),
                      float(effect), float(ci[0]), float(ci[1]), float(a.mean()), float(b.mean()))


def direction(c: Comparison, alpha: float = 0.05) -> str:
    """What was found: "a < b", "a > b", "no significant difference" (p >= alpha), or
    "insufficient data" (fewer than 2 values in a group)."""
    if not np.isfinite(c.p_value):
        return "insufficient data"
    if not c.p_value < alpha:
        return "no significant difference"
    return "a < b" if c.mean_a < c.mean_b else "a > b"
