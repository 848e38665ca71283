"""The reinforcement learner: internal models from exploration, eq. 5-7.

Over the last ``W`` strides the learner fits, by ordinary least squares with
a constant column, the dynamics model ``x' = A x + B p + C`` and the
performance model ``J = F x + G p + H`` (``x`` is the mid-stance state
without its first entry, theta, which is ~0 and would make the fit
singular), and descends the asymptotic gradient ``g = (F (I-A)^-1 B + G)^T``.
"""

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import relax as rx, safe

#: Entries of the state used by the internal models: s without theta.
STATE_DIMS = 4
N_CONTROLS = 8


#: Columns of a window row: x_i (4), p_try,i (8), x_{i+1} (4), J_i (1).
COL_X, COL_P, COL_X_NEXT, COL_J = slice(0, 4), slice(4, 12), slice(12, 16), 16
ROW = 17


class Window(NamedTuple):
    """Ring buffer of the last W strides' records; stride i is in row ``i % W``.

    One (W, 17) array (a single in-place update per stride), read by name.
    """

    rows: jnp.ndarray     # (W, 17): x_i | p_try,i | x_{i+1} | J_i

    @property
    def x(self):          # (W, 4) mid-stance state x_i (s without theta)
        return self.rows[:, COL_X]

    @property
    def p(self):          # (W, 8) controller tried, p_try,i
        return self.rows[:, COL_P]

    @property
    def x_next(self):     # (W, 4) next mid-stance state x_{i+1}
        return self.rows[:, COL_X_NEXT]

    @property
    def J(self):          # (W,) sensed cost J_i
        return self.rows[:, COL_J]


def window_row(s, p_try, s_next, J_i):
    """The (17,) row of one stride."""
    return jnp.concatenate([s[1:], p_try, s_next[1:], jnp.reshape(J_i, (1,))])


class LearnerState(NamedTuple):
    """State of the learner."""

    g: jnp.ndarray        # (8,) gradient estimate (0 until the window is full)
    window: Window


def init(window: int) -> LearnerState:
    """Zero gradient and an empty window of ``window`` strides."""
    z = lambda *shape: jnp.zeros(shape, jnp.float64)  # noqa: E731
    return LearnerState(z(N_CONTROLS), Window(z(window, ROW)))


def least_squares(Z, Y, valid=True, newest=-1):
    """Least-squares coefficients of ``Y ~ Z beta + intercept``.

    Columns are centred (this absorbs the constant column exactly) and
    scaled to unit norm before the normal equations are solved by a
    Cholesky factorisation: fixed-size, vmappable work whose error
    (~cond^2 eps, ~1e-8 relative at the collinear strides after a split) is
    far below the learner's sensitivity.

    Args:
      Z: (W, n) regressors (no constant column).
      Y: (W, m) targets.
      valid: () bool; where False (window not yet full) the fit is replaced
        by a harmless identity system, so that no NaN enters gradients.
      newest: row of the newest record (for its residual).

    Returns:
      ``(beta (n, m), intercept (m,), newest residual (m,))``.
    """
    zm, ym = jnp.mean(Z, axis=0), jnp.mean(Y, axis=0)
    Zc, Yc = Z - zm[None, :], Y - ym[None, :]
    scale = safe.norm(Zc, axis=0)
    scale = jnp.where(scale > 0, scale, 1.0)
    Zs = Zc / scale[None, :]
    n = Z.shape[1]
    gram = Zs.T @ jnp.concatenate([Zs, Yc], axis=1)          # (n, n + m)
    lhs = jnp.where(valid, gram[:, :n], jnp.eye(n))
    rhs = jnp.where(valid, gram[:, n:], 0.0)
    factor = jax.scipy.linalg.cho_factor(lhs)
    beta = jax.scipy.linalg.cho_solve(factor, rhs) / scale[:, None]
    return beta, ym - zm @ beta, Yc[newest] - Zc[newest] @ beta


def asymptotic_gradient(A, B, F, G, internal_model: bool):
    """Gradient of the steady-state cost (eq. 7): (8,).

    Args:
      A: (4, 4), B: (4, 8) dynamics model; F: (4,), G: (8,) cost model.
      internal_model: static; False returns G (one-stride gradient).
    """
    if not internal_model:
        return G
    z = jnp.linalg.solve((jnp.eye(A.shape[0]) - A).T, F)
    return B.T @ z + G


def fit_and_gradient(hist_x, hist_p, hist_next_x, hist_J, internal_model: bool, valid=True,
                     newest=-1):
    """Fit the internal models on a window and return the gradient.

    Args:
      hist_x: (W, 4) states x_i; hist_p: (W, 8) tried controllers p_try,i;
      hist_next_x: (W, 4) next states x_{i+1}; hist_J: (W,) sensed costs.
      internal_model: static switch of :func:`asymptotic_gradient`.
      valid: () bool, whether the window is full (see :func:`least_squares`).
      newest: row of the newest stride in the window.

    Returns:
      ``(g (8,), newest residual of the J model)``.
    """
    nx = hist_x.shape[1]
    Z = jnp.concatenate([hist_x, hist_p], axis=1)
    Y = jnp.concatenate([hist_next_x, hist_J[:, None]], axis=1)
    beta, _, res = least_squares(Z, Y, valid, newest)
    A, B = beta[:nx, :nx].T, beta[nx:, :nx].T
    F, G = beta[:nx, nx], beta[nx:, nx]
    return asymptotic_gradient(A, B, F, G, internal_model), res[nx]


def gradient_step(g, learning_rate, radius, relax: float = 0.0):
    """``-alpha g``, rescaled to length ``radius`` if longer (trust region).

    ``relax`` > 0: the smooth clip :func:`locad_jax.relax.clip_factor`.
    """
    dg = -learning_rate * g
    norm = safe.norm(dg)
    if relax:
        return dg * rx.clip_factor(norm, radius, relax)
    return dg * jnp.where(norm > radius, safe.divide(radius, norm), 1.0)


def propose(state: LearnerState, params, relax: float = 0.0):
    """Steps 1-2: the gradient step with its trust region ``r = rho sigma sqrt(8)``: (8,)."""
    radius = params.trust_region * params.exploration * math.sqrt(N_CONTROLS)
    return gradient_step(state.g, params.learning_rate, radius, relax)


def update(state: LearnerState, i, s, p_try, s_next, J, keep, params, config):
    """Steps 8-11: record stride ``i`` in the window and refit once it is full.

    Args:
      state: learner state before stride ``i``.
      i: () int, 0-based stride index.
      s, s_next: (5,) mid-stance states before and after the stride.
      p_try: (8,) controller tried; J: () sensed cost.
      keep: () bool; where True (a fallen walker) the window row is not overwritten.
      params: traced parameters; config: static configuration.

    Returns:
      ``(state, newest residual of the J model)``.
    """
    W = config.window
    pos = i % W
    row = jnp.where(keep, state.window.rows[pos], window_row(s, p_try, s_next, J))
    win = Window(jax.lax.dynamic_update_index_in_dim(state.window.rows, row, pos, 0))
    full = i + 1 > W
    g_fit, resid = fit_and_gradient(win.x, win.p, win.x_next, win.J, config.internal_model,
                                    full, pos)
    if config.prediction_error_gate:
        thr = params.prediction_error_threshold
        if config.relax:   # smooth gate on the scale of the threshold (an infinite one: open)
            fin = jnp.isfinite(thr) & (thr > 0)
            thr_s = jnp.where(fin, thr, 1.0)
            keep = rx.step(thr_s - jnp.abs(resid), config.relax, thr_s)
            g_fit = g_fit * jnp.where(fin, keep, jnp.where(thr > 0, 1.0, 0.0))
        else:
            g_fit = jnp.where(jnp.abs(resid) > thr, 0.0, g_fit)
    return LearnerState(jnp.where(full, g_fit, state.g), win), resid
