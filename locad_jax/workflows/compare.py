"""``locad compare PROTOCOL``: one protocol under each theory, one table and one figure.

The library behind the command: runs an experiment (any registered one or a
TOML file) under each theory of :data:`locad_jax.workflows.theories.THEORIES` for the
same population (same seed, same participants), and measures each run the
way the paper's Figs. 8-9 argue: does the theory adapt the step length
asymmetry (initial transient, final asymmetry, time constant), leave an
after-effect, and reduce energy (change and monotonicity)?

The protocol's stretches (:func:`stretches`): consecutive phases at the same
belt speeds form one stretch (a phase split at unchanged speeds, as the
explicit-feedback protocols do, stays one stretch); the first stretch is
the baseline, the **perturbation** is the second and the **post** stretch
the third (absent: the after-effect is NaN). Strides belong to a stretch by
their start time; ramps between stretches belong to none. Every measure is
one value per participant (the definitions of :mod:`locad_jax.analysis.measures`),
and the table gives the population median over participants who did not
fall (see :data:`COLUMNS`).
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

from ..analysis import measures as am
from ..model import constants as C
from . import runner, theories as th, writing
from .summary import (IMPLAUSIBLE_ASYMMETRY, IMPLAUSIBLE_ENERGY, IMPLAUSIBLE_WINDOW,
                      implausible_gait)

SLA = "step_length_asymmetry"
ENERGY = "energy_rate"
#: Blocks of the perturbation over which the energy's monotonicity is counted.
ENERGY_BLOCKS = 10
#: Strides of the perturbation left out of the energy measures: the stabilizing
#: controller's mechanical transient after the belts change (an energy peak that
#: settles within ~30 strides), which is not adaptation.
ENERGY_SKIP = 30
#: Strides of the early energy level, after ENERGY_SKIP.
ENERGY_EARLY = 50

#: ``{column: (unit, definition)}`` of ``compare.csv``.
COLUMNS = {
    "theory": ("-", "theory name (locad_jax.workflows.theories.THEORIES)"),
    "description": ("-", "the theory in one line: what it changes"),
    "participants": ("-", "participants simulated (the same seed and participants for every "
                          "theory)"),
    "falls": ("-", "participants who fell; the measures are medians over the others"),
    "implausible": ("-", "participants who end outside human gait (over their last "
                         f"{IMPLAUSIBLE_WINDOW} strides |step length asymmetry| > "
                         f"{IMPLAUSIBLE_ASYMMETRY:g} or energy rate > {IMPLAUSIBLE_ENERGY:g}x "
                         "their first strides'; locad_jax.workflows.summary.implausible_gait): "
                         "the model's state, not a walk a person would take"),
    "initial_transient": ("non-dim", "step length asymmetry (eq. 9, relative to the fast belt), "
                                     "mean of the first 5 strides of the perturbation"),
    "final_asymmetry": ("non-dim", "step length asymmetry, mean of the last 50 strides of the "
                                   "perturbation"),
    "after_effect": ("non-dim", "step length asymmetry, mean of the first 8 strides of the post "
                                "stretch minus the baseline (mean of the last 50 baseline "
                                "strides); NaN without a post stretch"),
    "energy_change": ("non-dim (M g^1.5 L^0.5)", "energy_rate (the stride's metabolic rate), "
                      "mean of the last 50 strides of the perturbation minus the early level, "
                      f"the mean of its strides {ENERGY_SKIP}..{ENERGY_SKIP + ENERGY_EARLY - 1} "
                      f"(0-based; the first {ENERGY_SKIP} are the controller's mechanical "
                      "transient); negative: energy fell"),
    "energy_change_percent": ("%", "energy_change as a percentage of the early level"),
    "energy_monotonicity": ("fraction", f"the perturbation after its first {ENERGY_SKIP} "
                            f"strides cut into {ENERGY_BLOCKS} blocks of equal stride counts: "
                            "fraction of the successive differences of the block means of "
                            "energy_rate that are negative (1: energy falls monotonically, 0: it "
                            "rises monotonically)"),
    "time_constant": ("strides", "time constant of a single-exponential fit to the step length "
                                 "asymmetry over the perturbation after its first 5 strides "
                                 "(locad_jax.analysis.measures.time_constant); NaN when not "
                                 "identifiable (longer than 10 times the fitted span)"),
}


class Stretch(NamedTuple):
    """Consecutive phases at the same speeds: label(s) and non-dimensional span."""

    label: str
    t_start: float
    t_end: float


def stretches(protocol) -> list:
    """The protocol's stretches of unchanged belt speeds, in order (see the module)."""
    bounds = protocol.phase_bounds()
    out, speeds = [], None
    for ph, (label, a, b) in zip(protocol.phases, bounds):
        v = (ph.v1, ph.v2)
        if out and v == speeds and ph.seconds > 0:
            out[-1] = out[-1]._replace(t_end=b)
        else:
            out.append(Stretch(label, a, b))
        speeds = v
    return out


def _matrix(df, a, b, column):
    """(P, n) values of ``column`` for strides starting in [a, b) s, each row from the
    participant's own first stride there, NaN-padded; fallen strides are NaN."""
    sub = df[(df.time_s >= a) & (df.time_s < b)].sort_values(["participant", "stride"])
    parts = sorted(df.participant.unique())
    rows = [sub[sub.participant == j][column].to_numpy(np.float64) for j in parts]
    n = max([len(r) for r in rows] + [0])
    out = np.full((len(parts), n), np.nan)
    for i, r in enumerate(rows):
        out[i, :len(r)] = r
    return out


def energy_monotonicity(y, blocks: int = ENERGY_BLOCKS) -> np.ndarray:
    """Fraction of the successive differences of ``blocks`` block means that are
    negative, per row of (P, N) ``y`` (NaN-padded rows use their finite strides)."""
    out = []
    for row in np.asarray(y, np.float64):
        r = row[np.isfinite(row)]
        if len(r) < 2 * blocks:
            out.append(np.nan)
            continue
        means = np.array([c.mean() for c in np.array_split(r, blocks)])
        out.append(np.mean(np.diff(means) < 0))
    return np.asarray(out)


def measures(df, protocol) -> dict:
    """Per-participant measures of one run (``{column: (P,) array}``, see :data:`COLUMNS`).

    Raises:
      ValueError: the protocol has no perturbation (a single stretch), or the run
        ends before it (``--strides``).
    """
    st = stretches(protocol)
    if len(st) < 2:
        raise ValueError("compare: the protocol has one stretch of belt speeds only; it needs "
                         "a baseline and a perturbation (a change of belt speeds)")
    tu = C.time_unit(protocol.leg_length)
    base, pert = st[0], st[1]
    post = st[2] if len(st) > 2 else None
    walking = df.assign(**{c: np.where(df.fallen, np.nan, df[c]) for c in (SLA, ENERGY)})
    sla = _matrix(walking, pert.t_start * tu, pert.t_end * tu, SLA)
    if sla.shape[1] == 0:
        raise ValueError(f"--strides: the run ends at {df.time_s.max():.0f} s, before the "
                         f"perturbation ({pert.label!r}) starts at {pert.t_start * tu:.0f} s")
    energy = _matrix(walking, pert.t_start * tu, pert.t_end * tu, ENERGY)[:, ENERGY_SKIP:]
    e0 = am.initial_transient(energy, ENERGY_EARLY)
    de = am.plateau(energy) - e0
    out = {
        "initial_transient": am.initial_transient(sla),
        "final_asymmetry": am.plateau(sla),
        "energy_change": de,
        "energy_change_percent": 100.0 * de / e0,
        "energy_monotonicity": energy_monotonicity(energy),
        "time_constant": am.time_constant(sla, skip=5),
    }
    base_m = _matrix(walking, base.t_start * tu, base.t_end * tu, SLA)
    post_m = (None if post is None else _matrix(walking, post.t_start * tu, post.t_end * tu, SLA))
    if post_m is None or post_m.shape[1] == 0:
        out["after_effect"] = np.full(sla.shape[0], np.nan)
    else:
        out["after_effect"] = am.after_effect(post_m, base_m)
    return out


class Comparison(NamedTuple):
    """Result of :func:`run_compare`: the table (one row per theory) and each run's table."""

    table: object
    tables: dict
    wall_s: float


def run_compare(exp, names, participants: int, seed: int = 0, n_strides: int | None = None,
                progress: bool = False) -> Comparison:
    """Run ``exp`` under each theory in ``names`` for the same population.

    Returns:
      :class:`Comparison`: ``table`` (pandas, columns :data:`COLUMNS`, one row per
      theory in ``names`` order) and ``tables`` (``{theory: per-stride table}``).
    """
    import warnings

    import pandas as pd

    if not names:
        raise ValueError("--theories: give at least one theory; known: " + ", ".join(th.THEORIES))
    for name in names:
        th.get(name)
    rows, tables, wall = [], {}, 0.0
    for name in names:
        e = th.apply(exp, name)
        res = runner.run(e, participants, seed, n_strides, progress=progress)
        df = res.table(e.protocol)
        tables[name] = df
        wall += res.wall_s
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # all-NaN medians are NaN
            m = {k: float(np.nanmedian(v)) if np.isfinite(v).any() else np.nan
                 for k, v in measures(df, exp.protocol).items()}
        rows.append({"theory": name, "description": th.THEORIES[name].description,
                     "participants": participants, "falls": int(res.fallen.sum()),
                     "implausible": int(implausible_gait(df).sum()), **m})
    table = pd.DataFrame(rows)[list(COLUMNS)]
    return Comparison(table, tables, wall)


def figure(comparison: Comparison, exp, path: str) -> str:
    """One panel per theory: population median and interquartile band of the step length
    asymmetry against stride (left axis) and the median energy rate (right axis), the
    protocol's stretches shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(comparison.tables)
    n = len(names)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.1 * n + 0.9), sharex=True, squeeze=False)
    tu = C.time_unit(exp.protocol.leg_length)
    st = stretches(exp.protocol)
    for ax, name in zip(axes[:, 0], names):
        df = comparison.tables[name]
        w = df[~df.fallen]
        q = w.groupby("stride")[SLA].quantile([0.25, 0.5, 0.75]).unstack()
        ax.fill_between(q.index, q[0.25], q[0.75], color="C2", alpha=0.3, lw=0)
        ax.plot(q.index, q[0.5], color="C2", lw=1)
        ax.axhline(0, color="0.5", lw=0.5)
        ax.set_ylabel("step length\nasymmetry", fontsize=8, color="C2")
        t = w.groupby("stride").time_s.median()
        for k, s in enumerate(st[1:], 1):
            inside = t[(t >= s.t_start * tu) & (t < s.t_end * tu)]
            if len(inside) and k % 2 == 1:
                ax.axvspan(inside.index[0], inside.index[-1], color="0.9", lw=0, zorder=0)
        ax2 = ax.twinx()
        e = w.groupby("stride")[ENERGY].median()
        ax2.plot(e.index, e.to_numpy(), color="C3", lw=0.7, alpha=0.8)
        ax2.set_ylabel("energy rate\n(non-dim)", fontsize=8, color="C3")
        row = comparison.table.set_index("theory").loc[name]
        ax.set_title(f"{name}: transient {row.initial_transient:+.3f}, final "
                     f"{row.final_asymmetry:+.3f}, after-effect {row.after_effect:+.3f}, "
                     f"energy {row.energy_change_percent:+.1f}%"
                     + (f"; {row.implausible} OUTSIDE HUMAN GAIT" if row.implausible else ""),
                     fontsize=8, color="C3" if row.implausible else "k")
    axes[-1, 0].set_xlabel("stride")
    fig.suptitle(f"locad compare {exp.name}: {comparison.table.participants.iloc[0]} "
                 "participants per theory, median and interquartile range (perturbation "
                 "shaded)", fontsize=9)
    fig.tight_layout()
    writing._atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=100))
    plt.close(fig)
    return path


def columns_markdown() -> str:
    """The columns of ``compare.csv`` (docs/COMPARE.md), generated from :data:`COLUMNS`."""
    lines = ["# Columns of `compare.csv` (`locad compare PROTOCOL`)", "",
             "Generated by `python -m locad_jax.workflows.compare > docs/COMPARE.md` (a test "
             "checks it is current). One row per theory; "
             "each measure is the population median over the participants who did not fall "
             "of one value per participant. Stretches: consecutive phases at unchanged belt "
             "speeds; the baseline is the first, the perturbation the second, the post "
             "stretch the third (`locad_jax.workflows.compare.stretches`).", "",
             "| column | unit | definition |", "|---|---|---|"]
    lines += [f"| `{c}` | {u} | {d} |" for c, (u, d) in COLUMNS.items()]
    lines += ["", "## Theories", "", "| theory | description | config | settings |",
              "|---|---|---|---|"]
    for name, t in th.THEORIES.items():
        lines.append(f"| `{name}` | {t.description} | {t.config or '-'} | {t.settings or '-'} |")
    return "\n".join(lines) + "\n"


def write(comparison: Comparison, exp, out: str, meta: dict | None = None) -> list:
    """Write ``compare.csv``, ``compare.json`` (columns, theories, run) and
    ``compare-<experiment>.png`` atomically in ``out``; returns the paths."""
    csv = os.path.join(out, "compare.csv")
    writing.write_csv(comparison.table, csv)
    js = os.path.join(out, "compare.json")
    writing.write_json({**(meta or {}), "experiment": exp.name,
                        "experiment_spec": exp.to_dict(),
                        "columns": {c: {"unit": u, "description": d}
                                    for c, (u, d) in COLUMNS.items()},
                        "theories": {n: th.THEORIES[n]._asdict() for n in comparison.tables},
                        "wall_s": comparison.wall_s}, js)
    png = figure(comparison, exp, os.path.join(out, f"compare-{exp.name}.png"))
    return [csv, js, png]


if __name__ == "__main__":
    print(columns_markdown(), end="")
