"""True against estimated gradient: how good is the gradient the model's nervous system uses?

Along a classic split-belt adaptation, at every ``every``-th stride, the
learner's exploration-based estimate (record ``grad``: eq. 7 from its
least-squares internal model over the last 30 strides) is compared with the
exact gradient of the same quantity, the steady-state cost of the
controller at the current belt speeds (:func:`locad_jax.population.gait.true_gradient`:
autodiff through the stride at the periodic gait, implicit function
theorem), and with the exact one-stride gradient (state held at the gait).
Three sensory-noise levels (``Params.energy_noise_mult``) are simulated in
one population (common participant keys across levels).

Table columns (``gradient_quality``'s DataFrame, ``gradient_quality.csv``):

- ``participant``: participant index (0-based; the same keys at every noise level).
- ``noise_mult``: ``energy_noise_mult`` of the row (fraction).
- ``stride``: 0-based stride index; ``phase``: protocol phase at the stride's start.
- ``v1``, ``v2``: belt speeds at the stride's start (non-dimensional, sqrt(g L)).
- ``cos_steady``: cosine between the estimate and the true steady-state gradient.
- ``norm_ratio_steady``: |estimate| / |true steady-state gradient|.
- ``cos_one_stride``, ``norm_ratio_one_stride``: the same against the true one-stride gradient.
- ``norm_estimate``, ``norm_true``: |estimate| and |true steady-state gradient| (cost units
  per controller unit).
- ``J_true``: noiseless cost of a stride at the controller's periodic gait (cost units).
- ``converged``: whether the periodic gait was found (Newton from the walker's state);
  rows that did not converge have NaN comparisons.

Run: ``python -m locad_jax.analysis.gradients --out DIR [--participants N] [--every K]``
writes ``gradient_quality.csv``, ``gradient-quality.png`` and ``gradient-quality.md``.
"""

import argparse
import os
import time

import jax.numpy as jnp
import numpy as np
import pandas as pd

from locad_jax import Config, Params, participant_keys, simulate_population
from locad_jax.population import gait
from locad_jax.workflows.protocols import CLASSIC_SPLIT_BELT, phase_labels

#: Sensory-noise levels (energy_noise_mult) compared by default; the release's is 1e-4.
NOISE_LEVELS = (3e-5, 1e-4, 3e-4)
#: Strides of the classic split-belt experiment.
N_STRIDES = 3950
COLUMNS = ("participant", "noise_mult", "stride", "phase", "v1", "v2", "cos_steady",
           "norm_ratio_steady", "cos_one_stride", "norm_ratio_one_stride", "norm_estimate",
           "norm_true", "J_true", "converged")


def _cos(a, b):
    return float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))


def gradient_quality(participants: int = 4, seed: int = 0, noise_levels=NOISE_LEVELS,
                     every: int = 50, n_strides: int = N_STRIDES, protocol=CLASSIC_SPLIT_BELT,
                     params: Params = Params()) -> pd.DataFrame:
    """The table described in the module docstring (one row per participant, level, stride).

    Args:
      participants: participants per noise level (keys ``participant_keys(seed, n)``).
      noise_levels: values of ``energy_noise_mult``.
      every: evaluate every k-th stride (k >= 1); strides before the learner's window is
        full (estimate exactly 0) are left out.
      n_strides: strides simulated; protocol: belt protocol.
    """
    if not isinstance(participants, int) or participants < 1:
        raise ValueError(f"participants={participants!r}: must be an integer >= 1")
    if not isinstance(every, int) or not 1 <= every <= n_strides:
        raise ValueError(f"every={every!r}: must be an integer in [1, n_strides={n_strides}]")
    levels = np.asarray(noise_levels, dtype=np.float64)
    if levels.ndim != 1 or levels.size < 1 or np.any(levels < 0):
        raise ValueError("noise_levels: must be a non-empty list of values >= 0")
    n_lv = levels.size
    keys = participant_keys(seed, participants)
    keys = jnp.concatenate([keys] * n_lv)
    batch = params._replace(energy_noise_mult=jnp.repeat(jnp.asarray(levels), participants))
    schedule = protocol.schedule()
    config = Config(n_strides=n_strides, record=("t_start", "state", "p_good", "grad", "v_belt"),
                    record_every=every)
    res = simulate_population(keys, batch, schedule, config)
    rec = {k: np.asarray(v) for k, v in res.records.items()}
    strides = np.asarray(res.stride)[0] if np.ndim(res.stride) > 1 else np.asarray(res.stride)
    rows = []
    for row in range(keys.shape[0]):
        for j, i in enumerate(strides):
            g_est = rec["grad"][row, j]
            if not np.all(np.isfinite(g_est)) or not np.any(g_est != 0):
                continue
            v = rec["v_belt"][row, j]
            tg = gait.true_gradient(rec["p_good"][row, j], v, params,
                                    initial=rec["state"][row, j])
            ok = bool(tg.gait.converged)
            g_ss, g_one = np.asarray(tg.steady_state), np.asarray(tg.one_stride)
            rows.append({
                "participant": row % participants, "noise_mult": levels[row // participants],
                "stride": int(i), "t": rec["t_start"][row, j], "v1": v[0], "v2": v[1],
                "cos_steady": _cos(g_est, g_ss) if ok else np.nan,
                "norm_ratio_steady": (np.linalg.norm(g_est) / np.linalg.norm(g_ss)
                                      if ok else np.nan),
                "cos_one_stride": _cos(g_est, g_one) if ok else np.nan,
                "norm_ratio_one_stride": (np.linalg.norm(g_est) / np.linalg.norm(g_one)
                                          if ok else np.nan),
                "norm_estimate": np.linalg.norm(g_est),
                "norm_true": np.linalg.norm(g_ss) if ok else np.nan,
                "J_true": float(tg.J) if ok else np.nan, "converged": ok,
            })
    df = pd.DataFrame(rows)
    df.insert(3, "phase", phase_labels(protocol, df.pop("t").to_numpy()))
    return df[list(COLUMNS)]


def summary(df: pd.DataFrame) -> pd.DataFrame:
    """Medians per noise level and phase: cosines, norm ratios, rows and converged fraction."""
    g = df.groupby(["noise_mult", "phase"], sort=False)
    out = g[["cos_steady", "norm_ratio_steady", "cos_one_stride",
             "norm_ratio_one_stride"]].median()
    out["rows"] = g.size()
    out["converged"] = g["converged"].mean()
    out["cos_steady_positive"] = g["cos_steady"].apply(lambda c: float(np.mean(c > 0)))
    return out.reset_index()


def markdown(table: pd.DataFrame) -> str:
    """A pipe table of ``table`` (numbers to 3 significant digits)."""
    fmt = lambda v: f"{v:.3g}" if isinstance(v, (float, np.floating)) else str(v)  # noqa: E731
    lines = ["| " + " | ".join(table.columns) + " |", "|" + " --- |" * table.shape[1]]
    lines += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in table.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def figure(df: pd.DataFrame, path: str) -> None:
    """Cosine and norm ratio (median over participants) against stride, one line per level."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), dpi=100)
    for lvl, g in df.groupby("noise_mult"):
        m = g.groupby("stride")[["cos_steady", "norm_ratio_steady"]].median()
        axes[0].plot(m.index, m.cos_steady, lw=1, label=f"noise {lvl:g}")
        axes[1].semilogy(m.index, m.norm_ratio_steady, lw=1)
    for lab, sub in df.groupby("phase"):
        if lab in ("adaptation",):
            for ax in axes:
                ax.axvspan(sub.stride.min(), sub.stride.max(), color="0.9", zorder=0)
    axes[0].axhline(0, color="k", lw=0.5)
    axes[0].set(xlabel="stride", ylabel="cosine(estimate, true)", ylim=(-1.05, 1.05),
                title="direction (steady-state gradient)")
    axes[1].axhline(1, color="k", lw=0.5)
    axes[1].set(xlabel="stride", ylabel="|estimate| / |true|", title="magnitude")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m locad_jax.analysis.gradients",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--participants", type=int, default=4)
    ap.add_argument("--every", type=int, default=50)
    ap.add_argument("--strides", type=int, default=N_STRIDES)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    t0 = time.time()
    df = gradient_quality(a.participants, a.seed, every=a.every, n_strides=a.strides)
    df.to_csv(os.path.join(a.out, "gradient_quality.csv"), index=False)
    figure(df, os.path.join(a.out, "gradient-quality.png"))
    s = summary(df)
    with open(os.path.join(a.out, "gradient-quality.md"), "w") as f:
        f.write(markdown(s))
    print(s.to_string(index=False))
    print(f"{len(df)} rows in {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
