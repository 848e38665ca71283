"""A fit's loss: the free-space transforms of the fitted parameters, the
:class:`Problem` (observations as arrays, model participants, fit units), each unit's
loss at free parameters and its forward-mode gradient."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ...model import constants as C_
from ...model import schedule as sch_mod
from ...model.config import Config
from ...model.params import broadcast, flat_params, replace_params, specs, validate_params
from ...numerics import compiler
from ...population.differentiable import forward_gradients
from ...population.inputs import check_run
from ...population.simulation import simulate_population_traced
from ...population.streams import participant_keys
from ..measures import CALORIMETRY_TAU_S
from .curves import CHANNELS, TARGETS, channels, population_curve
from .observations import CONDITION_INDEX, STEP_LENGTHS


#: The transforms of parameters bounded on both sides (a logit of their position).
BOUNDED = ("logit", "log-logit")


class Transform(NamedTuple):
    """A fitted parameter's map to and from the optimiser's free space (``condition``:
    the index of the condition it applies to, -1: all; ``label``: that condition's)."""

    name: str
    kind: str          # "log", "logit", "log-logit" (bounds a decade or more apart) or "identity"
    lo: float | None
    hi: float | None
    condition: int = -1
    label: str = ""

    @property
    def key(self) -> str:
        """Its name in the results: ``name``, or ``name@label`` for one condition's."""
        return self.name if self.condition < 0 else f"{self.name}@{self.label}"

    def to_free(self, x):
        x = np.asarray(x, float)
        if self.kind == "log":
            return np.log(x - self.lo)
        if self.kind in BOUNDED:
            u = ((np.log(x / self.lo) / np.log(self.hi / self.lo)) if self.kind == "log-logit"
                 else (x - self.lo) / (self.hi - self.lo))
            return np.log(u) - np.log1p(-u)
        return x

    def from_free(self, z):
        import jax.numpy as jnp

        if self.kind == "log":
            return self.lo + jnp.exp(z)
        if self.kind == "logit":
            return self.lo + (self.hi - self.lo) * (1.0 / (1.0 + jnp.exp(-z)))
        if self.kind == "log-logit":
            return self.lo * jnp.exp(np.log(self.hi / self.lo) / (1.0 + jnp.exp(-z)))
        return z


def transforms(names, bounds: dict | None = None) -> list:
    """One :class:`Transform` per name, from the parameter tree's ranges, or from
    ``bounds`` ``{name: (lo, hi)}`` (inside the range: a logit on them, of the position
    in log where ``lo > 0`` and ``hi / lo >= 10``, as the grid's cells); ValueError
    names an unknown or non-scalar parameter, or bounds outside its range."""
    known = specs()
    out = []
    if not names:
        raise ValueError("fit: name at least one parameter")
    if len(set(names)) != len(names):
        raise ValueError(f"fit {','.join(names)}: a parameter is named twice")
    for n in names:
        if n not in known:
            raise ValueError(f"fit {n}: unknown parameter (`locad params` lists them)")
        s = known[n].spec
        if s.shape:
            raise ValueError(f"fit {n}: only scalar parameters can be fitted (shape {s.shape})")
        lo = None if s.lo is None else float(s.lo)
        hi = None if s.hi is None else float(s.hi)
        if n in (bounds or {}):
            b_lo, b_hi = (float(x) for x in bounds[n])
            if not (b_lo < b_hi and (lo is None or b_lo >= lo) and (hi is None or b_hi <= hi)):
                raise ValueError(f"fit bounds {n}={b_lo:g}:{b_hi:g}: need LO < HI inside its "
                                 f"range [{lo}, {hi}]")
            lo, hi = b_lo, b_hi
        kind = (("log-logit" if lo > 0 and hi / lo >= 10 else "logit")
                if lo is not None and hi is not None else
                "log" if lo is not None else "identity")
        out.append(Transform(n, kind, lo, hi))
    unknown = set(bounds or {}) - set(names)
    if unknown:
        raise ValueError(f"fit bounds {sorted(unknown)[0]}: not a fitted parameter "
                         f"({', '.join(names)})")
    return out


class Problem(NamedTuple):
    """Everything a loss evaluation needs besides the free parameters (built by
    :func:`problem`)."""

    keys: object          # (K,) model participants' keys (common random numbers)
    params: object        # Params, every leaf (K,) + its shape
    schedule: object      # BeltSchedule, shared or (K, ...)
    config: object        # resolved Config (records theta_end, v_belt, fallen)
    transforms: tuple     # Transform per fitted name
    scale: tuple          # per name: None, or (K,) per-participant factors (learning-rate spread)
    observed: np.ndarray  # (P, R, C) observed values at every simulated stride (0 where
                          #   none), C = 4 N: CHANNELS per condition, condition-major
    weights: np.ndarray   # (U, P, R, C) weight of each observation in each unit's loss
    leg_length: object    # () the protocol's leg length (m)
    channel_weights: object  # (C,) weight of each channel's mean squared difference (0: a
                          #   channel not compared)
    onset: object         # () int: the stride an energy percent change is from, -1: none
    tau: object           # () the calorimetry lag (time units)
    conditions: int       # N: conditions (blocks of K / N model participants)


def unit_losses(z, prob: Problem):
    """``(losses (U,), curves (U, R, C))`` of each fit unit at free parameters ``z``
    (U, n): for unit u, the weighted mean squared difference between the model
    curve at ``z[u]`` (every channel at every stride) and the observed values. The
    model runs U x K participants in one batch. Only the shapes (U, K, P, R, N), the
    config and the transforms are static: fits of other observations reuse the program."""
    import jax
    import jax.numpy as jnp

    U, K, N = z.shape[0], prob.keys.shape[0], prob.conditions
    tile = lambda a: jnp.reshape(jnp.broadcast_to(a, (U,) + a.shape), (U * a.shape[0],) + a.shape[1:])
    params = jax.tree_util.tree_map(tile, prob.params)
    for i, tr in enumerate(prob.transforms):
        v = jnp.repeat(tr.from_free(z[:, i]), K)
        if prob.scale[i] is not None:
            v = v * jnp.tile(jnp.asarray(prob.scale[i]), U)
        if tr.condition >= 0:   # one condition's rows (conditions are blocks of K / N)
            rows = jnp.tile(jnp.arange(K) // (K // N) == tr.condition, U)
            v = jnp.where(rows, v, flat_params(params)[tr.name])
        params = replace_params(params, **{tr.name: v})
    sched = prob.schedule
    if jnp.ndim(sched.t) == 2:
        sched = jax.tree_util.tree_map(tile, sched)
    res = simulate_population_traced(tile(prob.keys), params, sched, prob.config)
    recs = {k: jnp.reshape(v, (U, N, K // N) + v.shape[1:]) for k, v in res.records.items()}
    curve = jax.vmap(jax.vmap(
        lambda r: population_curve(r, prob.leg_length, prob.onset, prob.tau)))(recs)
    curve = jnp.moveaxis(curve, 1, 2).reshape(U, curve.shape[2], -1)   # (U, R, 4 N)
    return combine(curve, prob.observed, prob.weights, prob.channel_weights, jnp), curve


def channel_sums(curve, observed, weights, xp):
    """``(ss, n)`` (U, C): per unit and channel, the weighted sum of squared differences of
    ``curve`` (U, R, C) from ``observed`` (P, R, C) under ``weights`` (U, P, R, C), and the
    weights' sum."""
    curve = xp.where(xp.isfinite(curve), curve, 1.0)                    # all fell: a large miss
    resid = curve[:, None] - observed[None]                             # (U, P, R, C)
    return (weights * resid ** 2).sum(axis=(1, 2)), weights.sum(axis=(1, 2))


def combine(curve, observed, weights, channel_weights, xp):
    """Per unit: the channels' weighted mean squared differences (:func:`channel_sums`),
    summed with ``channel_weights`` (C,); a channel a unit does not observe adds 0."""
    num, den = channel_sums(curve, observed, weights, xp)
    return (channel_weights[None, :] * num / xp.where(den > 0, den, 1.0)).sum(axis=-1)


def loss_and_grad(z, prob: Problem):
    """``(losses (U,), gradients (U, n), curves (U, R, C))`` at free parameters ``z`` (U, n).

    Forward mode (:func:`locad_jax.population.differentiable.forward_gradients`:
    the units' losses are separate, so one tangent per fitted parameter gives
    every unit's own partial derivative).
    """
    return forward_gradients(lambda zz: unit_losses(zz, prob), z)


_STATIC = ("config", "transforms", "conditions")


def split_problem(prob: Problem):
    """``(arrays, static)`` of a problem: its array fields (a dict) and the hashable
    rest, so that one compiled program serves every fit of the same shapes."""
    d = prob._asdict()
    return ({k: v for k, v in d.items() if k not in _STATIC},
            tuple(d[k] for k in _STATIC))


def _loss_and_grad_flat(z, arrays, static):
    return loss_and_grad(z, Problem(**arrays, **dict(zip(_STATIC, static))))


loss_and_grad_jit = compiler.jit(_loss_and_grad_flat, static_argnames=("static",))


def _losses_flat(z, arrays, static):
    return unit_losses(z, Problem(**arrays, **dict(zip(_STATIC, static))))


losses_jit = compiler.jit(_losses_flat, static_argnames=("static",))


def problem(observed, experiment, names, n_strides: int, seed: int, participants_model: int,
            start_values=None, bounds=None, target: str = "step_length_asymmetry",
            energy=None, energy_onset: int = -1, energy_weight: float = 1.0,
            units: str = "participants", per_condition=()):
    """The :class:`Problem` of fitting ``names`` to ``observed`` (checked; None with
    ``target="energy"``) and the energy table ``energy`` (:func:`load_energy`; its channel
    weighted by ``energy_weight``, a percent change from stride ``energy_onset`` or, -1,
    the rate itself). ``units``: the fit units after the group, each participant
    (``"participants"``) or the group without each participant (``"leave-one-out"``).

    ``experiment``: one experiment, or ``{label: experiment}`` of several conditions
    (``observed``'s ``condition`` column holds the labels; K model participants each, the
    same keys; ``per_condition``: names fitted per condition, the others shared)."""
    import jax
    import jax.numpy as jnp

    if target not in TARGETS:
        raise ValueError(f"fit target={target!r}: must be one of {', '.join(TARGETS)}")
    if target == "energy" and energy is None:
        raise ValueError("fit target='energy': give the energy table (--energy, or the "
                         "observations as one)")
    conds = experiment if isinstance(experiment, dict) else {"": experiment}
    labels, exps = list(conds), list(conds.values())
    N = len(exps)
    if N > 1 and energy is not None:
        raise ValueError("fit: energy with several conditions is not supported yet")
    unknown = sorted(set(per_condition) - set(names))
    if unknown:
        raise ValueError(f"--per-condition {unknown[0]}: not a fitted parameter")
    if per_condition and N < 2:
        raise ValueError("--per-condition: needs several conditions (--condition)")
    if len({tuple(sorted(e.config.items())) for e in exps}) > 1:
        raise ValueError("fit conditions: their experiments must select the same components "
                         f"(configs: {[e.config for e in exps]})")
    columns = ([] if target == "energy" else ["step_length_asymmetry"]
               if target == "step_length_asymmetry" else list(STEP_LENGTHS[0]))
    missing = [c for c in columns if c not in observed.columns]
    if missing:
        raise ValueError(f"fit target={target!r}: the observations have no column "
                         f"{missing[0]!r} (give per-leg step lengths in metres)")

    trs = []
    for tr in transforms(names, bounds):
        trs += ([tr._replace(condition=c, label=str(labels[c])) for c in range(N)]
                if tr.name in per_condition else [tr])
    keys = participant_keys(seed, participants_model)
    parts_p, parts_s, scale_c = [], [], []
    for e in exps:
        params, schedule = e.population(keys, **(start_values or {}))
        validate_params(params, participants_model)
        flat = flat_params(params)
        sc = []
        for tr in trs:
            if tr.name in e.varied:
                raise ValueError(f"fit {tr.name}: experiment {e.name!r} draws it per "
                                 "participant (varied); it cannot be fitted")
            v = np.asarray(flat[tr.name], float)
            if v.ndim and e.learning_rate_spread and tr.name == "learning_rate":
                sc.append(v / float(e.params(**(start_values or {})).learning_rate))
            else:
                sc.append(None if N == 1 else np.ones(participants_model))
        parts_p.append(broadcast(params, participants_model))
        parts_s.append(schedule)
        scale_c.append(sc)
    if N == 1:
        params, schedule, scale = parts_p[0], parts_s[0], scale_c[0]
    else:   # conditions as blocks of K rows: batched parameters and padded schedules
        params = jax.tree_util.tree_map(lambda *a: np.concatenate([np.asarray(x) for x in a]),
                                        *parts_p)
        n_knots = max(int(np.shape(s.t)[-1]) for s in parts_s)
        rows = [_batched(s, n_knots, participants_model) for s in parts_s]
        schedule = sch_mod.BeltSchedule(t=np.concatenate([r.t for r in rows]),
                                        v=np.concatenate([r.v for r in rows]))
        scale = [np.concatenate([sc[i] for sc in scale_c]) for i in range(len(trs))]
        keys = jnp.concatenate([keys] * N)
    record = ("theta_end", "v_belt", "fallen", "step_energy", "step_time", "t_end")
    params, schedule, config, _ = check_run(
        params, schedule, Config(n_strides=n_strides, record=record, **exps[0].config),
        N * participants_model)
    tables = ([(observed[observed["stride"] < n_strides], columns)] if columns else []) + (
        [(energy[energy["stride"] < n_strides], ["energy"])] if energy is not None else [])
    parts = list(dict.fromkeys(p for t, _ in tables for p in t["participant"]))
    P, R, C = len(parts), n_strides, len(CHANNELS) * N
    Y = np.zeros((P, R, C))
    M = np.zeros((P, R, C))
    pi = {p: j for j, p in enumerate(parts)}
    for t, cols in tables:
        ri = t["stride"].to_numpy()
        pj = np.array([pi[p] for p in t["participant"]])
        c0 = t[CONDITION_INDEX].to_numpy() * len(CHANNELS) if N > 1 else 0
        vals = t[cols].to_numpy(float)
        for k, col in enumerate(cols):
            Y[pj, ri, c0 + CHANNELS.index(col)] = np.nan_to_num(vals[:, k])
            M[pj, ri, c0 + CHANNELS.index(col)] = np.isfinite(vals[:, k])
    if units == "leave-one-out":
        W = np.concatenate([M[None], M[None] * (1.0 - np.eye(P))[:, :, None, None]])
    else:
        W = np.concatenate([M[None], M[:, None] * np.eye(P)[:, :, None, None]])   # group, each
    cw = np.zeros((N, len(CHANNELS)))
    for k in channels(target, energy is not None):
        cw[:, k] = energy_weight if CHANNELS[k] == "energy" else 1.0
    tau = CALORIMETRY_TAU_S / C_.time_unit(exps[0].protocol.leg_length)
    return Problem(keys, params, schedule, config, tuple(trs),
                   tuple(None if x is None else jnp.asarray(x) for x in scale),
                   jnp.asarray(Y), jnp.asarray(W),
                   jnp.asarray(float(exps[0].protocol.leg_length)), jnp.asarray(cw.reshape(-1)),
                   jnp.asarray(int(energy_onset) if energy is not None else -1),
                   jnp.asarray(float(tau)), N), parts


def _batched(schedule, n_knots: int, K: int):
    """A shared or (K, ...) batched belt schedule as K rows of ``n_knots`` knots (flat
    knots appended far in the future, :func:`locad_jax.model.schedule.pad_schedule`)."""
    t, v = np.asarray(schedule.t), np.asarray(schedule.v)
    if t.ndim == 1:
        s = sch_mod.pad_schedule(schedule, n_knots)
        t, v = np.asarray(s.t), np.asarray(s.v)
        return sch_mod.BeltSchedule(t=np.broadcast_to(t, (K,) + t.shape),
                                    v=np.broadcast_to(v, (K,) + v.shape))
    extra = n_knots - t.shape[1]
    t_pad = max(sch_mod.PAD_TIME, float(t[:, -1].max()) + 1.0) + np.arange(extra, dtype=float)
    return sch_mod.BeltSchedule(
        t=np.concatenate([t, np.broadcast_to(t_pad, (K, extra))], axis=1),
        v=np.concatenate([v, np.repeat(v[:, -1:], extra, axis=1)], axis=1))
