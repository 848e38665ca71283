"""The paper's Supplementary Table 1 as a report: group comparisons of simulated participants.

Each comparison names two groups (an experiment and a phase), a
per-participant measure, the test (paired or unpaired, one- or two-tailed)
and the direction the paper reports. :func:`run_report` simulates every
experiment needed once, computes the measures, runs the tests and writes
``table_s1.csv``, ``report.md`` and box plots.
"""

import os
import time
from typing import Callable, NamedTuple

import numpy as np
import pandas as pd

from locad_jax.workflows import experiments as ex
from locad_jax.workflows import runner
from locad_jax.workflows import writing

from . import measures as am
from .stats import compare, direction

SLA = "step_length_asymmetry"


class Measure(NamedTuple):
    """A per-participant measure of one experiment's table, in one phase."""

    experiment: str
    label: str
    fn: Callable   # table -> (P,) values
    phase: str
    unit: str = "non-dim"

    @property
    def group(self) -> str:
        """The group's name: condition (experiment) and phase."""
        return f"{self.experiment}, {self.phase}"


def transient(exp, phase, label=None):
    return Measure(exp, label or f"initial SLA magnitude in {phase}",
                   lambda df: np.abs(am.initial_transient(am.phase_matrix(df, phase, SLA)[0])),
                   phase)


def early(exp, phase):
    return Measure(exp, f"early change of SLA in {phase}",
                   lambda df: am.early_change(am.phase_matrix(df, phase, SLA)[0]), phase)


def tau(exp, phase, skip=5):
    return Measure(exp, f"time constant in {phase}",
                   lambda df: am.time_constant(am.phase_matrix(df, phase, SLA)[0], skip=skip),
                   phase, "strides")


def plateau(exp, phase):
    return Measure(exp, f"final SLA in {phase}",
                   lambda df: am.plateau(am.phase_matrix(df, phase, SLA)[0]), phase)


def after_effect(exp, post="post-adaptation", base="baseline"):
    return Measure(exp, "after-effect (SLA, first 8 strides tied)",
                   lambda df: am.after_effect(am.phase_matrix(df, post, SLA)[0],
                                              am.phase_matrix(df, base, SLA)[0]), post)


class Row(NamedTuple):
    """One comparison of Supplementary Table 1 (a versus b)."""

    comparison: str
    figure: str
    a: Measure
    b: Measure
    paired: bool
    alternative: str
    paper_direction: str   # "a < b", "a > b" or "no significant difference"


ROWS = [
    Row("savings: re-adaptation faster", "Fig. 5", tau("savings", "adaptation 2"),
        tau("savings", "adaptation 1"), True, "less", "a < b"),
    Row("savings: smaller initial transient", "Fig. 5", transient("savings", "adaptation 2"),
        transient("savings", "adaptation 1"), True, "less", "a < b"),
    Row("interference with washout: initial response of final A", "Fig. 6a",
        transient("interference-tatbta", "A3"), transient("interference-tatata", "A3"),
        False, "two-sided", "no significant difference"),
    Row("interference with washout: early change of final A", "Fig. 6a",
        early("interference-tatbta", "A3"), early("interference-tatata", "A3"),
        False, "two-sided", "no significant difference"),
    Row("counter-perturbation: larger initial asymmetry of A after B", "Fig. 6b",
        transient("counter-perturbation-tba", "A"), transient("counter-perturbation-ta", "A"),
        False, "greater", "a > b"),
    Row("counter-perturbation: time constant of A", "Fig. 6b",
        tau("counter-perturbation-tba", "A"), tau("counter-perturbation-ta", "A"),
        False, "two-sided", "no significant difference"),
    Row("belt noise: smaller after-effect after noisy adaptation", "Fig. 7a",
        after_effect("abrupt-noisy"), after_effect("abrupt-no-noise"), False, "less", "a < b"),
    Row("gradual noisy vs gradual: larger after-effect", "Fig. 7b",
        after_effect("gelsy-gradual-noisy"), after_effect("gelsy-gradual"), False, "greater",
        "a > b"),
    Row("abrupt vs gradual (no noise): larger after-effect", "Fig. 7b",
        after_effect("gelsy-abrupt"), after_effect("gelsy-gradual"), False, "greater", "a > b"),
    Row("generalization: B adapts faster after A than alone", "Supp. Fig. 6a",
        tau("generalization-awb", "B"), tau("generalization-b", "B"), False, "less", "a < b"),
    Row("generalization: B after A faster than B after B", "Supp. Fig. 6a",
        tau("generalization-awb", "B"), tau("generalization-bwb", "B2"), False, "less", "a < b"),
    Row("perturbation size: larger initial transient for the larger split", "Supp. Fig. 6b",
        transient("leech-large", "adaptation 1"), transient("leech-small", "adaptation 1"),
        False, "greater", "a > b"),
    Row("perturbation size: more positive final asymmetry for the larger split", "Supp. Fig. 6b",
        plateau("leech-large", "adaptation 1"), plateau("leech-small", "adaptation 1"),
        False, "greater", "a > b"),
    Row("perturbation duration: smaller savings (slower re-adaptation) after a shorter "
        "exposure", "Supp. Fig. 5", tau("roemmich-short-abrupt", "readaptation"),
        tau("roemmich-abrupt", "readaptation"), False, "greater", "a > b"),
]

COLUMNS = ["comparison", "figure", "measure", "group_a", "group_b", "n_a", "n_b", "mean_a",
           "mean_b", "test", "statistic", "df", "p_value", "effect_size", "ci_low", "ci_high",
           "paper_direction", "found_direction", "agrees"]


def _vary_tag(vary) -> str:
    if not vary:
        return ""
    import hashlib

    from locad_jax.workflows.variability import describe

    return "-v" + hashlib.sha256(describe(vary).encode()).hexdigest()[:8]


def simulate_groups(names, participants: int, seed: int, progress: bool = False,
                    cache: str | None = None, n_strides: int | None = None,
                    vary: dict | None = None) -> dict:
    """Per-stride tables of each experiment in ``names`` (``participants`` each).

    With ``cache`` (a folder), each group's table is kept there as Parquet and
    reused by a later call with the same participants, seed and ``vary``, so
    an interrupted report resumes. ``vary`` (``{name: Dist}``) draws those
    parameters per participant in every group (a learning-rate distribution
    replaces the interference groups' spread).
    """
    out = {}
    for name in names:
        tag = (f"{name}-p{participants}-s{seed}" + (f"-n{n_strides}" if n_strides else "")
               + _vary_tag(vary))
        path = None if cache is None else os.path.join(cache, f"{tag}.parquet")
        if path and os.path.exists(path):
            out[name] = pd.read_parquet(path)
            continue
        e = ex.get(name).with_vary(vary or {})
        r = runner.run(e, participants, seed, n_strides=n_strides, progress=progress)
        out[name] = r.table(e.protocol)
        if path:
            writing.write_parquet(out[name], path)
    return out


def table_s1(tables: dict, rows=ROWS) -> pd.DataFrame:
    """The comparisons on simulated tables: one row per comparison (COLUMNS)."""
    recs, values = [], {}
    for row in rows:
        a, b = row.a.fn(tables[row.a.experiment]), row.b.fn(tables[row.b.experiment])
        c = compare(a, b, row.paired, row.alternative)
        found = direction(c)
        values[row.comparison] = (a, b)
        recs.append({
            "comparison": row.comparison, "figure": row.figure,
            "measure": f"{row.a.label} ({row.a.unit})", "group_a": row.a.group,
            "group_b": row.b.group + ("" if row.a.label.replace(row.a.phase, "")
                                      == row.b.label.replace(row.b.phase, "")
                                      else f" ({row.b.label})"),
            "n_a": int(np.isfinite(a).sum()), "n_b": int(np.isfinite(b).sum()),
            "mean_a": c.mean_a, "mean_b": c.mean_b, "test": c.test, "statistic": c.statistic,
            "df": c.df, "p_value": c.p_value, "effect_size": c.effect_size,
            "ci_low": c.ci_low, "ci_high": c.ci_high, "paper_direction": row.paper_direction,
            "found_direction": found, "agrees": found == row.paper_direction,
        })
    return pd.DataFrame(recs, columns=COLUMNS), values


def box_plots(values: dict, table: pd.DataFrame, path: str):
    """One panel per comparison: the two groups' values (boxes and points), titled with
    the whole comparison, groups named by condition and phase, the measure and unit on
    the y axis."""
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(values)
    cols = 4
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.0 * rows), squeeze=False)
    for ax, (name, (a, b)), (_, r) in zip(axes.flat, values.items(), table.iterrows()):
        data = [np.asarray(a)[np.isfinite(a)], np.asarray(b)[np.isfinite(b)]]
        ax.boxplot(data, widths=0.5)
        for j, d in enumerate(data):
            ax.plot(np.full(len(d), j + 1) + np.linspace(-0.08, 0.08, len(d)), d, "o",
                    color="C3", alpha=0.5, ms=3)
        groups = [r.group_a, r.group_b.split(" (")[0]]
        ax.set_xticks([1, 2], [textwrap.fill(f"{k}: {g}", 24) for k, g in zip("ab", groups)],
                      fontsize=7)
        ax.set_ylabel(textwrap.fill(r.measure, 34), fontsize=7)
        ax.set_title(textwrap.fill(f"{name} ({r.figure})", 44) + f"\n{r.test}, p={r.p_value:.3g}"
                     f"; paper: {r.paper_direction}", fontsize=7)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.tight_layout()
    writing.save_figure(fig, path)
    plt.close(fig)


def variability_text(vary) -> str:
    """What varies between participants in the report's groups."""
    from locad_jax.workflows.variability import describe

    if not vary:
        return ("release settings (per-participant learning-rate spread of 25% in the "
                "interference groups)")
    spread = ("" if "learning_rate" in vary else
              "; the interference groups keep their 25% learning-rate spread")
    return (f"release settings with per-participant variability in every group: "
            f"{describe(vary)} (`--vary`; log-normal: mean at the nominal value"
            + (", replacing the interference groups' 25% learning-rate spread" if
               "learning_rate" in vary else "") + f"){spread}")


def markdown(table: pd.DataFrame, participants: int, seed: int, wall: float,
             vary: dict | None = None) -> str:
    lines = [
        "# Supplementary Table 1, simulated", "",
        f"{participants} simulated participants per group, seed {seed}, "
        f"{variability_text(vary)}; "
        f"this call simulated for {wall:.0f} s (groups already in groups/ are reused). Step length asymmetry (SLA) is eq. 9, relative to the "
        "fast belt. a and b are the two groups; a test's direction is about a - b.", "",
        f"Directions agreeing with the paper: {int(table.agrees.sum())} of {len(table)}.", "",
        "| comparison | figure | measure | test | t (df) | p | d | 95% CI of a - b | paper | found |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for _, r in table.iterrows():
        mark = "" if r.agrees else " **(differs)**"
        lines.append(
            f"| {r.comparison} | {r.figure} | {r.measure} | {r.test} | {r.statistic:.2f} "
            f"({r.df:.0f}) | {r.p_value:.3g} | {r.effect_size:.2f} | "
            f"[{r.ci_low:.3g}, {r.ci_high:.3g}] | {r.paper_direction} | {r.found_direction}{mark} |")
    lines += ["", "Groups: " + "; ".join(f"{r.comparison}: a = {r.group_a}, b = {r.group_b}"
                                         for _, r in table.iterrows()), "",
              "![comparisons](comparisons.png)", ""]
    return "\n".join(lines)


def run_report(out: str, participants: int = 16, seed: int = 0, progress: bool = False,
               rows=ROWS, n_strides: int | None = None, vary: dict | None = None) -> pd.DataFrame:
    """Simulate the groups and write ``table_s1.csv``, ``report.md``, ``comparisons.png``.

    Each group's per-stride table is kept in ``out/groups/`` so that an
    interrupted report resumes; ``n_strides`` shortens every run (tests).
    """
    if participants < 3:
        raise ValueError(f"participants={participants}: a t-test needs at least 3 per group")
    names = list(dict.fromkeys([r.a.experiment for r in rows] + [r.b.experiment for r in rows]))
    t0 = time.perf_counter()
    if vary:
        from locad_jax.workflows.experiments import validate_vary

        for name in names:
            validate_vary(ex.get(name).with_vary(vary))
    tables = simulate_groups(names, participants, seed, progress, os.path.join(out, "groups"),
                             n_strides, vary)
    wall = time.perf_counter() - t0
    table, values = table_s1(tables, rows)
    os.makedirs(out, exist_ok=True)
    writing.write_csv(table, os.path.join(out, "table_s1.csv"))
    box_plots(values, table, os.path.join(out, "comparisons.png"))
    writing.write_text(markdown(table, participants, seed, wall, vary),
                       os.path.join(out, "report.md"))
    return table
