"""What a run says about itself: the summary printed after ``locad run`` and its ``run.json``."""

import sys
import warnings

import numpy as np

from .. import __version__
from ..model import constants as C
from ..model.params import flat_params
from .table import run_shape
from .variability import text


def falls_text(fallen, fall_stride, shown: int = 5) -> str:
    """``falls: 2 of 8 (participant 3 at stride 17, ...)``: the first ``shown``, then a count."""
    idx = np.flatnonzero(fallen)
    if not len(idx):
        return "falls: 0"
    first = ", ".join(f"participant {i} at stride {int(fall_stride[i])}" for i in idx[:shown])
    more = f" and {len(idx) - shown} more" if len(idx) > shown else ""
    return f"falls: {len(idx)} of {len(fallen)} ({first}{more})"


def fall_details(res, protocol) -> list:
    """Why and where each fallen participant of ``res`` (a
    :class:`~locad_jax.workflows.runner.PopulationRun`) fell: one dict per fall with
    ``participant``, ``stride``, ``time_s`` (the falling stride's start), ``phase``
    (its label, or "ramp into LABEL"), ``belt_speeds_mps`` (treadmill speeds, positive;
    of the noiseless schedule), ``cause`` (:data:`locad_jax.model.stride.FALL_CAUSES`)
    ``midstance_speed_mps`` (the body's speed over the stance foot at that
    stride's start; 0.95 m/s at a run's start at the default leg length) and
    ``last_belt_change`` (the belt change begun last before the fall: its start
    ``started_s``, ``from_mps``, ``to_mps``, ``ramp_s``; None if none)."""
    from ..model.stride import FALL_CAUSES
    from .protocols import phase_labels

    tu, su = C.time_unit(protocol.leg_length), C.speed_unit(protocol.leg_length)
    knots = protocol.knots()
    labels = [ph.label for ph in protocol.phases]
    out = []
    for i in np.flatnonzero(res.fallen):
        t = float(res.fall_time[i])
        phase = str(phase_labels(protocol, np.array([t]))[0])
        if phase == "ramp":
            nxt = next((lab for lab, a, _ in protocol.phase_bounds() if a > t), labels[-1])
            phase = f"ramp into {nxt!r}" if nxt else "a ramp"
        elif phase == "":
            phase = "an unlabelled phase"
        belts = [-float(np.interp(t, knots[:, 0], knots[:, b])) * su for b in (1, 2)]
        change = [k for k in range(len(knots) - 1) if knots[k, 0] <= t
                  and (knots[k, 1:] != knots[k + 1, 1:]).any()]
        last = None if not change else {
            "started_s": float(knots[change[-1], 0]) * tu,
            "from_mps": [-float(v) * su for v in knots[change[-1], 1:]],
            "to_mps": [-float(v) * su for v in knots[change[-1] + 1, 1:]],
            "ramp_s": float(knots[change[-1] + 1, 0] - knots[change[-1], 0]) * tu}
        out.append({"participant": int(i), "stride": int(res.fall_stride[i]),
                    "time_s": t * tu, "phase": phase, "belt_speeds_mps": belts,
                    "last_belt_change": last,
                    "cause": FALL_CAUSES[int(res.fall_cause[i])],
                    "midstance_speed_mps": float(res.fall_state[i][1]) * su})
    return out


def falls_lines(details, shown: int = 3) -> list:
    """Text lines of :func:`fall_details` (the first ``shown``, then how many more)."""
    lines = []
    for d in details[:shown]:
        b1, b2 = d["belt_speeds_mps"]
        c = d["last_belt_change"]
        change = "" if c is None else (
            f", {d['time_s'] - c['started_s']:.1f} s after the belts began changing from "
            f"{c['from_mps'][0]:.2f}/{c['from_mps'][1]:.2f} to {c['to_mps'][0]:.2f}/"
            f"{c['to_mps'][1]:.2f} m/s over {c['ramp_s']:.1f} s")
        lines.append(f"  fall: participant {d['participant']} at stride {d['stride']} "
                     f"(t = {d['time_s']:.1f} s, {d['phase']}, belts {b1:.2f} and {b2:.2f} m/s"
                     f"{change}): {d['cause']}; speed over the stance foot at that stride's "
                     f"start {d['midstance_speed_mps']:.2f} m/s")
    if len(details) > shown:
        same = len({(d["cause"], d["phase"]) for d in details}) == 1
        lines.append(f"  ... and {len(details) - shown} more falls"
                     + (" (the same cause, in the same phase)" if same else "")
                     + "; all of them in run.json's fall_details")
    return lines


def summary(exp, df, wall, participants, n_strides, fallen, fall_stride, details=(),
            warnings=()) -> str:
    """Short text summary: falls (with :func:`fall_details` ``details``), wall time,
    per-phase headline measures, then ``warnings``."""
    falls = (falls_text(fallen, fall_stride) if not len(details)
             else f"falls: {int(np.sum(fallen))} of {len(fallen)}")
    from .experiments import REGISTRY

    origin = exp.alias or ("beyond the release" if REGISTRY.get(exp.name) == exp else "user")
    lines = [f"{exp.name} ({origin}, {exp.figure}): {participants} participants x "
             f"{n_strides} strides in {wall:.1f} s, {falls}"]
    lines += falls_lines(list(details))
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
    lines += [f"  warning: {w}" for w in warnings]
    return "\n".join(lines)


#: A walker whose step length asymmetry exceeds this in magnitude, or whose energy rate
#: exceeds IMPLAUSIBLE_ENERGY times its first strides' (medians over 50 strides), is
#: outside human gait: on split belts people's asymmetry stays within about 0.3.
IMPLAUSIBLE_ASYMMETRY = 0.5
IMPLAUSIBLE_ENERGY = 5.0
#: Strides of the windows compared (the first and the last walking ones).
IMPLAUSIBLE_WINDOW = 50


def implausible_gait(df):
    """Participants (a pandas Series of bool by ``participant``) whose last
    :data:`IMPLAUSIBLE_WINDOW` walking strides have a median ``|step_length_asymmetry|``
    above :data:`IMPLAUSIBLE_ASYMMETRY` or a median ``energy_rate`` above
    :data:`IMPLAUSIBLE_ENERGY` times their first strides' median: a model state outside
    human walking, which a figure of medians would show as a silent curve."""
    shape = run_shape(df)
    walk = None if shape is None else ~df.fallen.to_numpy().reshape(shape)
    if walk is not None and not (walk[:, 1:] & ~walk[:, :-1]).any():   # walking, then fallen
        return _implausible_in_run(df, walk)
    walking = df.loc[~df.fallen, ["participant", "stride", "energy_rate",
                                  "step_length_asymmetry"]].sort_values(["participant", "stride"])
    walking["step_length_asymmetry"] = walking.step_length_asymmetry.abs()
    by = walking.groupby("participant")
    first = by.head(IMPLAUSIBLE_WINDOW).groupby("participant").energy_rate.median()
    last = by.tail(IMPLAUSIBLE_WINDOW).groupby("participant").median()
    odd = ((last.step_length_asymmetry > IMPLAUSIBLE_ASYMMETRY)
           | (last.energy_rate > IMPLAUSIBLE_ENERGY * first))
    return odd.rename_axis(None).astype(bool)


def _implausible_in_run(df, walk):
    """:func:`implausible_gait` of a run's table (:func:`~locad_jax.workflows.table.run_shape`)
    whose participants walk (``walk``, (P, R) bool) until they fall."""
    import pandas as pd

    n = walk.sum(axis=1)
    w = np.arange(IMPLAUSIBLE_WINDOW)

    def median(x, start):
        """Each row's median over its walking strides ``start .. start + window - 1``."""
        j = start[:, None] + w
        x = np.where(j < n[:, None], np.take_along_axis(x, np.minimum(j, x.shape[1] - 1), 1),
                     np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)      # no walking stride: NaN
            return np.nanmedian(x, axis=1)

    asym = np.abs(df["step_length_asymmetry"].to_numpy(np.float64)).reshape(walk.shape)
    energy = df["energy_rate"].to_numpy(np.float64).reshape(walk.shape)
    last = np.maximum(n - IMPLAUSIBLE_WINDOW, 0)
    odd = ((median(asym, last) > IMPLAUSIBLE_ASYMMETRY)
           | (median(energy, last) > IMPLAUSIBLE_ENERGY * median(energy, np.zeros_like(n))))
    ids = df["participant"].to_numpy()[::walk.shape[1]]
    return pd.Series(odd[n > 0], index=ids[n > 0], dtype=bool)


def run_warnings(exp, res, n_strides, df=None) -> list:
    """What a researcher should know about a run that finished: strides past the
    protocol's end (at its last phase's speeds; a user's protocol, or more strides than
    a built-in experiment's), every participant fallen, walkers
    outside human gait (:func:`implausible_gait`, with the table ``df``)."""
    from .experiments import REGISTRY

    out = []
    end = exp.protocol.duration()
    # The built-in experiments run the release's stride counts, past their protocols' ends
    # by design; a user's protocol, or more strides than the experiment's, get the warning.
    builtin = REGISTRY.get(exp.name)
    own = (builtin is not None and builtin.protocol == exp.protocol
           and n_strides <= builtin.n_strides)
    if "t_end" in res.records and not own:
        t_end = np.asarray(res.records["t_end"])
        past = np.where(np.isfinite(t_end), t_end, -np.inf).max(axis=0) > end
        if past.any():
            first = int(res.strides[np.argmax(past)])
            tu = C.time_unit(exp.protocol.leg_length)
            out.append(f"the protocol ends at {end * tu:.1f} s; strides {first} to "
                       f"{n_strides - 1} ran past it at its last phase's belt speeds "
                       "(lengthen the last phase, or give fewer --strides)")
    if len(res.fallen) and res.fallen.all():
        out.append("every participant fell: the table has no walking strides after the "
                   "last fall (see the falls above)")
    if df is not None:
        odd = implausible_gait(df)
        if odd.any():
            ids = [int(j) for j in odd.index[odd]]
            out.append(f"{len(ids)} of {len(odd)} participants end outside human gait "
                       f"(over the last {IMPLAUSIBLE_WINDOW} strides |step length asymmetry| "
                       f"> {IMPLAUSIBLE_ASYMMETRY:g} or energy rate > {IMPLAUSIBLE_ENERGY:g}x "
                       f"its first strides'): participants "
                       + ", ".join(map(str, ids[:8])) + (", ..." if len(ids) > 8 else "")
                       + "; the model's state, not a walk a person would take")
    return out


def versions() -> dict:
    """The versions a result was computed with."""
    import jax
    import jaxlib

    return {"locad_jax": __version__, "jax": jax.__version__, "jaxlib": jaxlib.__version__,
            "numpy": np.__version__, "python": sys.version.split()[0]}


def run_record(command, exp, overrides, res, seed, participants, n_strides, df=None) -> dict:
    """The content of ``run.json``: what ran (the experiment in full, the overrides, seed,
    participants, strides), the parameters every participant used, versions, timing and
    falls and warnings (``df``: the run's table, for :func:`implausible_gait`).
    ``locad run --from run.json`` reruns it."""
    return {
        "command": list(command), "experiment": exp.name, "alias": exp.alias,
        "figure": exp.figure, "experiment_spec": exp.to_dict(), "overrides": overrides,
        "settings": {k: np.asarray(v).tolist() for k, v in flat_params(res.params).items()},
        "learning_rate_spread": exp.learning_rate_spread,
        "vary": {k: text(v) for k, v in sorted(exp.varied.items())}, "seed": seed,
        "participants": participants, "strides": n_strides, "version": __version__,
        "versions": versions(), "wall_s": res.wall_s, "falls": int(res.fallen.sum()),
        "fall_strides": {int(i): int(res.fall_stride[i]) for i in np.flatnonzero(res.fallen)},
        "fall_details": fall_details(res, exp.protocol),
        "warnings": run_warnings(exp, res, n_strides, df),
    }
