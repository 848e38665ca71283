"""Gait analysis (locad_jax.population.gait) and the true-vs-estimated gradient table (analysis.gradients).

Every gait function shares one compiled Newton loop per process (the
module-level ``gait._newton_jit``); the slow tests reuse it, plus one
compile each for the implicit derivative, the internal model's strides
and the table's population.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from locad_jax import Params
from locad_jax.model import constants as C
from locad_jax.population import gait

P0 = jnp.asarray(C.DEFAULT_P)
TIED = jnp.asarray([-0.35, -0.35])
SPLIT = jnp.asarray([-0.5, -0.25])


# --- fast: validation -----------------------------------------------------------------------

def test_bad_inputs_name_the_field():
    with pytest.raises(ValueError, match="v_belts"):
        gait.constant_schedule([-0.35])
    with pytest.raises(ValueError, match="v_belts / schedule"):
        gait.periodic_gait(P0)
    with pytest.raises(ValueError, match="iterations"):
        gait.periodic_gait(P0, TIED, iterations=0)
    with pytest.raises(ValueError, match="continuation"):
        gait.periodic_gait(P0, TIED, continuation=-1)
    with pytest.raises(ValueError, match="p: expected shape"):
        gait.periodic_gait(P0[:4], TIED)
    with pytest.raises(ValueError, match="scales"):
        gait.gain_scaling_curve([-1.0])
    with pytest.raises(ValueError, match="strides_fit"):
        gait.internal_model_at_gait(jax.random.key(0), strides_fit=5)


def test_gradient_table_validates_and_names_its_columns():
    from locad_jax.analysis import gradients
    assert gradients.COLUMNS[:3] == ("participant", "noise_mult", "stride")
    for col in gradients.COLUMNS:
        assert f"``{col}``" in gradients.__doc__, col
    with pytest.raises(ValueError, match="every"):
        gradients.gradient_quality(1, every=0, n_strides=10)
    with pytest.raises(ValueError, match="participants"):
        gradients.gradient_quality(0)


# --- slow: the gait, its multipliers and derivatives ------------------------------------------

@pytest.fixture(scope="module")
def tied():
    return gait.gait_linearization(P0, TIED)


@pytest.mark.slow
def test_fixed_point_residual(tied):
    g, lin = tied
    # Newton converges quadratically from a guess ~1e-7 away: after 6 steps the residual is
    # the stride map's own rounding (here 1.1e-16, here and below; bounded by hundreds of
    # operations' eps, ~1e-14); 1e-12 is 1e3 below the converged criterion gait.TOLERANCE.
    assert bool(g.converged) and float(g.residual) < 1e-12
    # the stride map itself returns the gait (theta exactly 0 at mid-stance)
    s = gait.stride_map(g.state, P0, TIED)
    assert float(s[0]) == 0.0 and np.max(np.abs(np.asarray(s - g.state))) < 1e-12
    # the default controller's gait at the anchor speeds is the release's initial state
    # INITIAL_STATE is the release's gait to its own solver's precision (here 3.7e-9 in
    # S, 1e-11 in omega); the bound is that kind of precision (27x), not rounding.
    assert np.max(np.abs(np.asarray(g.state[1:4]) - C.INITIAL_STATE[1:4])) < 1e-7
    # split belts: reached by continuation from the tied gait, S ~ -14
    gs = gait.periodic_gait(P0, SPLIT)
    # S ~ -14 on the split (docs/DIFFERENTIABLE.md); -5 is a loose sanity bound.
    assert bool(gs.converged) and float(gs.state[3]) < -5


@pytest.mark.slow
def test_floquet_multipliers_and_gain_scaling(tied):
    ev = np.asarray(gait.floquet_multipliers(P0, TIED))
    assert 0.0 < np.abs(ev[0]) < 1.0 and np.all(np.abs(ev) < 1.0)
    curve = np.asarray(gait.gain_scaling_curve([0.0, 0.5, 1.0, 2.0]))
    # Exactly 1 in exact arithmetic (here 0); the Jacobian's rounding (~1e-14) moves a
    # simple eigenvalue as much, a defective one by its square root (1e-7): 1e-6 covers both.
    assert abs(curve[0] - 1.0) < 1e-6          # no feedback: S is neutral
    assert np.all(curve[1:] < 1.0)               # any feedback in [0.5, 2] stabilises
    assert curve[1] > curve[2] > curve[3]        # more feedback, faster decay
    # The same Jacobian's eigenvalue by two paths (|ev| 0.876, a simple complex pair; equal
    # bits measured): rounding of the Jacobian, ~1e-14; 1e-12 is ~100x that.
    assert abs(curve[2] - np.abs(ev[0])) < 1e-12


@pytest.mark.slow
def test_implicit_derivative_matches_finite_differences():
    dp = jnp.zeros(8).at[0].set(1.0).at[2].set(-0.5)

    def state(p, gs):
        return gait.periodic_gait(p, TIED, Params()._replace(gain_scaling=gs)).state

    _, tangent = jax.jvp(state, (P0, jnp.asarray(1.0)), (dp, jnp.asarray(1.0)))
    h = 1e-5
    lin = lambda e: gait.gait_linearization(  # noqa: E731
        P0 + e * dp, TIED, Params()._replace(gain_scaling=jnp.asarray(1.0 + e)))[0].state
    fd = (lin(h) - lin(-h)) / (2 * h)
    err = np.max(np.abs(np.asarray(tangent - fd))) / np.max(np.abs(np.asarray(fd)))
    # Central difference, h = 1e-5: truncation h^2 x'''/6 ~ 1e-10, rounding of the converged
    # gait (~1e-14) / h ~ 1e-9 relative; 1e-6 is a loose bound on both (also below).
    assert err < 1e-6, err
    # the explicit eq. 7 gradient (true_gradient) against finite differences of the gait's cost
    tg = gait.true_gradient(P0, SPLIT)
    J = lambda e: gait.gait_linearization(P0 + e * dp, SPLIT)[1].J  # noqa: E731
    fd_J = (J(h) - J(-h)) / (2 * h)
    assert abs(float(tg.steady_state @ dp - fd_J)) < 1e-6 * abs(float(fd_J))


@pytest.mark.slow
def test_internal_model_against_true_jacobian():
    im = gait.internal_model_at_gait(jax.random.key(1), P0, (-0.5, -0.25))
    rel = lambda a, b: float(jnp.linalg.norm(a - b) / jnp.linalg.norm(b))  # noqa: E731
    # A 30-stride least-squares fit (docs/DIFFERENTIABLE.md): B within 1% of Mp, A's first
    # column 10-15% off (collinear regressors), eigenvalues to 3 digits; the bounds are ~5x,
    # ~2x and 20x those. Just after the split the estimate's cosine is ~0.99
    # (docs/beyond/gradient-quality.md); 0.9 is a loose bound.
    assert rel(im.B, im.Mp) < 0.05
    assert rel(im.A, im.Mx) < 0.25
    top = lambda M: float(np.max(np.abs(np.linalg.eigvals(np.asarray(M)))))  # noqa: E731
    assert abs(top(im.A) - top(im.Mx)) < 0.02
    tg = gait.true_gradient(P0, (-0.5, -0.25))
    cos = float(im.gradient @ tg.steady_state
                / (jnp.linalg.norm(im.gradient) * jnp.linalg.norm(tg.steady_state)))
    assert cos > 0.9, cos


@pytest.mark.slow
def test_gradient_table_estimate_points_downhill_in_adaptation():
    from locad_jax.analysis import gradients
    df = gradients.gradient_quality(2, noise_levels=(1e-4,), every=25, n_strides=900)
    assert tuple(df.columns) == gradients.COLUMNS
    assert df.converged.all()
    adapt = df[df.phase == "adaptation"]
    assert len(adapt) >= 8
    # The claim: the estimate points downhill (100% of adaptation rows, docs).
    assert adapt.cos_steady.median() > 0.0
