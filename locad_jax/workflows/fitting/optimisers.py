"""The optimisers of a fit (:data:`METHODS`): Adam on forward-mode gradients, CMA-ES,
and a grid of cells; each returns, per fit unit, what it :class:`Found`."""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from .observations import plain
from .problem import BOUNDED, combine, loss_and_grad_jit, losses_jit, split_problem


METHOD = ("Adam (optax.adam) on the mean squared difference between the observed step "
          "length asymmetry and the model's, the average over participants_model simulated "
          "participants with common random numbers (the same keys every evaluation); "
          "forward-mode gradients (jax.jvp); log space for positive parameters; several "
          "starts, the best kept")
#: Cells per parameter of ``method="grid"`` (default: the follow-up work's 20 x 20).
GRID = 20
#: The optimisers (``fit(method=...)``, ``locad fit --method``) and their descriptions.
METHODS = {
    "gradient": METHOD,
    "cmaes": ("CMA-ES (the cmaes package's CMA) in the free space, one run per fit unit and "
              "start, every candidate of a generation simulated in one batch with common "
              "random numbers; the best point seen is kept"),
    "grid": ("every cell of a grid (cells per parameter over the bounds, evenly in log for a "
             "scale spanning decades), each cell's K replicate simulations (common random "
             "numbers) run once for all fit units; the best cell kept, flagged when on the "
             "grid's edge"),
}

#: Without bounds, the starts of a parameter bounded below span this factor either side
#: of its starting value (log space); a parameter bounded on both sides, its whole range.
START_SPAN = 10.0


def start_points(z0, starts: int, trs=None) -> np.ndarray:
    """(starts, n) starting points in the free space: the first ``z0`` (n,), the others
    spanning each parameter's range (``trs``' transforms: evenly inside a bounded
    range; a factor :data:`START_SPAN` either side of ``z0`` in log space; +-max(|z0|,
    1) otherwise), each parameter's in a different order."""
    z0 = np.asarray(z0, float)
    if starts == 1:
        return z0[None]
    out = np.empty((starts, len(z0)))
    out[0] = z0
    k = starts - 1
    offsets = np.linspace(-1, 1, k) if k > 1 else np.array([-1.0])   # of the span, in turn
    for i in range(len(z0)):
        kind = "log" if trs is None else trs[i].kind
        if kind in BOUNDED:
            u = (np.arange(k) + 0.5) / k
            pts = np.log(u) - np.log1p(-u)
        elif kind == "log":
            pts = z0[i] + math.log(START_SPAN) * offsets
        else:
            pts = z0[i] + max(abs(z0[i]), 1.0) * offsets
        out[1:, i] = pts if i % 2 == 0 else pts[::-1]
    return out


class Found(NamedTuple):
    """What an optimiser found, per fit unit (the group, then each participant)."""

    z: np.ndarray          # (U, n) best point in the free space
    loss: np.ndarray       # (U,) its loss
    curve: np.ndarray      # (U, R, C) its model curve at the observed strides
    converged: np.ndarray  # (U,) bool
    iterations: int        # iterations (gradient), generations (cmaes) or 1 (grid)
    info: dict             # method-specific settings and figures for fit.json


def run_gradient(prob, pts, U, starts, participant_starts, iterations, step, tol, progress):
    """Adam from ``starts`` points for the group, ``participant_starts`` for each
    participant, all as rows of one batch (Adam is elementwise: independent runs)."""
    import jax.numpy as jnp
    import optax

    unit = np.array([0] * starts + [u for u in range(1, U) for _ in range(participant_starts)])
    which = np.array(list(range(starts)) + list(range(participant_starts)) * (U - 1))
    z = jnp.asarray(pts[which])
    prob_b = prob._replace(weights=jnp.asarray(np.asarray(prob.weights)[unit]))
    opt = optax.adam(optax.cosine_decay_schedule(step, iterations, alpha=0.1))
    state = opt.init(z)
    rows = len(unit)
    best_loss = np.full(rows, np.inf)
    best_z = np.asarray(z).copy()
    best_curve = np.full((rows,) + tuple(prob.observed.shape[1:]), np.nan)
    path = []
    t_fit = time.perf_counter()
    for it in range(iterations):
        zc = np.asarray(z)
        val, g, curve = loss_and_grad_jit(z, *split_problem(prob_b))
        upd, state = opt.update(g, state, z)
        z = optax.apply_updates(z, upd)
        val = np.asarray(val)
        path.append(zc)
        better = np.isfinite(val) & (val < best_loss)
        best_loss[better], best_z[better] = val[better], zc[better]
        best_curve[better] = np.asarray(curve)[better]
        if it == 0:
            t_first = time.perf_counter() - t_fit
            initial = val[:starts].tolist()
        if progress and (it % 10 == 0 or it == iterations - 1):
            print(f"  iteration {it + 1}/{iterations}: group loss {val[:starts].min():.4g} "
                  f"({time.perf_counter() - t_fit:.0f} s)", flush=True)
    path = np.stack(path)                                                       # (T, rows, n)
    pick = np.array([np.flatnonzero(unit == u)[np.argmin(best_loss[unit == u])] for u in range(U)])
    zb = best_z[pick]
    moved = np.abs(path[-5:, pick] - zb[None]).max(axis=(0, 2))
    converged = (moved < tol) & np.isfinite(best_loss[pick]) & (iterations >= 5)
    return Found(zb, best_loss[pick], best_curve[pick], converged, iterations,
                 {"group_initial_losses": initial,
                  "group_start_losses": best_loss[:starts].tolist(),
                  "first_iteration_s": t_first})


def curves_at(prob, z, chunk: int = 64):
    """(M, R, C) model curves at free points ``z`` (M, n), ``chunk`` points per batch."""
    import jax.numpy as jnp

    out = []
    for lo in range(0, len(z), chunk):
        zz = np.asarray(z[lo:lo + chunk])
        pad = chunk - len(zz) if len(z) > chunk else 0    # one compiled shape for every chunk
        zz = np.concatenate([zz, np.repeat(zz[-1:], pad, axis=0)]) if pad else zz
        w = jnp.broadcast_to(prob.weights[:1], (len(zz),) + prob.weights.shape[1:])
        _, curve = losses_jit(jnp.asarray(zz), *split_problem(prob._replace(weights=w)))
        out.append(np.asarray(curve)[:len(zz) - pad])
    return np.concatenate(out)


def _unit_losses_np(prob, curves):
    """(M, U) loss of every unit at each of M curves (M, R, C) (as :func:`unit_losses`)."""
    obs, w, cw = (np.asarray(a) for a in (prob.observed, prob.weights, prob.channel_weights))
    return np.stack([combine(np.broadcast_to(c, (len(w),) + c.shape), obs, w, cw, np)
                     for c in curves])


#: CMA-ES's first step in a bounded parameter's free space (a logit): one step either side
#: of the middle reaches 12% and 88% of the range; 1 elsewhere (a factor e in log).
BOUNDED_STEP = 2.0


def run_cmaes(prob, pts, U, starts, generations, tol, seed, progress):
    """CMA-ES (``cmaes.CMA``) per unit and start, every candidate of every unit and start
    of a generation simulated as one batch (common random numbers); the best point seen
    is kept."""
    from cmaes import CMA

    n = pts.shape[1]
    sigma = max(0.25 * float(np.ptp(pts, axis=0).mean()), 1.0)   # free-space units
    # a bounded parameter's first steps span most of its range (logit 2: 12%-88% of it)
    steps = np.array([BOUNDED_STEP if tr.kind in BOUNDED else 1.0
                      for tr in prob.transforms])
    cov = np.diag(np.maximum(steps / sigma, 1.0) ** 2)
    runs = [(u, k) for u in range(U) for k in range(starts if u == 0 else 1)]
    opts = [CMA(mean=pts[k].copy(), sigma=float(sigma), cov=cov, seed=seed + 1000 * u + k,
                population_size=max(4 + int(3 * math.log(n)), 6)) for u, k in runs]
    lam = opts[0].population_size
    best = {u: (np.inf, pts[0].copy(), None) for u in range(U)}
    hist = []
    t_fit = time.perf_counter()
    for gen in range(generations):
        cand = np.array([[o.ask() for _ in range(lam)] for o in opts])          # (S, lam, n)
        curves = curves_at(prob, cand.reshape(-1, n), chunk=len(runs) * lam)
        losses = _unit_losses_np(prob, curves).reshape(len(runs), lam, U)
        curves = curves.reshape(len(runs), lam, *curves.shape[1:])
        for j, ((u, _), o) in enumerate(zip(runs, opts)):
            f = np.where(np.isfinite(losses[j, :, u]), losses[j, :, u], np.inf)
            o.tell([(cand[j, i], float(min(f[i], 1e300))) for i in range(lam)])
            i = int(np.argmin(f))
            if f[i] < best[u][0]:
                best[u] = (f[i], cand[j, i].copy(), curves[j, i])
        hist.append(np.array([best[u][1] for u in range(U)]))
        if progress and (gen % 10 == 0 or gen == generations - 1):
            print(f"  generation {gen + 1}/{generations}: group loss {best[0][0]:.4g} "
                  f"({time.perf_counter() - t_fit:.0f} s)", flush=True)
    hist = np.stack(hist)                                                       # (T, U, n)
    zb = hist[-1]
    moved = np.abs(hist[-5:] - zb[None]).max(axis=(0, 2))
    loss = np.array([best[u][0] for u in range(U)])
    converged = (moved < tol) & np.isfinite(loss) & (generations >= 5)
    curve = np.stack([best[u][2] for u in range(U)])
    return Found(zb, loss, curve, converged, generations,
                 {"population_size": lam, "sigma0": float(sigma),
                  "initial_steps": (sigma * np.sqrt(np.diag(cov))).tolist(),
                  "evaluations_per_generation": len(runs) * lam})


def grid_axes(trs, z0, cells: int) -> list:
    """Per parameter, the grid's ``cells`` cell centres in the free space: over bounds
    ``[lo, hi]`` evenly in log when ``lo > 0`` and ``hi / lo >= 10`` (a scale spanning
    decades, as a learning rate), else evenly; without an upper bound a factor
    :data:`START_SPAN` either side of the start (log), unbounded +-max(|z0|, 1)."""
    u = (np.arange(cells) + 0.5) / cells
    axes = []
    for i, tr in enumerate(trs):
        if tr.kind in BOUNDED:      # evenly in the transform's position
            axes.append(np.log(u) - np.log1p(-u))
        elif tr.kind == "log":
            axes.append(z0[i] + math.log(START_SPAN) * (2 * u - 1))
        else:
            axes.append(z0[i] + max(abs(z0[i]), 1.0) * (2 * u - 1))
    return axes


def run_grid(prob, trs, z0, cells: int, progress):
    """Every unit's loss at every cell of a grid (:func:`grid_axes`), each cell simulated
    once for all units; the best cell kept (not converged where on the grid's edge)."""
    axes = grid_axes(trs, z0, cells)
    z = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(trs))
    t_fit = time.perf_counter()
    curves = curves_at(prob, z)
    losses = _unit_losses_np(prob, curves)                                      # (M, U)
    losses = np.where(np.isfinite(losses), losses, np.inf)
    pick = np.argmin(losses, axis=0)
    idx = np.stack(np.unravel_index(pick, (cells,) * len(trs)), axis=1)        # (U, n)
    interior = np.all((idx > 0) & (idx < cells - 1), axis=1)
    if progress:
        print(f"  grid: {len(z)} cells in {time.perf_counter() - t_fit:.0f} s", flush=True)
    return Found(z[pick], losses[pick, np.arange(len(pick))], curves[pick],
                 interior & np.isfinite(losses[pick, np.arange(len(pick))]), 1,
                 {"grid_cells": cells, "grid_points": int(len(z)),
                  "grid_axes": {tr.key: [float(tr.from_free(v)) for v in axes[i]]
                                for i, tr in enumerate(trs)}})


def fit_warnings(converged: bool, participants_converged, parts, method: str = "gradient") -> list:
    """What a reader of a fit must know: a group fit that did not converge (its
    interval is then unreliable; for a grid: its best cell on the grid's edge),
    participants whose fits did not."""
    out = []
    if not converged and method == "grid":
        out.append("the group's best cell is on the grid's edge: the optimum may lie outside "
                   "it; widen --bounds NAME=LO:HI")
    elif not converged:
        out.append("the group fit did not converge: its value and its 95% interval are "
                   "unreliable; give more --iterations, more --starts, --start NAME=VALUE "
                   "nearer the optimum, or --bounds NAME=LO:HI")
    bad = [p for p, c in zip(parts, participants_converged) if not c]
    if bad:
        out.append(f"{len(bad)} of {len(parts)} participants' fits did not converge "
                   f"({', '.join(str(plain(p)) for p in bad[:5])}"
                   + (", ..." if len(bad) > 5 else "") + ")")
    return out
