"""The learner's small linear solves, written in XLA's own operations.

No LAPACK: jaxlib's LAPACK is scipy's OpenBLAS, which picks its kernels by CPU
(Haswell, Zen, SkylakeX, ...), and their summation orders differ, so the same
factorisation gave different last bits on different x86-64 CPUs. Written out,
each entry is computed in one fixed order, the same on every machine.
"""

import jax
import jax.numpy as jnp

from .portable import kept_sqrt


def cholesky_solve(a, b):
    """``a^-1 b`` for SPD ``a`` (n, n) and ``b`` (n, m) by Cholesky, ``a = L L^T``.

    One loop over the pivots factors ``a`` and solves ``L y = b`` together, on
    ``[a | b]``: pivot ``j`` scales row ``j`` by ``1 / L_jj`` (giving row ``j`` of
    ``L^T`` and ``y_j``) and subtracts ``L_rj`` times it from each row ``r`` below. A
    second loop solves ``L^T x = y`` from the last row up. Each iteration is one
    elementwise pass (the new row is put in place by a select, not a scatter: one pass
    over the matrix fewer). Not unrolled: XLA would fuse the pivots into one another
    and recompute each entry many times. Every entry's updates come in a fixed order
    (pivot by pivot), whatever the batch or the machine; the floating-point
    operations are those of an unblocked LAPACK factorisation and triangular solves
    (``dpotf2``, ``dtrsm``), so is the error bound.
    """
    n = a.shape[-1]
    rows = jnp.arange(n)

    def pivot(j, carry):
        g, inv = carry
        r = 1.0 / kept_sqrt(g[j, j])
        row = g[j] * r
        below = jnp.where(rows > j, g[:, j] * r, 0.0)
        g = jnp.where((rows == j)[:, None], row[None, :], g - below[:, None] * row[None, :])
        return g, jnp.where(rows == j, r, inv)

    g, inv = jax.lax.fori_loop(0, n, pivot, (jnp.concatenate([a, b], axis=1),
                                             jnp.zeros(n, a.dtype)))

    def back(t, carry):
        y, x = carry
        i = n - 1 - t
        xi = y[i] * inv[i]
        return (y - jnp.where(rows < i, g[:, i], 0.0)[:, None] * xi[None, :],
                jnp.where((rows == i)[:, None], xi[None, :], x))

    return jax.lax.fori_loop(0, n, back, (g[:, n:], jnp.zeros_like(b)))[1]


def spd_solve(a, b):
    """``a^-1 b`` for symmetric positive-definite ``a`` (n, n) and ``b`` (n, m)
    (:func:`cholesky_solve`).

    Differentiable in both arguments (implicitly, through ``a x = b``: the
    factorisation itself is not differentiated) and vmappable.
    """
    a0 = jax.lax.stop_gradient(a)
    return jax.lax.custom_linear_solve(lambda x: a @ x, b, lambda _, r: cholesky_solve(a0, r),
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
