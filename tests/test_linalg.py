"""The learner's small solves (:mod:`locad_jax.numerics.linalg`) against LAPACK and numpy."""

import jax
import jax.numpy as jnp
import numpy as np

import locad_jax  # noqa: F401  (float64)
from locad_jax.numerics import linalg


def _spd(rng, batch, n=12, m=5):
    Z, Y = rng.normal(size=(batch, 30, n)), rng.normal(size=(batch, 30, m))
    return (jnp.asarray(np.einsum("bki,bkj->bij", Z, Z)),
            jnp.asarray(np.einsum("bki,bkj->bij", Z, Y)))


def test_spd_solve_is_lapacks_cholesky_solve_to_rounding_and_calls_no_library():
    G, R = _spd(np.random.default_rng(0), 600)
    ours = jax.jit(jax.vmap(linalg.spd_solve))
    ref = jax.vmap(lambda a, b: jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a), b))
    # Both are backward stable: |x - x_ref| / |x| <= c n cond(G) eps, with cond(G) of
    # these Wishart(30, 12) matrices below ~1e3 and c n ~ 12: about 3e-12.
    x, x_ref = ours(G, R), ref(G, R)
    scale = np.abs(np.asarray(x_ref)).max(axis=(1, 2), keepdims=True)
    assert np.max(np.abs(np.asarray(x) - np.asarray(x_ref)) / scale) < 1e-11
    hlo = ours.lower(G, R).compile().as_text()
    assert "custom-call" not in hlo and "rsqrt" not in hlo      # no LAPACK, no estimate


def test_a_rows_solution_does_not_depend_on_its_batch():
    G, R = _spd(np.random.default_rng(3), 40)
    batched = jax.jit(jax.vmap(linalg.spd_solve))(G, R)
    for i in (0, 17, 39):
        np.testing.assert_array_equal(jax.jit(linalg.spd_solve)(G[i], R[i]), batched[i])


def test_spd_solve_differentiates_like_a_linear_solve():
    rng = np.random.default_rng(1)
    a, b = jnp.asarray(rng.normal(size=(12, 12))), jnp.asarray(rng.normal(size=(12, 5)))

    def loss(solve):
        return lambda a, b: jnp.sum(solve(a @ a.T + 3 * jnp.eye(12), b) ** 2)

    for ours, ref in ((jax.grad(loss(linalg.spd_solve), (0, 1))(a, b),
                       jax.grad(loss(jnp.linalg.solve), (0, 1))(a, b)),
                      (jax.jvp(loss(linalg.spd_solve), (a, b), (a, b))[1],
                       jax.jvp(loss(jnp.linalg.solve), (a, b), (a, b))[1])):
        for x, y in zip(jax.tree_util.tree_leaves(ours), jax.tree_util.tree_leaves(ref)):
            # Both backward stable on a a^T + 3 I (cond 11): n cond eps ~ 3e-14 per solve, the
            # gradient two solves; 1e-10 is a loose bound, ~1000x that.
            np.testing.assert_allclose(x, y, rtol=1e-10)


def test_small_solve_pivots_like_lapack():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(500, 4, 4))
    A[:, 0, 0] = 1e-13                          # needs a row exchange
    b = rng.normal(size=(500, 4))
    x = jax.jit(jax.vmap(linalg.small_solve))(jnp.asarray(A), jnp.asarray(b))
    # Partial pivoting like getrf: error <= c n cond eps, cond <= 1.3e3 over these 500
    # systems: ~1e-12 relative; rtol 1e-9 is ~1000x that, atol for the small entries.
    np.testing.assert_allclose(x, np.linalg.solve(A, b[..., None])[..., 0], rtol=1e-9, atol=1e-12)
    g = jax.grad(lambda a: jnp.sum(linalg.small_solve(a, jnp.asarray(b[0])) ** 2))(jnp.asarray(A[0]))
    g_ref = jax.grad(lambda a: jnp.sum(jnp.linalg.solve(a, jnp.asarray(b[0])) ** 2))(jnp.asarray(A[0]))
    # The gradient of A[0] (cond 12) goes through two solves: ~1e-13; 1e-8 is loose.
    np.testing.assert_allclose(g, g_ref, rtol=1e-8)
