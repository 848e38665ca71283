"""The reinforcement learner (slot ``learner``, component ``least_squares``): eqs. 5-7.

Over the last ``W`` strides the learner fits, by ordinary least squares with
a constant column, the dynamics model ``x' = A x + B p + C`` and the
performance model ``J = F x + G p + H`` (``x`` is the mid-stance state
without its first entry, theta, which is ~0 and would make the fit
singular), and descends the asymptotic gradient ``g = (F (I-A)^-1 B + G)^T``.

The fit needs only the window's mean and centred second moment
(:class:`Moments`); they are slid by one row per stride (:func:`slide`) and
computed afresh every ``W`` strides (:func:`refresh`), which keeps them
within ~1e-12 of the direct ones (``tests/test_learner_moments.py``). The
inverse of the regressors' block of the second moment is slid with them (three
Sherman-Morrison steps, :func:`slide_inverse`) and factored afresh at the same
strides (:func:`gram_inverse`); the fit multiplies by it and refines the product
once against the moments (:func:`fit`), as accurate as the direct solve and a
fraction of its work.
"""

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ...numerics import lazy, linalg, relax as rx, safe
from ..component import Component, Record
from ..hooks import Proposal

#: Entries of the state used by the internal models: s without theta.
STATE_DIMS = 4
N_CONTROLS = 8
#: Entries of a window row without devices' learner entries: x_i (4), p_try,i (8),
#: x_{i+1} (4), J_i (1). A device with ``learner_states`` k_s and ``learner_controls``
#: k_c (:class:`~locad_jax.model.component.Component`) widens x by k_s and p by k_c.
ROW = 17


def dims(config):
    """``(n_x, n_p)``: the learner's state and control sizes under ``config`` (static)."""
    return STATE_DIMS + config.learner_states, N_CONTROLS + config.learner_controls


class Window(NamedTuple):
    """Ring buffer of the last W strides' records; stride i is in row ``i % W``.

    One (W, 2 n_x + n_p + 1) array (a single in-place update per stride), read by name;
    (W, 17) without devices' learner entries.
    """

    rows: jnp.ndarray     # (W, 2 n_x + n_p + 1): x_i | p_try,i | x_{i+1} | J_i

    def x(self, n_x: int = STATE_DIMS):        # (W, n_x) mid-stance state x_i (s without theta)
        return self.rows[:, :n_x]

    def p(self, n_x: int = STATE_DIMS):        # (W, n_p) controller tried, p_try,i
        return self.rows[:, n_x:-1 - n_x]

    def x_next(self, n_x: int = STATE_DIMS):   # (W, n_x) next mid-stance state x_{i+1}
        return self.rows[:, -1 - n_x:-1]

    @property
    def J(self):          # (W,) sensed cost J_i
        return self.rows[:, -1]


def window_row(s, p_try, s_next, J_i):
    """The (2 n_x + n_p + 1,) row of one stride ((17,) without devices' entries)."""
    return jnp.concatenate([s[1:], p_try, s_next[1:], jnp.reshape(J_i, (1,))])


class Moments(NamedTuple):
    """Mean and centred second moment of the window's rows.

    Kept up to date stride by stride (:func:`slide`): each stride replaces
    one row, which changes the moments by a rank-3 correction in centred
    coordinates, so no product over the whole window is formed again.
    """

    mean: jnp.ndarray     # (17,) mean row
    m2: jnp.ndarray       # (17, 17) sum over rows of (r - mean)(r - mean)^T


def moments(rows) -> Moments:
    """The moments of ``rows`` (W, k), computed directly (two passes)."""
    mean = jnp.mean(rows, axis=0)
    c = rows - mean[None, :]
    return Moments(mean, c.T @ c)


def slide(m: Moments, old, new, rows) -> Moments:
    """Moments of the window ``rows`` (W, k) after its row ``old`` (k,) was replaced
    by ``new`` (k,); ``m`` are the moments before.

    With ``a = new - mean``, ``b = old - mean`` and ``d = new - old``:
    ``m2' = m2 + a a^T - b b^T - d d^T / W``, exact in exact arithmetic. Each
    term is a difference from the window's mean, so its rounding is ``eps``
    times the rows' spread about the mean, not their size. The update is
    sensitive to error in the mean (to first order, times the rows' change),
    so the new mean is the old one plus the mean of the rows' differences
    from it (rounding ``eps`` of the mean once, not ``W`` times).
    """
    a, b, d = new - m.mean, old - m.mean, new - old
    m2 = m.m2 + jnp.outer(a, a) - jnp.outer(b, b) - jnp.outer(d, d) / rows.shape[0]
    return Moments(m.mean + jnp.mean(rows - m.mean[None, :], axis=0), m2)


@jax.custom_jvp
def refresh(m: Moments, rows, due) -> Moments:
    """``moments(rows)`` where ``due`` (() bool), else ``m``.

    The direct moments are computed only when due (:func:`locad_jax.numerics.lazy.when`:
    under ``vmap`` when any participant is due; they share the stride index,
    so all are due at the same strides). Its derivative is that of the select.
    """
    return lazy.when(due, moments, m, rows)


@refresh.defjvp
def _refresh_jvp(primals, tangents):
    m, rows, due = primals
    return jax.jvp(lambda m, rows: jax.tree_util.tree_map(
        lambda x, y: jnp.where(due, x, y), moments(rows), m), (m, rows), tangents[:2])


#: A Sherman-Morrison step whose denominator keeps less than this fraction of its
#: terms' size (cancellation) is not trusted: the inverse is factored afresh instead
#: (far below the fractions the model's runs show: docs/MODEL.md).
SLIDE_TOLERANCE = 1e-6


def _scale(m: Moments, n_z: int):
    """(n_z,) the regressors' root sums of squares about the mean (1 where 0): the
    scaling to a unit diagonal."""
    var = jnp.diagonal(m.m2)[:n_z]
    pos = var > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, var, 1.0)), 1.0)


def gram_inverse(m: Moments, n_z: int):
    """The inverse (n_z, n_z) of the regressors' block ``m.m2[:n_z, :n_z]``, by a
    Cholesky factorisation of the block scaled to a unit diagonal (:func:`_scale`)."""
    inv = 1.0 / _scale(m, n_z)
    lhs = m.m2[:n_z, :n_z] * inv[:, None] * inv[None, :]
    return linalg.cholesky_solve(lhs, jnp.eye(n_z)) * inv[:, None] * inv[None, :]


def _product(a, b):
    """``a @ b`` for small matrices as one elementwise product and sum (under ``vmap`` a
    fused loop; XLA's batched dot of 12 x 12 blocks is several times slower)."""
    return jnp.sum(a[:, :, None] * b[None, :, :], axis=1)


def slide_inverse(inverse, m: Moments, old, new, n_z: int, W: int):
    """``inverse`` of the regressors' block after :func:`slide` replaced row ``old`` by
    ``new`` (k,) in a window of ``W`` rows (``m``: the moments before), and whether
    every step held (() bool).

    :func:`slide`'s change ``a a^T - b b^T - d d^T / W`` in three Sherman-Morrison
    steps, ``P <- P - (P u)(P u)^T / (1/sigma + u^T P u)``; each intermediate matrix
    is a positive-definite second moment (``m2' + d d^T / W`` after the second step),
    so a step fails only where the window itself turns singular: then its
    denominator cancels (below :data:`SLIDE_TOLERANCE`) or is not finite.
    """
    a, b, d = (new - m.mean)[:n_z], (old - m.mean)[:n_z], (new - old)[:n_z]
    ok = jnp.asarray(True)
    for u, c in ((a, 1.0), (b, -1.0), (d, -float(W))):      # c = 1 / sigma
        pu = _product(inverse, u[:, None])[:, 0]
        q = jnp.sum(u * pu)
        den = c + q
        ok = ok & (jnp.abs(den) >= SLIDE_TOLERANCE * (abs(c) + jnp.abs(q)))
        inverse = inverse - jnp.outer(pu, pu) / den
    return inverse, ok


class LearnerState(NamedTuple):
    """State of the learner."""

    g: jnp.ndarray        # (n_p,) gradient estimate (0 until the window is full)
    window: Window
    moments: Moments      # of window.rows
    inverse: jnp.ndarray  # (n_z, n_z) about gram_inverse(moments), n_z = n_x + n_p (identity until full)


def init(window: int, n_x: int = STATE_DIMS, n_p: int = N_CONTROLS) -> LearnerState:
    """Zero gradient and an empty window of ``window`` strides (state and control sizes
    ``n_x``, ``n_p``: :func:`dims`)."""
    z = lambda *shape: jnp.zeros(shape, jnp.float64)  # noqa: E731
    row = 2 * n_x + n_p + 1
    return LearnerState(z(n_p), Window(z(window, row)), Moments(z(row), z(row, row)),
                        jnp.eye(n_x + n_p))


def from_window(g, rows) -> LearnerState:
    """A learner state with gradient ``g`` (n_p,) and a full window ``rows`` (W, 2 n_x + n_p + 1)."""
    m = moments(rows)
    n_z = rows.shape[1] - 1 - (rows.shape[1] - 1 - g.shape[0]) // 2
    return LearnerState(g, Window(rows), m, gram_inverse(m, n_z))


def fit(m: Moments, newest, n_z: int, valid=True, inverse=None):
    """Least-squares coefficients of the last ``k - n_z`` columns on the first ``n_z``
    (with an intercept), from the rows' moments.

    The centring absorbs the constant column exactly. Without ``inverse`` the
    regressors are scaled to unit norm and the normal equations solved by a
    Cholesky factorisation (:func:`locad_jax.numerics.linalg.spd_solve`). With it
    (the learner's :func:`slide_inverse`), ``beta = P M_zy`` refined once,
    ``beta += P (M_zy - M_zz beta)``: the refinement takes the product's error from
    ``P``'s to ``||I - P M_zz||`` times that, so the result is as accurate as the
    direct solve (docs/MODEL.md; ``tests/test_learner_moments.py``). ``P`` is a
    preconditioner only: derivatives flow through the moments (to first order exactly
    those of the solve). Either way the error (~cond^2 eps, ~1e-8 relative at the
    collinear strides after a split) is far below the learner's sensitivity.

    Args:
      m: moments of the rows (:class:`Moments`).
      newest: (k,) the newest row (for its residual).
      n_z: static number of regressors.
      valid: () bool; where False (window not yet full) the fit is replaced
        by a harmless identity system (zero coefficients), so that no NaN enters
        gradients.
      inverse: optional (n_z, n_z) approximate inverse of ``m.m2[:n_z, :n_z]``.

    Returns:
      ``(beta (n_z, m), intercept (m,), newest residual (m,))``.
    """
    zm, ym = m.mean[:n_z], m.mean[n_z:]
    if inverse is None:
        scale = _scale(m, n_z)
        inv = 1.0 / scale         # a product with reciprocals (numerics.portable)
        lhs = jnp.where(valid, m.m2[:n_z, :n_z] / (scale[:, None] * scale[None, :]), jnp.eye(n_z))
        rhs = jnp.where(valid, m.m2[:n_z, n_z:] * inv[:, None], 0.0)
        beta = linalg.spd_solve(lhs, rhs) * inv[:, None]
    else:
        P = jax.lax.stop_gradient(inverse)
        Mzz, Mzy = m.m2[:n_z, :n_z], m.m2[:n_z, n_z:]
        beta = _product(P, Mzy)
        beta = jnp.where(valid, beta + _product(P, Mzy - _product(Mzz, beta)), 0.0)
    return beta, ym - zm @ beta, (newest[n_z:] - ym) - (newest[:n_z] - zm) @ beta


def least_squares(Z, Y, valid=True, newest=-1):
    """Least-squares coefficients of ``Y ~ Z beta + intercept`` (:func:`fit` of their moments).

    Args:
      Z: (W, n) regressors (no constant column).
      Y: (W, m) targets.
      valid: () bool (see :func:`fit`).
      newest: row of the newest record (for its residual).

    Returns:
      ``(beta (n, m), intercept (m,), newest residual (m,))``.
    """
    rows = jnp.concatenate([Z, Y], axis=1)
    return fit(moments(rows), rows[newest], Z.shape[1], valid)


def asymptotic_gradient(A, B, F, G, internal_model: bool):
    """Gradient of the steady-state cost (eq. 7): (n_p,).

    Args:
      A: (n_x, n_x), B: (n_x, n_p) dynamics model; F: (n_x,), G: (n_p,) cost model
      (n_x = 4, n_p = 8 without devices' learner entries).
      internal_model: static; False returns G (one-stride gradient).
    """
    if not internal_model:
        return G
    z = linalg.small_solve((jnp.eye(A.shape[0]) - A).T, F)
    return B.T @ z + G


def model_gradient(beta, internal_model: bool):
    """The gradient (n_p,) from the fitted coefficients ``beta`` (n_x + n_p, n_x + 1) of
    ``[x_next | J]`` on ``[x | p]`` (:func:`asymptotic_gradient`; (12, 5) without devices'
    learner entries)."""
    nx = beta.shape[1] - 1
    A, B = beta[:nx, :nx].T, beta[nx:, :nx].T
    F, G = beta[:nx, nx], beta[nx:, nx]
    return asymptotic_gradient(A, B, F, G, internal_model)


def gradient_step(g, learning_rate, radius, relax: float = 0.0):
    """``-alpha g``, rescaled to length ``radius`` if longer (trust region).

    ``relax`` > 0: the smooth clip :func:`locad_jax.numerics.relax.clip_factor`.
    """
    dg = -learning_rate * g
    norm = safe.norm(dg)
    if relax:
        return dg * rx.clip_factor(norm, radius, relax)
    return dg * jnp.where(norm > radius, safe.divide(radius, norm), 1.0)


def propose(state: LearnerState, params, relax: float = 0.0):
    """Steps 1-2: the gradient step with its trust region ``r = rho sigma sqrt(8)``: (n_p,).

    The radius is the release's for its 8 controls whatever devices add to them (a
    device's tuned controls share the step's length with the walker's).
    """
    radius = params.trust_region * params.exploration * math.sqrt(N_CONTROLS)
    return gradient_step(state.g, params.learning_rate, radius, relax)


def update(state: LearnerState, i, s, p_try, s_next, J, keep, params, config):
    """Steps 8-11: record stride ``i`` in the window and refit once it is full.

    Args:
      state: learner state before stride ``i``.
      i: () int, 0-based stride index.
      s, s_next: (1 + n_x,) mid-stance states before and after the stride (theta first,
        dropped; devices' learner entries last).
      p_try: (n_p,) controller tried; J: () sensed cost.
      keep: () bool; where True (a fallen walker) the window row is not overwritten.
      params: traced parameters; config: static configuration.

    Returns:
      ``(state, newest residual of the J model)``.
    """
    W = config.window
    pos = i % W
    old = state.window.rows[pos]
    row = jnp.where(keep, old, window_row(s, p_try, s_next, J))
    win = Window(jax.lax.dynamic_update_index_in_dim(state.window.rows, row, pos, 0))
    # moments: slid every stride, computed afresh once the whole window has been replaced
    due = pos == W - 1
    mom = refresh(slide(state.moments, old, row, win.rows), win.rows, due)
    full = i + 1 > W
    n_x = s.shape[0] - 1
    n_z = n_x + p_try.shape[0]
    # their regressors' inverse likewise (no derivative: a preconditioner), and afresh
    # where a step failed; identity until the window is first full
    stop = jax.lax.stop_gradient
    P, ok = slide_inverse(stop(state.inverse), stop(state.moments), stop(old), stop(row), n_z, W)
    P = jnp.where(full, P, state.inverse)
    P = lazy.when(due | (full & ~ok), lambda m: gram_inverse(m, n_z), P, stop(mom))
    beta, _, res = fit(mom, row, n_z, full, P)
    g_fit, resid = model_gradient(beta, config.internal_model), res[n_x]
    if config.prediction_error_gate:
        thr = params.prediction_error_threshold
        if config.relax:   # smooth gate on the scale of the threshold (an infinite one: open)
            fin = jnp.isfinite(thr) & (thr > 0)
            thr_s = jnp.where(fin, thr, 1.0)
            keep = rx.step(thr_s - jnp.abs(resid), config.relax, thr_s)
            g_fit = g_fit * jnp.where(fin, keep, jnp.where(thr > 0, 1.0, 0.0))
        else:
            g_fit = jnp.where(jnp.abs(resid) > thr, 0.0, g_fit)
    return LearnerState(jnp.where(full, g_fit, state.g), win, mom, P), resid


def _propose(state: LearnerState, inputs, params):
    return state, Proposal(propose(state, params, inputs.config.relax), state.g)


def _update(state: LearnerState, inputs, params):
    new, resid = update(state, inputs.i, inputs.s, inputs.p_try, inputs.s_next, inputs.J,
                        inputs.stop, params, inputs.config)
    return new, resid


def _record(state: LearnerState, inputs, params):
    return state, {"grad": state.g[:N_CONTROLS]}


#: The release's learner: rolling least squares over ``Config.window`` strides, the
#: asymptotic gradient through the internal model (eq. 7), a trust-region step.
COMPONENT = Component(
    "least_squares", "learner",
    hooks={"propose": _propose, "update": _update, "record": _record},
    init=lambda params, start: init(start.config.window, *dims(start.config)),
    keeps_when_stopped=("window",),
    records=(Record("grad", (N_CONTROLS,), "cost units per controller unit",
                    "the learner's gradient estimate after the stride (0 until the window is "
                    "full), with respect to the walker's 8 controls"),),
    doc="rolling least squares over the last W strides, eq. 7's asymptotic gradient",
)
