"""Motor memory of controllers per context (belt speeds), linear in context.

``p_mem(c) = p_default + M (c - c0)`` and ``J_mem(c) = J0 + e . (c - c0)``
with slopes ``M`` (8, 2) and ``e`` (2,) learned by gradient descent on
``|p_good - p_mem|`` and ``|J - J_mem|``. Use of the memory is gated by a
truncated cosine tuning with the negative gradient (paper Fig. 1d). The
context is this module's extension point: anything with a (2,) vector.
"""

from typing import NamedTuple

import jax.numpy as jnp

from . import constants as C
from . import safe

FD_STEP = 1e-4


class MemoryUse(NamedTuple):
    """Outcome of the memory step of one stride."""

    dm: jnp.ndarray          # (8,) step toward memory
    p_mem: jnp.ndarray       # (8,)
    J_mem: jnp.ndarray       # ()
    cos: jnp.ndarray         # () cosine of (p_mem - p_good) with -g (0 where undefined)
    cos_defined: jnp.ndarray  # () bool


def recall(M, e, c, p_default, J0):
    """Memory's controller (8,) and cost () at context ``c`` (2,)."""
    dc = c - jnp.asarray(C.CONTEXT_ANCHOR)
    return p_default + M @ dc, J0 + jnp.dot(e, dc)


def use(M, e, c, p_good, g, p_default, J0, rate, power, last_J=None):
    """Memory step ``dm = rate_eff (p_mem - p_good)`` (MODEL.md step 4).

    ``rate_eff = rate ((1 + cos)/2)^power``, 0 when ``cos < 0``, ``rate``
    when the cosine is undefined (0/0). With ``last_J`` given (energy gate),
    no step is taken when ``last_J < J_mem``.
    """
    pm, Jm = recall(M, e, c, p_default, J0)
    d = pm - p_good
    den = safe.norm(d) * safe.norm(g)
    defined = den > 0
    cos = safe.divide(jnp.dot(d, -g), den)
    tuned = jnp.where(cos < 0, 0.0, rate * ((1.0 + cos) / 2.0) ** power)
    r = jnp.where(defined, tuned, rate)
    if last_J is not None:
        r = jnp.where(last_J < Jm, 0.0, r)
    return MemoryUse(dm=r * d, p_mem=pm, J_mem=Jm, cos=cos, cos_defined=defined)


def loss_gradients(M, e, c, p_good, J, p_default, J0, exact: bool):
    """Derivatives of ``|p_good - p_mem|`` in M (8, 2) and ``|J - J_mem|`` in e (2,).

    Forward differences with step 1e-4 on each entry (the release), or the
    exact derivative (``exact=True``; 0 where the norm is 0).
    """
    dc = c - jnp.asarray(C.CONTEXT_ANCHOR)
    pm, Jm = recall(M, e, c, p_default, J0)
    r = p_good - pm
    q = J - Jm
    if exact:
        dM = -safe.divide(r, safe.norm(r))[:, None] * dc[None, :]
        de = -jnp.sign(q) * dc
        return dM, de
    h = FD_STEP
    # Entry (j, k) of M shifts p_mem by h dc_k in component j.
    eye = jnp.eye(r.shape[0])
    shifted = r[None, None, :] - h * dc[None, :, None] * eye[:, None, :]   # (8, 2, 8)
    dM = (safe.norm(shifted) - safe.norm(r)) / h
    de = (jnp.abs(q - h * dc) - jnp.abs(q)) / h
    return dM, de
