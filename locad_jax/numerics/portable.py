"""Forms that compute the same bits on every machine and in every program.

XLA's algebraic simplifier rewrites some expressions before code generation, and
what they become can depend on the CPU or on the program around them:

* ``a / sqrt(b)`` becomes ``a * rsqrt(b)``; on a CPU with AVX-512, XLA's float64
  ``rsqrt`` is the hardware estimate refined by two Newton steps, on an AVX2 CPU
  it is ``1 / sqrt``: different last bits. :func:`kept_sqrt` keeps the square
  root out of reach of that rewrite (an optimisation barrier: a select that
  changes no value is not enough, XLA proves it away where the argument is a
  ``maximum`` with a positive number), so the division stays a correctly
  rounded division.
* ``x / broadcast(d)`` becomes ``x * broadcast(1 / d)`` in a one-device program
  but not in a multi-device (``shard_map``) one. Divide by a broadcast vector by
  multiplying with its reciprocals, written out (``x * (1 / d)[:, None]``).
"""

import jax
import jax.numpy as jnp


def kept_sqrt(x):
    """``sqrt(x)`` that a following division cannot turn into ``rsqrt``; differentiable."""
    return jax.lax.optimization_barrier(jnp.sqrt(x))


def recip_sqrt(x):
    """``1 / sqrt(x)``, correctly rounded twice (square root, then division), on every CPU."""
    return 1.0 / kept_sqrt(x)
