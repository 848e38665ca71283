"""What a run says about itself: the summary printed after ``locad run`` and its ``run.json``."""

import sys

import numpy as np

from .. import __version__
from ..model.params import flat_params
from .variability import text


def falls_text(fallen, fall_stride, shown: int = 5) -> str:
    """``falls: 2 of 8 (participant 3 at stride 17, ...)``: the first ``shown``, then a count."""
    idx = np.flatnonzero(fallen)
    if not len(idx):
        return "falls: 0"
    first = ", ".join(f"participant {i} at stride {int(fall_stride[i])}" for i in idx[:shown])
    more = f" and {len(idx) - shown} more" if len(idx) > shown else ""
    return f"falls: {len(idx)} of {len(fallen)} ({first}{more})"


def summary(exp, df, wall, participants, n_strides, fallen, fall_stride) -> str:
    """Short text summary: falls, wall time, per-phase headline measures."""
    lines = [f"{exp.name} ({exp.alias or 'user'}, {exp.figure}): {participants} participants x "
             f"{n_strides} strides in {wall:.1f} s, {falls_text(fallen, fall_stride)}"]
    col, name, fmt = (("stride_frequency_hz", "stride frequency (Hz)", "{:.4f}") if exp.tied else
                      ("step_length_asymmetry", "step length asymmetry", "{:+.3f}"))
    walking = df[~df.fallen]
    med = walking.groupby("stride")[[col, "energy_rate"]].median()
    phases = walking.groupby("stride")["phase"].first()
    lines.append(f"  population medians of {name} and energy rate, first 5 -> last 50 strides:")
    if fallen.any():
        lines.append(f"  warning: {int(fallen.sum())} participants fell; the medians are over "
                     "the survivors at each stride only")
    for label in dict.fromkeys(phases):
        idx = phases.index[phases == label]
        if label == "ramp" or len(idx) == 0:
            continue
        a, b = med.loc[idx[:5], col].mean(), med.loc[idx[-50:], col].mean()
        ea, eb = med.loc[idx[:5], "energy_rate"].mean(), med.loc[idx[-50:], "energy_rate"].mean()
        lines.append(f"  {label:>16}: {fmt.format(a)} -> {fmt.format(b)}   "
                     f"energy {ea:.4f} -> {eb:.4f}")
    return "\n".join(lines)


def versions() -> dict:
    """The versions a result was computed with."""
    import jax
    import jaxlib

    return {"locad_jax": __version__, "jax": jax.__version__, "jaxlib": jaxlib.__version__,
            "numpy": np.__version__, "python": sys.version.split()[0]}


def run_record(command, exp, overrides, res, seed, participants, n_strides) -> dict:
    """The content of ``run.json``: what ran (the experiment in full, the overrides, seed,
    participants, strides), the parameters every participant used, versions, timing and
    falls. ``locad run --from run.json`` reruns it."""
    return {
        "command": list(command), "experiment": exp.name, "alias": exp.alias,
        "figure": exp.figure, "experiment_spec": exp.to_dict(), "overrides": overrides,
        "settings": {k: np.asarray(v).tolist() for k, v in flat_params(res.params).items()},
        "learning_rate_spread": exp.learning_rate_spread,
        "vary": {k: text(v) for k, v in sorted(exp.varied.items())}, "seed": seed,
        "participants": participants, "strides": n_strides, "version": __version__,
        "versions": versions(), "wall_s": res.wall_s, "falls": int(res.fallen.sum()),
        "fall_strides": {int(i): int(res.fall_stride[i]) for i in np.flatnonzero(res.fallen)},
    }
