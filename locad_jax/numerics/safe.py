"""Numerics safe under differentiation: no NaN gradients at the singular points."""

import jax.numpy as jnp


def norm(x, axis=-1):
    """Euclidean norm whose gradient at 0 is 0 (``sqrt`` alone gives NaN there)."""
    sq = jnp.sum(x * x, axis=axis)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def divide(a, b):
    """``a / b`` where ``b != 0``, else 0, with finite gradients."""
    ok = b != 0
    return jnp.where(ok, a / jnp.where(ok, b, 1.0), 0.0)
