"""The learner's window moments, kept up to date stride by stride, against a direct fit.

The learner no longer forms the window's Gram matrix every stride: it slides
the mean and centred second moment (:func:`locad_jax.model.components.learner.slide`). These
tests bound the rounding this accumulates, on synthetic rows like the
learner's (offset far larger than the spread, with jumps) and on a real run
through the nearly collinear strides after the split, where the fit is
worst conditioned and the gradient estimate largest.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import locad_jax as lj
from locad_jax.model.components import learner
from locad_jax.workflows.protocols import CLASSIC_SPLIT_BELT


def test_sliding_moments_stay_the_direct_ones_over_ten_thousand_strides():
    """Rows like the learner's (offset 1, spread 1e-4) with a transient of 0.05, slid and
    refreshed as the learner does: the second moment stays within 1e-11 of the direct one,
    relative to its size, at every stride (the direct one's own error is ~1e-15)."""
    rng = np.random.default_rng(0)
    W, k, n = 30, learner.ROW, 10_000
    rows = rng.normal(0, 1.0, k) + 1e-4 * rng.normal(size=(n + W, k))
    rows[5000:5040] += 0.05 * rng.normal(size=(40, k))       # a transient, as at a split

    def body(c, r):
        ring, m, i = c
        pos = i % W
        new_ring = ring.at[pos].set(r)
        m = learner.refresh(learner.slide(m, ring[pos], r, new_ring), new_ring, pos == W - 1)
        direct = learner.moments(new_ring)
        err = jnp.max(jnp.abs(m.m2 - direct.m2)) / jnp.max(jnp.abs(direct.m2))
        return (new_ring, m, i + 1), (err, jnp.max(jnp.abs(m.mean - direct.mean)))

    ring = jnp.zeros((W, k))
    _, (err, mean_err) = jax.lax.scan(body, (ring, learner.moments(ring), 0), jnp.asarray(rows))
    err, mean_err = np.asarray(err)[W:], np.asarray(mean_err)[W:]
    print(f"max relative error of m2: {err.max():.1e}, of the mean: {mean_err.max():.1e}")
    # Here: 2.0e-12 and 1.5e-15: up to 30 slides of rounding eps x the rows' offset
    # times their change, between refreshes; the bounds are 5x and 7x that.
    assert err.max() < 1e-11
    assert mean_err.max() < 1e-14


def test_least_squares_recovers_a_linear_model():
    rng = np.random.default_rng(1)
    Z = 3.0 + rng.normal(size=(40, 12))
    beta = rng.normal(size=(12, 5))
    Y = Z @ beta + np.arange(5.0) + 1e-9 * rng.normal(size=(40, 5))
    b, c, res = learner.least_squares(jnp.asarray(Z), jnp.asarray(Y))
    # Noise 1e-9 on 40 rows of 12 well-conditioned centred regressors: measured errors
    # 7.7e-10 (beta), 7.0e-9 (intercept, times |mean Z| 3 x 12 terms), 1.2e-9 (the newest
    # residual, ~1 sigma); the bounds are ~100x, ~100x and ~10x those.
    np.testing.assert_allclose(b, beta, atol=1e-7)
    np.testing.assert_allclose(c, np.arange(5.0), atol=1e-6)
    assert float(jnp.max(jnp.abs(res))) < 1e-8


@pytest.fixture(scope="module")
def snapshots():
    """Learner states of one participant every 5 strides from stride 500 to 800
    (the split is at stride ~540)."""
    schedule = CLASSIC_SPLIT_BELT.schedule()
    key = lj.participant_keys(3, 1)[0]
    res = lj.simulate(key, schedule=schedule, config=lj.Config(n_strides=500, record=("J",)))
    states = []
    for _ in range(60):
        res = lj.simulate(key, schedule=schedule, carry=res.carry,
                          config=lj.Config(n_strides=5, record=("J",)))
        states.append(res.carry.states["least_squares"])
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *states)


def test_sliding_fit_equals_the_direct_fit_through_the_split(snapshots):
    def both(st):
        direct = learner.moments(st.window.rows)
        newest = st.window.rows[0]
        gs = [learner.model_gradient(learner.fit(m, newest, 12)[0], True)
              for m in (st.moments, direct)]
        return gs[0], gs[1], jnp.max(jnp.abs(st.moments.m2 - direct.m2)) / jnp.max(jnp.abs(direct.m2))

    g_slide, g_direct, m2_err = jax.vmap(both)(snapshots)
    size = jnp.linalg.norm(g_direct, axis=1)
    rel = jnp.linalg.norm(g_slide - g_direct, axis=1) / size
    print(f"|g| up to {float(jnp.max(size)):.0f}; m2 error {float(jnp.max(m2_err)):.1e}, gradient {float(jnp.max(rel)):.1e} (relative)")
    # Here: |g| up to 826; m2 2.9e-14 off (1e-12: 34x); the fit amplifies it by cond^2
    # to 4.4e-8 of |g| (1e-6: 23x). The run's own g is the same fit in another program:
    # 1.1e-13 of max |g| measured; 1e-9 is 1e4 above that, below the cond^2 eps ~1e-8
    # worst case of the fit (learner.fit).
    assert float(jnp.max(size)) > 10.0            # the collinear strides are among the snapshots
    assert float(jnp.max(m2_err)) < 1e-12
    assert float(jnp.max(rel)) < 1e-6
    np.testing.assert_allclose(snapshots.g, g_slide, rtol=0, atol=1e-9 * float(jnp.max(size)))


def test_the_slid_inverse_stays_an_inverse_through_the_split(snapshots):
    """The inverse the learner carries (three Sherman-Morrison steps a stride, factored
    afresh every W strides) against the moments' block it inverts, and the refined fit
    against the direct one, at the worst-conditioned strides of a run."""
    def check(st):
        Mzz = st.moments.m2[:12, :12]
        fresh = learner.gram_inverse(st.moments, 12)
        newest = st.window.rows[0]
        slid = learner.model_gradient(learner.fit(st.moments, newest, 12, True, st.inverse)[0], True)
        direct = learner.model_gradient(learner.fit(st.moments, newest, 12)[0], True)
        scale = jnp.sqrt(jnp.diagonal(Mzz))              # compare in the unit-diagonal scaling
        residual = jnp.max(jnp.abs((st.inverse @ Mzz - jnp.eye(12)) * scale[:, None] / scale[None, :]))
        fresh_residual = jnp.max(jnp.abs((fresh @ Mzz - jnp.eye(12)) * scale[:, None] / scale[None, :]))
        return residual, fresh_residual, slid, direct

    residual, fresh_residual, slid, direct = jax.vmap(check)(snapshots)
    size = jnp.maximum(1.0, jnp.max(jnp.abs(direct), axis=1))
    rel = float(jnp.max(jnp.max(jnp.abs(slid - direct), axis=1) / size))
    print(f"|I - P M| up to {float(jnp.max(residual)):.1e} (fresh factor {float(jnp.max(fresh_residual)):.1e}); "
          f"gradient {rel:.1e} of max(1, |g|)")
    # Here (residuals in the unit-diagonal scaling): the slid inverse's up to 5.4e-5 in
    # the strides after the split (29 slides of rounding cond x eps at cond ~1e5 since
    # the last factorisation), a fresh factor's 2e-10. Below 1e-3 the refinement still
    # contracts the product's error a thousandfold. The refined fit agrees with the
    # direct one to 4.9e-9 of max(1, |g|); both carry the fit's cond^2 eps ~1e-8 worst
    # case (learner.fit), so 1e-7 bounds their difference.
    assert float(jnp.max(residual)) < 1e-3
    assert rel < 1e-7


def test_a_failed_inverse_step_is_detected_and_the_inverse_factored_afresh(monkeypatch):
    """A window that stays regular slides to the freshly factored inverse; one whose
    newest row removes the only spread of a regressor turns singular, which the step
    reports; where a step fails, the update factors the inverse afresh."""
    rng = np.random.default_rng(4)
    W, k = 30, learner.ROW
    rows = 1e-2 * rng.normal(size=(W, k))
    m = learner.moments(rows)
    P = learner.gram_inverse(m, 12)
    new = 1e-2 * rng.normal(size=k)
    moved = rows.copy(); moved[7] = new
    P2, ok = learner.slide_inverse(P, m, jnp.asarray(rows[7]), jnp.asarray(new), 12, W)
    assert bool(ok)
    np.testing.assert_allclose(P2, learner.gram_inverse(learner.moments(moved), 12),
                               rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(P2))))
    # column 3 spread by row 7 alone; the new row 7 takes that spread away
    rows[:, 3] = 0.5
    rows[7, 3] = 0.6
    new[3] = 0.5
    m = learner.moments(rows)
    _, ok = learner.slide_inverse(learner.gram_inverse(m, 12), m, jnp.asarray(rows[7]),
                                  jnp.asarray(new), 12, W)
    assert not bool(ok)

    # every step "fails" at tolerance 2 (a denominator is at most its terms' size):
    # the update's inverse is then the fresh factor of its moments, bitwise
    cfg = lj.Config()
    st = learner.from_window(jnp.zeros(8), jnp.asarray(1e-2 * rng.normal(size=(W, k))))
    s, s2 = jnp.asarray(rng.normal(0, 0.1, 5)), jnp.asarray(rng.normal(0, 0.1, 5))
    p = jnp.asarray(rng.normal(0, 0.1, 8))
    params = lj.params.as_arrays(lj.Params())
    kept, _ = learner.update(st, 40, s, p, s2, 0.3, False, params, cfg)
    monkeypatch.setattr(learner, "SLIDE_TOLERANCE", 2.0)
    new, _ = learner.update(st, 40, s, p, s2, 0.3, False, params, cfg)
    np.testing.assert_array_equal(new.inverse, learner.gram_inverse(new.moments, 12))
    assert not np.array_equal(kept.inverse, new.inverse)
