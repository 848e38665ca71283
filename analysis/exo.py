"""Exoskeleton experiments beyond the release: broad experience with a metronome (Fig. 4e)
and device delay (Supp. Fig. 7). Summaries, sweeps and the figures of docs/beyond/exo.md.

``python -m locad_jax.analysis.exo figures OUTDIR`` writes ``exo-metronome.png`` and
``exo-delay.png`` and prints their numbers (``delay OUTDIR``: the delay figure only).
"""

import sys

import numpy as np

from locad_jax.model import constants as C
from locad_jax.workflows import experiments as ex
from locad_jax.workflows import runner

#: Paper Fig. 4e colours: baseline blue, exoskeleton red, metronome (with exo) green.
COLORS = {"baseline": "tab:blue", "ramp": "tab:blue", "adaptation": "tab:red",
          "broad-experience": "tab:green", "re-exposure": "tab:red"}


def table(name, participants=8, seed=0, **settings):
    """Run an experiment (``settings`` override its own) and return its table with a
    ``step_frequency`` column (steps per time unit sqrt(L/g))."""
    e = ex.get(name)
    if settings:
        e = e._replace(settings={**e.settings, **settings})
    df = runner.run(e, participants, seed, None).table(e.protocol)
    df["step_frequency"] = 2.0 * C.time_unit(e.protocol.leg_length) / df.stride_period
    return df


def windows(df, phase, col, early=(50, 150), late=100):
    """Per-participant means of ``col`` over a phase's early window (strides ``early``
    into it) and its last ``late`` strides: (early, late) Series."""
    g = df[df.phase == phase]
    s = np.sort(g.stride.unique())
    e = g[g.stride.isin(s[early[0]:early[1]])].groupby("participant")[col].mean()
    lt = g[g.stride.isin(s[-late:])].groupby("participant")[col].mean()
    return e, lt


def change(df, phase, col):
    """Median over participants of late minus early window of a phase."""
    e, lt = windows(df, phase, col)
    return float((lt - e).median())


def metronome_numbers(df):
    """The Fig. 4e numbers: first-exposure change, re-exposure minus end of first exposure."""
    out = {}
    for col in ("step_frequency", "energy_rate"):
        out[f"first_exposure_{col}"] = change(df, "adaptation", col)
        _, end1 = windows(df, "adaptation", col)
        _, end2 = windows(df, "re-exposure", col)
        e2, _ = windows(df, "re-exposure", col, early=(0, 50))
        out[f"after_experience_{col}"] = float((end2 - end1).median())
        out[f"re_exposure_start_{col}"] = float((e2 - end1).median())
    return out


def _median(ax, df, col, colors=COLORS, ls="-", label=None):
    m = df.groupby("stride").agg(v=(col, "median"), phase=("phase", "first"))
    first = True
    for ph, g in m.groupby((m.phase != m.phase.shift()).cumsum()):
        ax.plot(g.index, g.v, color=colors.get(g.phase.iloc[0], "k"), ls=ls, lw=1,
                label=label if first else None)
        first = False


def figure_metronome(runs, path, target=0.65):
    """``runs``: {title: table} of the metronome experiments (the first: high noise)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(runs)
    fig, axes = plt.subplots(2, n + 1, figsize=(4 * (n + 1), 6))
    for j, (title, df) in enumerate(runs.items()):
        _median(axes[0, j], df, "step_frequency")
        axes[0, j].axhline(target, color="0.5", lw=0.5, ls=":")
        axes[0, j].set_title(title, fontsize=9)
        axes[0, j].set_ylabel("step frequency (1/time unit)")
        _median(axes[1, j], df, "energy_rate")
        axes[1, j].set_ylabel("energy rate (non-dim)")
        axes[1, j].set_xlabel("stride")
    # Energy landscape as experienced: broad experience (green) against baseline (blue).
    ax = axes[0, n]
    first = next(iter(runs.values()))
    for ph, c in (("baseline", "tab:blue"), ("broad-experience", "tab:green"),
                  ("adaptation", "tab:red")):
        g = first[first.phase == ph]
        ax.plot(g.step_frequency, g.energy_rate, ".", ms=1, color=c, label=ph)
    ax.axvline(target, color="0.5", lw=0.5, ls=":")
    ax.set_xlabel("step frequency (1/time unit)")
    ax.set_ylabel("energy rate")
    ax.set_title("energy vs step frequency (" + next(iter(runs)) + ")", fontsize=8)
    ax.legend(fontsize=7, markerscale=8)
    ax = axes[1, n]
    labels = ("first exposure\n(late - early)", "re-exposure end\n- first exposure end")
    w = 0.8 / n
    for k, (title, df) in enumerate(runs.items()):
        nums = metronome_numbers(df)
        ax.bar(np.arange(2) + w * k, [nums["first_exposure_step_frequency"],
                                      nums["after_experience_step_frequency"]],
               width=0.95 * w, color=f"C{k}", label=title)
    ax.set_xticks(np.arange(2) + 0.4 - w / 2, labels, fontsize=7)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_ylabel("change in step frequency (medians)")
    ax.legend(fontsize=6)
    fig.suptitle("exo-metronome (paper Fig. 4e): step-frequency-dependent assistance peaked at "
                 f"{target} (dotted); blue baseline, red exo on, green metronome + exo; medians "
                 f"of {first.participant.nunique()} participants", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def figure_delay(runs, path):
    """``runs``: {delay (steps): table}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    styles = ["-", "--", ":", "-."]
    shown = [d for d in sorted(runs) if d in (0.0, 1.0, 2.0, 3.0)]
    for k, d in enumerate(shown):
        for ax, col in zip(axes[:2], ("step_frequency", "energy_rate")):
            _median(ax, runs[d], col, ls=styles[k % 4], label=f"delay {d:g} steps")
    axes[0].set_ylabel("step frequency (1/time unit)")
    axes[1].set_ylabel("energy rate (non-dim)")
    for ax in axes[:2]:
        ax.set_xlabel("stride")
    axes[0].legend(fontsize=7)
    ds = sorted(runs)
    axes[2].plot(ds, [change(runs[d], "adaptation", "step_frequency") for d in ds], "o-",
                 color="tab:red")
    axes[2].set_xlabel("delay (steps)")
    axes[2].set_ylabel("step-frequency change over exo on\n(last 100 - strides 50-150)")
    axes[2].axhline(0, color="k", lw=0.5)
    fig.suptitle("exo-delay (Supp. Fig. 7): frequency-dependent assistance from the current or "
                 "an earlier step; no sensory noise; blue baseline, red exo on", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv):
    cmd = argv[0] if argv else "figures"
    out = argv[1] if len(argv) > 1 else "docs/beyond"
    if cmd == "figures":
        runs = {"high noise, sweep up first": table("exo-metronome"),
                "high noise, sweep down first": table("exo-metronome-down-first"),
                "low noise": table("exo-metronome-low-noise")}
        for name, df in runs.items():
            print(name, metronome_numbers(df), flush=True)
        figure_metronome(runs, f"{out}/exo-metronome.png")
    if cmd in ("figures", "delay"):
        runs = {d: table("exo-delay-none", **{"exo_freq.delay": d})
                for d in (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)}
        for d, df in runs.items():
            print("delay", d, {c: change(df, "adaptation", c)
                               for c in ("step_frequency", "energy_rate")}, flush=True)
        figure_delay(runs, f"{out}/exo-delay.png")


if __name__ == "__main__":
    main(sys.argv[1:])
