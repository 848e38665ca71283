"""Exoskeleton experiments beyond the release: broad experience with a metronome (Fig. 4e)
and device delay (Supp. Fig. 7). Summaries, sweeps and the figures of docs/beyond/exo.md.

``python -m locad_jax.analysis.exo figures OUTDIR`` writes ``exo-metronome.png`` and
``exo-delay.png`` and prints their numbers (``delay OUTDIR``: the delay sweep and figure
only; ``noise``: the Fig. 4e noise sweep, :func:`noise_sweep`; ``credit``: the split of the learner's credit at each delay, :func:`credit_split`).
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


#: Seeds of the sweeps (docs/beyond/exo.md).
SEEDS = (0, 1, 2)
#: Additive sensory noise levels of the Fig. 4e noise sweep, down to the release's lowest
#: Fig. 4d level (0.001) and below it to the release's default (0: multiplicative 1e-4
#: only, the low-noise walker), and the release's Fig. 4d form of its lowest level
#: (``"4d-0.001"``: multiplicative and additive 0.001).
NOISE_LEVELS = (0.01, 0.005, 0.003, 0.002, 0.001, "4d-0.001", 0.0003, 0.0001, 0.0)
#: Metronome sweep directions: ``metronome.depth`` sign (up first ends coming up from the
#: low, costlier frequencies; down first ends coming down from the cheaper high ones).
DIRECTIONS = {"up first": 0.1, "down first": -0.1}


def noise_settings(level):
    """Sensory-noise parameters of a :data:`NOISE_LEVELS` entry."""
    if level == "4d-0.001":
        return {"energy_noise_mult": 0.001, "energy_noise_add": 0.001}
    return {"energy_noise_add": float(level)}


def noise_sweep(levels=NOISE_LEVELS, seeds=SEEDS, participants=8):
    """Fig. 4e over sensory noise: first exposure, after experience and a memory lesion.

    For each noise level, sweep direction, memory (intact; ``"lesion"``: memory_rate 0,
    no use of memory) and seed, the medians over participants of: ``first`` the change
    of step frequency over first exposure (:func:`change`), ``after`` the end of
    re-exposure minus the end of first exposure, ``re_exposure`` the change over
    re-exposure, and ``after_energy`` the energy rate's change like ``after``.
    """
    import pandas as pd

    rows = []
    for level in levels:
        for direction, depth in DIRECTIONS.items():
            for memory, mem in (("intact", {}), ("lesion", {"memory_rate": 0.0})):
                for seed in seeds:
                    df = table("exo-metronome", participants, seed, **noise_settings(level),
                               **{"metronome.depth": depth}, **mem)
                    n = metronome_numbers(df)
                    rows.append({"noise": str(level), "direction": direction, "memory": memory,
                                 "seed": seed, "first": n["first_exposure_step_frequency"],
                                 "after": n["after_experience_step_frequency"],
                                 "re_exposure": change(df, "re-exposure", "step_frequency"),
                                 "after_energy": n["after_experience_energy_rate"]})
                    print(rows[-1], flush=True)
    return pd.DataFrame(rows)


#: Delays (steps) of the Supp. Fig. 7 sweep (docs/beyond/exo.md).
DELAYS = (0.0, 1.0, 1.5, 2.0, 3.0, 4.0)
#: ``exo_freq.sense`` values: what the device reads.
SENSES = {"duration": 1.0, "length": 0.0}


def delay_sweep(delays=DELAYS, seeds=SEEDS, senses=SENSES, participants=8):
    """Learning over the exo phase of ``exo-delay-none`` at each delay, device and seed.

    Returns (rows, runs): rows a DataFrame (sense, delay, seed, step_frequency,
    energy_rate: medians of the per-participant changes, last 100 strides minus strides
    50-150 of the phase); runs {(sense, delay): table} of the first seed, for the figure.
    """
    import pandas as pd

    rows, runs = [], {}
    for sense, value in senses.items():
        for d in delays:
            for seed in seeds:
                df = table("exo-delay-none", participants, seed,
                           **{"exo_freq.delay": d, "exo_freq.sense": value})
                rows.append({"sense": sense, "delay": d, "seed": seed,
                             **{c: change(df, "adaptation", c)
                                for c in ("step_frequency", "energy_rate")}})
                print(rows[-1], flush=True)
                if seed == seeds[0]:
                    runs[sense, d] = df
    return pd.DataFrame(rows), runs


def credit_split(delays=DELAYS, participants=4, seed=0, window=30, span=(250, 1400)):
    """Where the learner's credit for the delayed assistance comes from (duration device).

    Refits the learner's two models over each ``window`` of strides (every 10th
    window in strides ``span`` of ``exo-delay-none``) with the learner's own least
    squares (eqs. 5-7, :func:`locad_jax.model.components.learner.least_squares`), and splits its descent direction ``-g = -(G + F (I-A)^-1 B)`` into
    the direct part ``-G`` (the stride's own cost against its own controller) and
    the state path ``-F (I-A)^-1 B`` (the cost against the mid-stance state, times
    the state's steady response to the controller). Each is projected on the unit
    direction ``u`` along which the undelayed learner's controller moves. Returns
    a DataFrame (delay, learner, direct, state_path; ``delay`` NaN: the device
    off), means over windows and participants; ``learner`` is the run's own
    recorded gradient along ``u``, which the two parts should add up to.
    """
    import pandas as pd

    def records(**settings):
        e = ex.get("exo-delay-none")
        e = e._replace(settings={**e.settings, "exo_freq.sense": 1.0, **settings})
        r = runner.run(e, participants, seed, None,
                       record=("state", "p_try", "J", "p_good", "grad"))
        return {k: np.asarray(v) for k, v in r.records.items()}

    import jax
    import jax.numpy as jnp

    from locad_jax.model.components import learner

    @jax.jit
    def parts(Z, Y):
        """(G, F (I-A)^-1 B) of the learner's own fit of [x_next | J] on [x | p]."""
        beta, _, _ = learner.least_squares(Z, Y)
        A, B, F, G = beta[:4, :4].T, beta[4:, :4].T, beta[:4, 4], beta[4:, 4]
        return G, learner.asymptotic_gradient(A, B, F, G, True) - G

    def split(rec, u):
        direct, path = [], []
        for j in range(rec["J"].shape[0]):
            x, p, J = rec["state"][j, :, 1:], rec["p_try"][j], rec["J"][j]
            for i in range(span[0], span[1], 10):
                rows = slice(i - window, i)
                Z = np.column_stack([x[rows], p[rows]])
                Y = np.column_stack([x[i - window + 1:i + 1], J[rows]])
                G, through_state = (np.asarray(a) for a in parts(jnp.asarray(Z), jnp.asarray(Y)))
                direct.append(-G @ u)
                path.append(-through_state @ u)
        return float(np.mean(direct)), float(np.mean(path))

    runs = {d: records(**{"exo_freq.delay": d}) for d in delays}
    runs[float("nan")] = records(**{"exo_freq.magnitude": 0.0})
    base = runs[delays[0]]["p_good"]
    u = (base[:, span[1]] - base[:, span[0]]).mean(axis=0)
    u /= np.linalg.norm(u)
    rows = []
    for d, rec in runs.items():
        recorded = float(-(rec["grad"][:, span[0]:span[1]] @ u).mean())
        rows.append({"delay": d, "learner": recorded, **dict(zip(("direct", "state_path"),
                                                                  split(rec, u)))})
    return pd.DataFrame(rows)


def figure_delay(rows, runs, path):
    """Supp. Fig. 7: ``rows`` and ``runs`` of :func:`delay_sweep`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    styles = ["-", "--", ":", "-."]
    shown = [d for d in sorted({d for _, d in runs}) if d in (0.0, 1.0, 2.0, 3.0)]
    for k, d in enumerate(shown):
        for ax, col in zip(axes[:2], ("step_frequency", "energy_rate")):
            _median(ax, runs["duration", d], col, ls=styles[k % 4], label=f"delay {d:g} steps")
    axes[0].set_ylabel("step frequency (1/time unit)")
    axes[1].set_ylabel("energy rate (non-dim)")
    for ax in axes[:2]:
        ax.set_xlabel("stride")
        ax.set_title("device times earlier steps (sense = 1)", fontsize=8)
    axes[0].legend(fontsize=7)
    for sense, marker in (("duration", "o-"), ("length", "s--")):
        g = rows[rows.sense == sense].groupby("delay").step_frequency
        axes[2].errorbar(g.mean().index, g.mean(), yerr=[g.mean() - g.min(), g.max() - g.mean()],
                         fmt=marker, ms=4, capsize=2, label=f"senses step {sense}")
    axes[2].legend(fontsize=7)
    axes[2].set_xlabel("delay (steps)")
    axes[2].set_ylabel("step-frequency change over exo on\n(last 100 - strides 50-150)")
    axes[2].set_title(f"mean and range over seeds {', '.join(map(str, sorted(rows.seed.unique())))}",
                      fontsize=8)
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
        rows, runs = delay_sweep()
        print(rows.pivot_table(index="delay", columns="sense",
                               values=["step_frequency", "energy_rate"],
                               aggfunc=["mean", "min", "max"]).to_string(), flush=True)
        figure_delay(rows, runs, f"{out}/exo-delay.png")
    if cmd == "noise":
        levels = [float(x) if x[0].isdigit() else x for x in argv[2:]] or NOISE_LEVELS
        rows = noise_sweep(levels)
        print(rows.groupby(["noise", "direction", "memory"], sort=False)[
            ["first", "after", "re_exposure", "after_energy"]].agg(["mean", "min", "max"])
            .to_string(), flush=True)
    if cmd in ("figures", "credit"):
        print(credit_split().to_string(), flush=True)

if __name__ == "__main__":
    main(sys.argv[1:])
