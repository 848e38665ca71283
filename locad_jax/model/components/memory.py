"""Motor memory of controllers per context (slot ``memory``, component ``linear``).

``p_mem(c) = p_default + M (c - c0)`` and ``J_mem(c) = J0 + e . (c - c0)``
with slopes ``M`` (8, 2) and ``e`` (2,) learned by gradient descent on
``|p_good - p_mem|`` and ``|J - J_mem|``. Use of the memory is gated by a
truncated cosine tuning with the negative gradient (paper Fig. 1d). The
context (task parameters) is the ``context`` slot's component
(:mod:`locad_jax.model.components.contexts`: the belt speeds, or the added
foot masses); both are (2,), so ``M`` is (8, 2) and ``e`` (2,).
"""

from typing import NamedTuple

import jax.numpy as jnp

from ...numerics import portable, relax as rx, safe
from .. import constants as C
from ..component import Component, Record

FD_STEP = 1e-4


class MemoryState(NamedTuple):
    """State of the memory."""

    M: jnp.ndarray   # (8, 2) slope of the remembered controller in the context
    e: jnp.ndarray   # (2,) slope of the remembered cost in the context
    c: jnp.ndarray   # (2,) context sensed at the end of the last stride (belt speeds)


def init(c0) -> MemoryState:
    """Empty memory (zero slopes) at context ``c0`` (2,)."""
    return MemoryState(jnp.zeros((8, 2), jnp.float64), jnp.zeros(2, jnp.float64),
                       jnp.asarray(c0, jnp.float64))


def sense_context(value, z, params):
    """Step 13: the context sensed at a stride's end, ``value (1 + s_mult z)``: (2,)."""
    return value * (1.0 + params.energy_noise_mult * z)


class MemoryUse(NamedTuple):
    """Outcome of the memory step of one stride."""

    dm: jnp.ndarray          # (8,) step toward memory
    p_mem: jnp.ndarray       # (8,)
    J_mem: jnp.ndarray       # ()
    cos: jnp.ndarray         # () cosine of (p_mem - p_good) with -g (0 where undefined)
    cos_defined: jnp.ndarray  # () bool


def recall(M, e, c, p_default, J0, anchor=C.CONTEXT_ANCHOR):
    """Memory's controller (8,) and cost () at context ``c`` (2,) (``anchor``: the context's)."""
    dc = c - jnp.asarray(anchor)
    return p_default + M @ dc, J0 + jnp.dot(e, dc)


def use(state: MemoryState, p_good, g, p_default, params, last_J=None,
        anchor=C.CONTEXT_ANCHOR, relax: float = 0.0) -> MemoryUse:
    """Steps 3-4: memory step ``dm = rate_eff (p_mem - p_good)`` toward the recalled controller.

    ``rate_eff = alpha_m ((1 + cos)/2)^power``, 0 when ``cos < 0``, ``alpha_m``
    when the cosine with ``-g`` is undefined (0/0). With ``last_J`` given
    (energy gate), no step is taken when ``last_J < J_mem``. ``relax`` > 0:
    both switches smooth (:mod:`locad_jax.numerics.relax`).
    """
    rate, power = params.memory_rate, params.cosine_power
    pm, Jm = recall(state.M, state.e, state.c, p_default, params.nominal_energy, anchor)
    d = pm - p_good
    den = safe.norm(d) * safe.norm(g)
    defined = den > 0
    cos = safe.divide(jnp.dot(d, -g), den)
    tuning = portable.power(jnp.maximum((1.0 + cos) / 2.0, 0.0), power)  # cos >= -1 - eps
    if relax:
        tuned = rx.step(cos, relax) * rate * tuning
    else:
        tuned = jnp.where(cos < 0, 0.0, rate * tuning)
    r = jnp.where(defined, tuned, rate)
    if last_J is not None:
        if relax:   # last_J = inf before the first stride: the gate is open
            ok = jnp.isfinite(last_J)
            r = r * jnp.where(ok, rx.step(jnp.where(ok, last_J, 0.0) - Jm, relax,
                                          rx.cost_scale(params.nominal_energy)), 1.0)
        else:
            r = jnp.where(last_J < Jm, 0.0, r)
    return MemoryUse(dm=r * d, p_mem=pm, J_mem=Jm, cos=cos, cos_defined=defined)


def loss_gradients(M, e, c, p_good, J, p_default, J0, exact: bool, anchor=C.CONTEXT_ANCHOR):
    """Derivatives of ``|p_good - p_mem|`` in M (8, 2) and ``|J - J_mem|`` in e (2,).

    Forward differences with step 1e-4 on each entry (the release), or the
    exact derivative (``exact=True``; 0 where the norm is 0).
    """
    dc = c - jnp.asarray(anchor)
    pm, Jm = recall(M, e, c, p_default, J0, anchor)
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


def form(state: MemoryState, mu: MemoryUse, i, p_good, J, p_default, params, exact: bool,
         anchor=C.CONTEXT_ANCHOR, relax: float = 0.0):
    """Step 12: memory formation after stride ``i`` (only if ``i >= 1`` and the stride
    was better than remembered, ``J < J_mem``, or the memory pointed away, ``cos < 0``).
    ``relax`` > 0: both comparisons smooth, joined by a soft or (:mod:`locad_jax.numerics.relax`).

    Returns the state with new slopes (the context is unchanged).
    """
    dM, de = loss_gradients(state.M, state.e, state.c, p_good, J, p_default,
                            params.nominal_energy, exact, anchor)
    if relax:
        better = rx.step(mu.J_mem - J, relax, rx.cost_scale(params.nominal_energy))
        away = jnp.where(mu.cos_defined, rx.step(-mu.cos, relax), 0.0)
        rate = jnp.where(i >= 1, rx.soft_or(better, away), 0.0) * params.memory_formation_rate
    else:
        form = (i >= 1) & ((J < mu.J_mem) | (mu.cos_defined & (mu.cos < 0)))
        rate = jnp.where(form, params.memory_formation_rate, 0.0)
    return state._replace(M=state.M - rate * dM, e=state.e - rate * de)


def _init(params, start) -> MemoryState:
    return init(start.context.value)


def _recall(state: MemoryState, inputs, params):
    cfg = inputs.config
    return state, use(state, inputs.p_good, inputs.g, inputs.p_default, params,
                      inputs.last_J if cfg.energy_gate else None, inputs.anchor, cfg.relax)


def _update(state: MemoryState, inputs, params):
    cfg = inputs.config
    mem = form(state, inputs.used, inputs.i, inputs.p_good, inputs.J, inputs.p_default, params,
               cfg.memory_derivative == "exact", inputs.anchor, cfg.relax)
    return mem._replace(c=sense_context(inputs.context, inputs.z_context, params)), ()


def _record(state: MemoryState, inputs, params):
    used = inputs.outputs["recall"]
    return state, {"context": inputs.before.c, "memory_M": state.M, "memory_e": state.e,
                   "memory_cos": jnp.where(used.cos_defined, used.cos, jnp.nan)}


#: The release's memory: controllers and costs linear in the context, truncated cosine tuning.
COMPONENT = Component(
    "linear", "memory",
    hooks={"recall": _recall, "update": _update, "record": _record},
    init=_init,
    records=(
        Record("context", (2,), "as the context", "the context sensed at the end of the last "
               "stride (what the memory recalls at)"),
        Record("memory_M", (8, 2), "controller units per context unit",
               "the memory's controller slope M after the stride"),
        Record("memory_e", (2,), "cost units per context unit",
               "the memory's cost slope e after the stride"),
        Record("memory_cos", (), "non-dimensional", "cosine of the memory's direction with "
               "the negative gradient (NaN where undefined)"),
    ),
    doc="controllers and costs linear in the context (belt speeds), eqs. 3-4",
)
