"""The stride loop: one participant's run, scanned over strides (the one loop of the package).

:func:`run` scans :func:`locad_jax.model.stride.stride` over
``config.n_strides`` strides from a carry, keeping every
``config.record_every``-th stride's records. The noise comes from the
participant's key (drawn :data:`NOISE_BLOCK` strides at a time, the same
draws as one by one: ``fold_in(key, stride)``) or from explicit arrays. With
``checkpoint`` the scan runs in blocks of that many strides whose bodies are
checkpointed (``jax.checkpoint``): under ``jax.grad`` the backward pass keeps
one carry per block and recomputes a block's strides, so memory grows with
``n_strides / checkpoint + checkpoint``. ``simulate``, ``simulate_population``,
the gradients, the gait analysis, fitting and the runner all run through it
(vmapped over participants in :mod:`locad_jax.population.simulation`).
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..model import noise as noise_mod
from ..model.stride import Carry, init_carry, stride
from ..numerics import lazy

#: Strides of noise drawn at once from a participant's key. JAX's CPU random bits are a
#: loop; drawn for 32 strides at a time it runs once per 32 strides, not twice per stride.
NOISE_BLOCK = 32


class SimResult(NamedTuple):
    """Output of a simulation (a leading participant axis for a population).

    Attributes:
      records: dict of per-stride arrays, (R, ...) with R recorded strides.
      stride: (R,) 0-based index of each recorded stride.
      fallen: () bool, whether the walker fell.
      fall_stride: () int, 0-based stride of the fall (-1: none).
      carry: final :class:`~locad_jax.model.stride.Carry` (pass it back to continue the run).
    """

    records: dict
    stride: jnp.ndarray
    fallen: jnp.ndarray
    fall_stride: jnp.ndarray
    carry: Carry


def run(key, params, schedule, p_default, carry, noise, config, checkpoint: int | None = None,
        step=stride) -> SimResult:
    """Scan ``config.n_strides`` strides from ``carry`` (one participant; None: the start).

    Args:
      key: the participant's key, or None with explicit ``noise``.
      params: prepared parameters (float64 arrays).
      schedule: the belt schedule (float64).
      p_default: (8,) the default controller.
      carry: a :class:`Carry` to continue from, or None.
      noise: explicit draws (n_strides, ...), or None.
      config: resolved static configuration.
      checkpoint: strides per checkpointed block (a multiple of
        ``config.record_every``), or None: one plain scan.
      step: the stride function (:func:`locad_jax.model.stride.stride`; another in tests).
    """
    if carry is None:
        carry = init_carry(schedule, config, p_default, params)
    n, k = config.n_strides, config.record_every
    n_extra = config.learner_controls
    nb = -(-n // k)
    start = carry.i
    end = start + n
    blocks = None
    if noise is not None:
        pad = nb * k - n
        blocks = jax.tree_util.tree_map(
            lambda a: jnp.concatenate([a, jnp.zeros((pad,) + a.shape[1:], a.dtype)])
            .reshape((nb, k) + a.shape[1:]), noise)

    def draws(c, drawn, zs, j):
        """The stride's draws, and the block of draws from the key (refilled every
        :data:`NOISE_BLOCK` strides from the run's start)."""
        if zs is not None:
            return jax.tree_util.tree_map(lambda a: a[j], zs), drawn
        off = (c.i - start) % NOISE_BLOCK
        drawn = lazy.when(off == 0, lambda: jax.vmap(
            lambda d: noise_mod.draw(key, c.i + d, n_extra))(
            jnp.arange(NOISE_BLOCK, dtype=c.i.dtype)), drawn)
        return jax.tree_util.tree_map(lambda a: a[off], drawn), drawn

    def block(state, zs):
        """One recorded stride and the ``k - 1`` unrecorded ones after it."""
        c, drawn = state
        z, drawn = draws(c, drawn, zs, 0)
        c, rec = step(c, z, params, schedule, p_default, config)

        def inner(j, state):
            c, drawn = state
            z, drawn = draws(c, drawn, zs, j)
            c2, _ = step(c, z, params, schedule, p_default, config)
            return jax.tree_util.tree_map(lambda a, b: jnp.where(c.i < end, a, b), c2, c), drawn

        return jax.lax.fori_loop(1, k, inner, (c, drawn)), rec

    drawn = None if noise is not None else noise_mod.from_flat(
        jnp.zeros((NOISE_BLOCK, noise_mod.N_DRAWS), jnp.float64))
    if noise is None and n_extra:
        drawn = drawn._replace(extra=jnp.zeros((NOISE_BLOCK, n_extra), jnp.float64))
    state = (carry, drawn)
    if checkpoint is None:
        state, recs = jax.lax.scan(block, state, blocks, length=nb)
    else:
        state, recs = _checkpointed(block, state, blocks, nb, checkpoint // k)
    strides = start + k * jnp.arange(nb, dtype=jnp.int32)
    carry = state[0]
    return SimResult(recs, strides, carry.fallen, carry.fall_stride, carry)


def _checkpointed(block, state, blocks, nb: int, size: int):
    """``lax.scan(block, state, blocks, length=nb)`` in checkpointed groups of ``size``."""
    groups, rem = divmod(nb, size)

    def scan(state, zs, length):
        return jax.lax.scan(block, state, zs, length=length)

    def part(lo, hi, shape):
        if blocks is None:
            return None
        return jax.tree_util.tree_map(lambda a: a[lo:hi].reshape(shape + a.shape[1:]), blocks)

    parts = []
    if groups:
        body = jax.checkpoint(functools.partial(scan, length=size))
        state, recs = jax.lax.scan(body, state, part(0, groups * size, (groups, size)),
                                   length=groups)
        parts.append(jax.tree_util.tree_map(
            lambda a: a.reshape((groups * size,) + a.shape[2:]), recs))
    if rem:
        state, recs = jax.checkpoint(functools.partial(scan, length=rem))(
            state, part(groups * size, nb, (rem,)))
        parts.append(recs)
    recs = parts[0] if len(parts) == 1 else jax.tree_util.tree_map(
        lambda a, b: jnp.concatenate([a, b]), *parts)
    return state, recs
