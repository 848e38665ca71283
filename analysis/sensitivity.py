"""Sensitivity figures of a sweep: measures against each swept parameter.

Per grid point and participant: final step length asymmetry (last 50
strides of the perturbation), after-effect (first 8 strides of the post
stretch minus the baseline's last 50), energy reduction during the
perturbation (first minus last energy rate, as a fraction of the first) and
whether the walker fell. Baseline, perturbation and post are found by belt
speed, as ``locad compare`` finds them
(:func:`locad_jax.workflows.compare.stretches`: the first three stretches of
unchanged belt speeds); phase labels only name them.
"""

import os

import numpy as np
import pandas as pd

from locad_jax.workflows import writing

from .measures import stride_window

SLA = "step_length_asymmetry"


ROLES = ("baseline", "perturbation", "post")


def stretch_roles(df: pd.DataFrame, protocol) -> tuple:
    """``(roles, names)``: each row's stretch (:data:`ROLES`, "" for none) by its
    ``time_s``, and ``{role: the stretch's phase label}``."""
    from locad_jax.model import constants as C
    from locad_jax.workflows.compare import stretches

    tu = C.time_unit(protocol.leg_length)
    roles = pd.Series("", index=df.index, dtype=object)
    names = {}
    for role, st in zip(ROLES, stretches(protocol)):
        roles[(df.time_s >= st.t_start * tu) & (df.time_s < st.t_end * tu)] = role
        names[role] = st.label or role
    return roles, names


def point_measures(df: pd.DataFrame, protocol=None, adapt="adaptation", post="post-adaptation",
                   base="baseline") -> pd.DataFrame:
    """One row per (point, participant) with the measures above and the grid columns.

    Windows are counted in strides (any ``record_every``): final asymmetry
    over the last 50 strides of the perturbation; after-effect, the first 8
    strides of the post stretch minus the last 50 of the baseline; energy
    reduction, the first 5 against the last 50 strides of the perturbation.
    With the sweep's ``protocol`` the stretches are found by belt speed
    (:func:`stretch_roles`); without one (a table alone), by the phase labels
    ``adapt``, ``post``, ``base``.
    """
    if protocol is not None:
        df = df.assign(phase=stretch_roles(df, protocol)[0])
        base, adapt, post = ROLES
    grid = [c for c in df.columns[1:df.columns.get_loc("participant")]]
    out = []
    for (point, part), g in df.groupby(["point", "participant"], sort=True):
        g = g.sort_values("stride")
        a, p, b = (g[g.phase == adapt], g[g.phase == post], g[g.phase == base])
        e0 = stride_window(a, 5).energy_rate.mean()
        e1 = stride_window(a, 50, "last").energy_rate.mean()
        rec = {"point": point, "participant": part, **{k: g[k].iloc[0] for k in grid},
               "final_asymmetry": stride_window(a, 50, "last")[SLA].mean(),
               "after_effect": (stride_window(p, 8)[SLA].mean()
                                - stride_window(b, 50, "last")[SLA].mean()),
               "energy_reduction": (e0 - e1) / e0,
               "fallen": bool(g.fallen.any())}
        out.append(rec)
    return pd.DataFrame(out)


_MEASURES = {   # column: (axis label, what makes it undefined)
    "final_asymmetry": ("final step length asymmetry\n(last 50 strides of {adapt}, non-dim)",
                        "no {adapt} stretch"),
    "after_effect": ("after-effect, step length asymmetry\n(first 8 strides of {post} - "
                     "last 50 of {base}, non-dim)", "no {post} or {base} stretch"),
    "energy_reduction": ("energy reduction during {adapt}\n(first 5 - last 50 strides, "
                         "fraction of the first)",
                         "no {adapt} stretch"),
}


def _x_axis(ax, vals):
    """Log axis (symlog when 0 is a value) for values spanning decades; ticks at the values."""
    pos = vals[vals > 0]
    if len(pos) and pos.max() / pos.min() > 20 and vals.min() >= 0:
        if vals.min() > 0:
            ax.set_xscale("log")
            ax.set_xlim(vals.min() / 1.5, vals.max() * 1.5)
        else:
            ax.set_xscale("symlog", linthresh=pos.min())
            ax.set_xlim(-0.3 * pos.min(), vals.max() * 1.5)
    else:
        pad = 0.05 * (vals.max() - vals.min())
        ax.set_xlim(vals.min() - pad, vals.max() + pad)
    ax.set_xticks(vals, [f"{v:g}" for v in vals], rotation=45, fontsize=7)
    ax.minorticks_off()


def figures(df: pd.DataFrame, out: str, title: str = "sweep", protocol=None,
            adapt="adaptation", post="post-adaptation", base="baseline") -> list:
    """Write one PNG per swept parameter into ``out``; returns their paths.

    Medians and interquartile bands over participants of each measure (panels
    say so where a measure is undefined for the experiment's protocol) and the
    fall rate, against the parameter. Stretches as :func:`point_measures`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = {k: repr(v) for k, v in dict(adapt=adapt, post=post, base=base).items()}
    if protocol is not None:
        found = stretch_roles(df.iloc[:0], protocol)[1]
        names = {k: f"the {role} ({found[role]!r})" if role in found else f"the {role}"
                 for k, role in zip(("base", "adapt", "post"), ROLES)}
    m = point_measures(df, protocol, adapt, post, base)
    grid = [c for c in m.columns if c not in ("point", "participant", "fallen", *_MEASURES)]
    paths = []
    for x in grid:
        if m[x].nunique() < 2:
            continue
        vals = np.unique(m[x].to_numpy(float))
        fig, axes = plt.subplots(1, 4, figsize=(15, 3.8))
        for ax, (col, (label, undefined)) in zip(axes[:3], _MEASURES.items()):
            ax.set_ylabel(label.format(**names), fontsize=8)
            if m[col].isna().all():
                ax.text(0.5, 0.5, "undefined for this experiment:\n" + undefined.format(**names),
                        transform=ax.transAxes, ha="center", va="center", fontsize=8, color="0.4")
            else:
                q = m.groupby(x)[col].quantile([0.25, 0.5, 0.75]).unstack()
                ax.fill_between(q.index, q[0.25], q[0.75], alpha=0.3, lw=0)
                ax.plot(q.index, q[0.5], "o-", ms=3)
        rate = m.groupby(x)["fallen"].mean()
        axes[3].plot(rate.index, rate.values, "o-", color="C3", ms=3)
        axes[3].set_ylabel("fall rate (fraction of participants)", fontsize=8)
        axes[3].set_ylim(-0.05, 1.05)
        for ax in axes:
            ax.set_xlabel(x)
            _x_axis(ax, vals)
            ax.tick_params(axis="y", labelsize=7)
        n = m.groupby(x).size().iloc[0]
        fig.suptitle(f"{title}: measures against {x} (median and interquartile range over "
                     f"{n} participants per point; strides after a fall are left out of "
                     "the measures)", fontsize=9)
        fig.tight_layout()
        path = os.path.join(out, f"sensitivity_{x}.png")
        writing.save_figure(fig, path)
        plt.close(fig)
        paths.append(path)
    return paths
