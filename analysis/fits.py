"""Single-exponential fits for a whole population at once (JAX + optax).

Model ``y(t) = a0 + a1 exp(-k t / t_max)`` per participant, as the release
fits adaptation curves; the time constant is ``t_max / k`` (in the units of
``t``). For fixed ``k`` the model is linear in ``(a0, a1)``, so the fit
optimises only ``log k`` (variable projection) with L-BFGS from several
starting rates, vmapped over participants, and keeps the best restart.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax


class ExpFit(NamedTuple):
    """Per-participant fit (each (P,)): offset a0, amplitude a1, time constant tau, RMS residual."""

    a0: np.ndarray
    a1: np.ndarray
    tau: np.ndarray
    rms: np.ndarray


def _linear(k, s, y, w):
    """Closed-form weighted least squares of (a0, a1) for rate k; returns (a0, a1, sse)."""
    e = jnp.exp(-k * s)
    sw, se, see = jnp.sum(w), jnp.sum(w * e), jnp.sum(w * e * e)
    sy, sey = jnp.sum(w * y), jnp.sum(w * e * y)
    det = sw * see - se * se
    det = jnp.where(jnp.abs(det) > 1e-300, det, 1e-300)
    a0 = (see * sy - se * sey) / det
    a1 = (sw * sey - se * sy) / det
    r = y - a0 - a1 * e
    return a0, a1, jnp.sum(w * r * r)


def _fit_one(s, y, w, starts, steps):
    def loss(u):
        return _linear(jnp.exp(u), s, y, w)[2]

    opt = optax.lbfgs()

    def run(u0):
        state = opt.init(u0)

        def body(carry, _):
            u, st = carry
            val, grad = optax.value_and_grad_from_state(loss)(u, state=st)
            upd, st = opt.update(grad, st, u, value=val, grad=grad, value_fn=loss)
            u = jnp.clip(optax.apply_updates(u, upd), -12.0, 12.0)
            return (u, st), None

        (u, _), _ = jax.lax.scan(body, (u0, state), None, length=steps)
        return u, loss(u)

    us, losses = jax.vmap(run)(starts)
    u = us[jnp.nanargmin(losses)]
    a0, a1, sse = _linear(jnp.exp(u), s, y, w)
    return a0, a1, jnp.exp(u), sse


_fit_batch = jax.jit(jax.vmap(_fit_one, in_axes=(None, 0, 0, None, None)), static_argnums=4)


def fit_exponential(t, y, n_restarts: int = 4, steps: int = 60) -> ExpFit:
    """Fit ``y ~ a0 + a1 exp(-(t - t[0]) / tau)`` for each row of ``y``.

    Args:
      t: (N,) times (strides or seconds).
      y: (P, N) or (N,) data; NaN entries are ignored.
      n_restarts: starting rates, log-spaced from 1 to 100 per span of ``t``.
      steps: L-BFGS iterations per restart.

    Returns:
      :class:`ExpFit` with (P,) arrays (``tau`` in the units of ``t``).
    """
    t = np.asarray(t, np.float64)
    y = np.atleast_2d(np.asarray(y, np.float64))
    t_max = float(t[-1] - t[0]) or 1.0
    s = jnp.asarray((t - t[0]) / t_max)
    w = jnp.asarray(np.isfinite(y), jnp.float64)
    yz = jnp.asarray(np.where(np.isfinite(y), y, 0.0))
    starts = jnp.log(jnp.logspace(0.0, 2.0, n_restarts))
    a0, a1, k, sse = _fit_batch(s, yz, w, starts, steps)
    n = np.maximum(np.asarray(jnp.sum(w, axis=1)), 1)
    return ExpFit(np.asarray(a0), np.asarray(a1), t_max / np.asarray(k), np.sqrt(np.asarray(sse) / n))
