"""The fit: :func:`fit` checks its inputs, builds the problem, runs the chosen
optimiser for the group and each participant (or each left-out participant), and
returns a :class:`FitResult` with bootstrap intervals over participants."""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from ...model.params import flat_params
from ..experiments import Experiment, find
from ..measures import CALORIMETRY_TAU_S
from .curves import CHANNELS
from .observations import (CONDITION_INDEX, MIN_STRIDES, ROW, SLA_CONVENTION, check_observed,
                           load_energy, load_observed, onset_stride, plain,
                           with_conditions)
from .optimisers import (GRID, METHODS, fit_warnings, run_cmaes, run_gradient, run_grid,
                         start_points)
from .problem import channel_sums, combine, problem


INTERVAL = ("95% basic bootstrap over participants of the per-participant fits: participants "
            "resampled with replacement, mean of their fitted values in the free (log) space, "
            "the group fit shifted by the 2.5/97.5 percentiles of that mean about its average")


class FitResult(NamedTuple):
    """Result of :func:`fit`.

    Attributes:
      names: fitted parameters.
      values: ``{name: group value}``.
      ci: ``{name: (low, high)}`` 95% interval of the group value (NaN with
        fewer than 2 participants).
      participants: DataFrame, one row per participant: ``participant``, one
        column per fitted parameter, ``loss``, ``converged``.
      loss: the group fit's loss (mean squared difference).
      converged: whether the group fit converged.
      iterations: Adam iterations run.
      curves: DataFrame ``unit`` ("group" or the participant), ``stride``,
        ``model`` (fitted curve), of each unit at the observed strides.
      observed: the observed table used.
      info: method, interval, experiment, strides, seed, K, starts, timing.
    """

    names: tuple
    values: dict
    ci: dict
    participants: object
    loss: float
    converged: bool
    iterations: int
    curves: object
    observed: object
    info: dict


def fit(observed, experiment, names=("learning_rate",), n_strides: int | None = None,
        seed: int = 0, participants_model: int = 8, starts: int = 3,
        participant_starts: int = 1, iterations: int = 40,
        step: float = 0.1, tol: float = 0.03, bootstrap: int = 2000,
        start_values: dict | None = None, bounds: dict | None = None,
        progress: bool = False, target: str = "step_length_asymmetry",
        method: str = "gradient", grid: int = GRID, energy=None,
        energy_onset: str | None = None, energy_weight: float = 1.0,
        units: str = "participants", per_condition=()) -> FitResult:
    """Fit parameters to observed step length asymmetry (or step lengths), per participant
    and for the group.

    Args:
      observed: a DataFrame (checked as :func:`load_observed`) or a file path.
      experiment: an :class:`~locad_jax.workflows.experiments.Experiment` or its name; or
        ``{label: experiment}`` of several conditions fitted jointly (``observed``'s
        ``condition`` column holds the labels; each condition's model curve from its own
        experiment, the same K keys).
      names: scalar parameters to fit (dotted names of ``locad params``).
      n_strides: strides simulated (default: up to the last observed stride);
        observed strides at or beyond it are ignored.
      seed: seed of the K model participants' keys (common random numbers).
      participants_model: K, simulated participants averaged into the model curve.
      starts: starting points of the group fit (the experiment's values, or
        ``start_values``, then points spanning each parameter's range:
        :func:`start_points`); the lowest loss reached is kept.
      participant_starts: starting points of each participant's fit (the
        first of the group's; gradient method).
      iterations: Adam iterations (gradient) or generations (cmaes).
      step: Adam's step size in the free space (cosine-decayed to 10%).
      tol: converged when the last 5 iterates of the kept run lie within
        ``tol`` of the kept point in the free space (3% in log space); never
        with fewer than 5 iterations.
      bootstrap: bootstrap resamples of participants for the group's interval.
      start_values: parameter values to start from instead of the experiment's.
      bounds: ``{name: (lo, hi)}``: fit inside these bounds (and span them with
        the starts).
      progress: print one line per 10 iterations.
      target: what is compared (:data:`TARGETS`): the step length asymmetry, or the fast
        and slow legs' step lengths in metres (observations with per-leg lengths).
      method: the optimiser (:data:`METHODS`): ``"gradient"`` (Adam), ``"cmaes"`` (CMA-ES
        from ``starts`` points for the group, one for each participant) or ``"grid"``
        (``grid`` cells per parameter; ``starts`` and ``iterations`` unused).
      grid: cells per parameter of the grid method.
      energy: an energy time course (:func:`load_energy`: a DataFrame or a file) fitted
        jointly (``target="energy"``: ``observed`` is the energy table, fitted alone),
        against the model's energy rate through its calorimetry lag at the observed
        strides.
      energy_onset: the phase whose first stride an ``energy_percent_change`` is relative
        to (model and data alike).
      energy_weight: the energy channel's weight: the loss is the step-length channels'
        mean squared difference plus ``energy_weight`` times the energy's.
      units: ``"participants"``: after the group, each participant fitted alone;
        ``"leave-one-out"``: the group without each participant (the ``participants``
        table then holds those fits, ``info["held_out"]`` each participant's loss at the
        fit without them; no bootstrap interval).
      per_condition: names (of ``names``) fitted separately per condition, reported as
        ``name@label``; the others are shared across a participant's conditions.

    Returns:
      :class:`FitResult`.
    """
    import pandas as pd

    t0 = time.perf_counter()
    conds = None
    if isinstance(experiment, dict):
        if not experiment:
            raise ValueError("fit: no conditions given")
        conds = {str(k): e if isinstance(e, Experiment) else find(e)
                 for k, e in experiment.items()}
        exp = next(iter(conds.values()))
    else:
        exp = experiment if isinstance(experiment, Experiment) else find(experiment)
    if target == "energy":
        observed, energy = None, observed
    elif not isinstance(observed, pd.DataFrame):
        observed = load_observed(observed, conds or exp)
    elif ROW not in observed.columns:   # not checked yet (load_observed adds ROW)
        observed = check_observed(observed, experiment=conds or exp)
    if conds is not None:
        observed = with_conditions(observed, conds)
    onset = -1
    if energy is not None:
        if not (isinstance(energy, pd.DataFrame) and "energy" in energy.columns):
            energy = load_energy(energy, exp)
        onset = onset_stride(energy, exp, energy_onset)
        if not (isinstance(energy_weight, (int, float)) and energy_weight > 0):
            raise ValueError(f"fit energy_weight={energy_weight!r}: must be a number > 0")
    tables = [t for t in (observed, energy) if t is not None]
    names = tuple(names)
    if method not in METHODS:
        raise ValueError(f"fit method={method!r}: must be one of {', '.join(METHODS)}")
    if units not in ("participants", "leave-one-out"):
        raise ValueError(f"fit units={units!r}: must be participants or leave-one-out")
    for flag, v, lo in (("participants_model", participants_model, 1), ("starts", starts, 1),
                        ("grid", grid, 2),
                        ("participant_starts", participant_starts, 1),
                        ("iterations", iterations, 1), ("bootstrap", bootstrap, 0)):
        if not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"fit {flag}={v!r}: must be an integer >= {lo}")
    exps = list(conds.values()) if conds else [exp]
    for t in tables:
        limit = (np.array([e.n_strides for e in exps])[t[CONDITION_INDEX].to_numpy()]
                 if conds else exp.n_strides)
        beyond = t[t["stride"].to_numpy() >= limit]
        if len(beyond):
            r = beyond.iloc[0]
            e = exps[int(r[CONDITION_INDEX])] if conds else exp
            raise ValueError(f"observed row {int(r[ROW])}: stride {int(r['stride'])} is beyond "
                             f"experiment {e.name!r}, which has {e.n_strides} strides "
                             f"(0 to {e.n_strides - 1})")
    last = max(int(t["stride"].max()) for t in tables)
    n_strides = last + 1 if n_strides is None else int(n_strides)
    if n_strides < 1:
        raise ValueError(f"fit n_strides={n_strides}: must be >= 1")
    if onset >= n_strides:
        raise ValueError(f"fit n_strides={n_strides}: the energy's onset (stride {onset}) is "
                         "beyond it")
    kept_tables = [t[t["stride"] < n_strides] for t in tables]
    for t, k in zip(tables, kept_tables):
        few = k.groupby("participant").size().reindex(t["participant"].unique(), fill_value=0)
        if (few < MIN_STRIDES).any():
            raise ValueError(f"fit n_strides={n_strides}: participant "
                             f"{plain(few.index[few < MIN_STRIDES][0])} keeps {int(few.min())} "
                             f"observed strides below it, needs {MIN_STRIDES}")
    kept = kept_tables[0]
    prob, parts = problem(None if observed is None else kept, conds or exp, names, n_strides,
                          seed, participants_model, start_values, bounds, target,
                          None if energy is None else kept_tables[-1], onset, energy_weight,
                          units, tuple(per_condition))
    if units == "leave-one-out" and len(parts) < 2:
        raise ValueError("fit units='leave-one-out': needs at least 2 participants")
    trs = prob.transforms
    base = [flat_params(e.params(**(start_values or {}))) for e in exps]
    z0 = np.array([tr.to_free(float(base[max(tr.condition, 0)][tr.name])) for tr in trs])
    if not np.all(np.isfinite(z0)):
        bad = trs[int(np.flatnonzero(~np.isfinite(z0))[0])]
        raise ValueError(f"fit {bad.name}: its starting value is on or outside its range's "
                         "edge (or its bounds); give a start inside them")
    U = 1 + len(parts)
    pts = start_points(z0, max(starts, participant_starts), trs)
    if method == "gradient":
        found = run_gradient(prob, pts, U, starts, participant_starts, iterations, step, tol,
                             progress)
    elif method == "cmaes":
        found = run_cmaes(prob, pts, U, starts, iterations, tol, seed, progress)
    else:
        found = run_grid(prob, trs, z0, grid, progress)
    zb, loss_u, converged = found.z, found.loss, found.converged
    values = np.stack([np.asarray(tr.from_free(zb[:, i])) for i, tr in enumerate(trs)], axis=1)
    rng = np.random.default_rng(seed)
    ci = {}
    for i, tr in enumerate(trs):
        zi = zb[1:, i]
        if len(parts) >= 2 and bootstrap > 0 and units == "participants":
            means = zi[rng.integers(0, len(zi), (bootstrap, len(zi)))].mean(axis=1)
            q = np.percentile(means, [2.5, 97.5]) - means.mean()
            lo_hi = [float(tr.from_free(zb[0, i] + d)) for d in q]
        else:
            lo_hi = [math.nan, math.nan]
        ci[tr.key] = tuple(lo_hi)
    table = pd.DataFrame({"participant": parts,
                          **{tr.key: values[1:, i] for i, tr in enumerate(trs)},
                          "loss": loss_u[1:], "converged": converged[1:]})
    w, obs_a, cw = (np.asarray(a) for a in (prob.weights, prob.observed, prob.channel_weights))
    curves = _curve_table(found.curve, w[0], ["group"] + list(parts), target, energy is not None,
                          list(conds or {"": exp}))
    extra = {}
    if units == "leave-one-out":   # each participant's loss at the fit without them
        extra["held_out"] = {
            str(plain(p)): float(combine(found.curve[j + 1][None], obs_a,
                                         (w[0] - w[j + 1])[None], cw, np)[0])
            for j, p in enumerate(parts)}
    ss, _ = channel_sums(found.curve[:1], obs_a, w[:1], np)
    info = {"method": METHODS[method], "optimiser": method, "interval": INTERVAL,
            "units": units, "observations": int(w[0].sum()),
            "residual_ss": float((cw * ss[0]).sum()), **extra,
            "experiment": exp.name if conds is None else
            ", ".join(f"{k}={e.name}" for k, e in conds.items()), "target": target,
            "conditions": None if conds is None else {k: e.name for k, e in conds.items()},
            "per_condition": list(per_condition),
            "energy": None if energy is None else {
                "column": "energy_percent_change" if onset >= 0 else "energy_rate",
                "onset_phase": energy_onset, "onset_stride": onset, "weight": energy_weight,
                "model": "the stride energy rate through the calorimetry lag "
                         f"({CALORIMETRY_TAU_S:g} s), at the observed strides",
                "rows": int(len(kept_tables[-1]))},
            "step_length_asymmetry": SLA_CONVENTION,
            "leg_length_m": float(exp.protocol.leg_length),
            "experiment_spec": exp.to_dict() if conds is None else
            {k: e.to_dict() for k, e in conds.items()},
            "strides": n_strides, "seed": seed, "participants_model": participants_model,
            "starts": starts, "iterations": iterations, "step": step, "tol": tol,
            "bootstrap": bootstrap, "observed_participants": len(parts),
            "observed_rows": int(len(kept)),
            "transforms": {tr.key: tr.kind for tr in trs},
            "start_values": {tr.key: float(tr.from_free(z0[i])) for i, tr in enumerate(trs)},
            "group_start_points": {tr.key: [float(tr.from_free(v)) for v in pts[:starts, i]]
                                   for i, tr in enumerate(trs)},
            "participant_starts": participant_starts, **found.info,
            "bounds": {tr.key: [tr.lo, tr.hi] for tr in trs},
            "warnings": fit_warnings(bool(converged[0]), converged[1:], parts, method),
            "wall_s": time.perf_counter() - t0}
    return FitResult(tuple(tr.key for tr in trs),
                     {tr.key: float(values[0, i]) for i, tr in enumerate(trs)}, ci,
                     table, float(loss_u[0]), bool(converged[0]), found.iterations, curves,
                     kept, info)


def _curve_table(fitted, observed_weights, labels, target, energy, conditions):
    """The ``curves`` DataFrame: per unit (``labels``) and observed stride, the model's
    ``model`` (asymmetry; the energy for ``target="energy"``), ``model_step_length_fast`` /
    ``_slow`` (``target="step_lengths"``) and ``model_energy`` (with energy), from the
    fitted curves (U, R, 4 N); with several conditions a ``condition`` column."""
    import pandas as pd

    n = len(CHANNELS)
    out = []
    for c, label in enumerate(conditions):
        block = fitted[..., c * n:(c + 1) * n]                                  # (U, R, 4)
        strides = np.flatnonzero(observed_weights[..., c * n:(c + 1) * n].sum(axis=(0, 2)) > 0)
        y = block[:, strides]
        cols = {"model": y[..., 3 if target == "energy" else 0]}
        if target == "step_lengths":
            cols.update(model_step_length_fast=y[..., 1], model_step_length_slow=y[..., 2])
        if energy:
            cols["model_energy"] = y[..., 3]
        out.append(pd.DataFrame({
            "unit": np.repeat(np.array(labels, dtype=object), len(strides)),
            **({"condition": label} if len(conditions) > 1 else {}),
            "stride": np.tile(strides, len(labels)),
            **{k: v.reshape(-1) for k, v in cols.items()}}))
    return pd.concat(out, ignore_index=True)
