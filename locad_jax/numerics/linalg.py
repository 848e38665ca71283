"""Small symmetric positive-definite solves, batched safely.

The learner solves one 12 x 12 system per participant and stride. Batched
by ``vmap`` these become one LAPACK call over the population, and jaxlib
splits such a call over its thread pool when it is large: each part is a
task, and the calling thread waits for them. With several host devices
(``--xla_force_host_platform_device_count``) every pool thread can end up
waiting so, with the tasks still queued: the run hangs (observed with 2
devices on 2 cores at 1,024 participants). :func:`spd_solve` therefore
splits a batched call into calls of at most :data:`CHUNK` matrices, each
below jaxlib's threshold for splitting, and the parallelism comes from the
devices instead. The values are those of one call (LAPACK works matrix by
matrix).
"""

import jax
import jax.numpy as jnp

#: Most matrices in one LAPACK call (jaxlib splits calls of over ~2e5 flops:
#: 347 Cholesky factorisations of 12 x 12, 277 solves with 5 right-hand sides).
CHUNK = 256


def _chunked(fn):
    """``fn`` of unbatched arrays, with a vmap rule that calls it on chunks of the batch."""
    f = jax.custom_batching.custom_vmap(fn)

    @f.def_vmap
    def rule(axis_size, in_batched, *args):
        args = [a if b else jnp.broadcast_to(a, (axis_size,) + a.shape)
                for a, b in zip(args, in_batched)]
        outs = [fn(*[a[i:i + CHUNK] for a in args]) for i in range(0, axis_size, CHUNK)]
        return (outs[0] if len(outs) == 1 else jnp.concatenate(outs)), True

    return f


@_chunked
def _factor(a):
    """Lower Cholesky factor of SPD ``a`` (..., n, n) (of its symmetric part)."""
    return jax.lax.linalg.cholesky(a)


@_chunked
def _solve(factor, b):
    """``(L L^T)^-1 b`` for lower ``factor`` (..., n, n) and ``b`` (..., n, m)."""
    y = jax.lax.linalg.triangular_solve(factor, b, left_side=True, lower=True)
    return jax.lax.linalg.triangular_solve(factor, y, left_side=True, lower=True,
                                           transpose_a=True)


def spd_solve(a, b):
    """``a^-1 b`` for symmetric positive-definite ``a`` (n, n) and ``b`` (n, m), by Cholesky.

    Differentiable in both arguments (implicitly, through ``a x = b``: the
    factorisation itself is not differentiated) and vmappable; batched, the
    LAPACK calls hold at most :data:`CHUNK` matrices (see the module's
    docstring).
    """
    factor = _factor(jax.lax.stop_gradient(a))
    return jax.lax.custom_linear_solve(lambda x: a @ x, b, lambda _, r: _solve(factor, r),
                                       symmetric=True)


def small_solve(a, b):
    """``a^-1 b`` for a small square ``a`` (n, n) and ``b`` (n,): Gaussian elimination
    with partial pivoting, unrolled (n static).

    For the learner's 4 x 4 system (eq. 7) this is a few fused elementwise
    loops instead of three LAPACK calls (LU and two triangular solves) per
    stride; the pivots are LAPACK's (the largest remaining entry of the
    column), so the accuracy is ``getrf``'s. Differentiable and vmappable.
    """
    n = a.shape[0]
    m = jnp.concatenate([a, b[:, None]], axis=1)             # (n, n + 1)
    rows = jnp.arange(n)
    for k in range(n - 1):
        p = k + jnp.argmax(jnp.abs(m[k:, k]))
        top, piv = m[k], m[p]
        m = jnp.where((rows == p)[:, None], top[None, :], m)
        m = jnp.where((rows == k)[:, None], piv[None, :], m)
        f = jnp.where(rows > k, m[:, k] / m[k, k], 0.0)
        m = m - f[:, None] * m[k][None, :]
    x = [None] * n
    for i in reversed(range(n)):
        acc = m[i, n]
        for j in range(i + 1, n):
            acc = acc - m[i, j] * x[j]
        x[i] = acc / m[i, i]
    return jnp.stack(x)
