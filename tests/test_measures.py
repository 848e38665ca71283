import jax.numpy as jnp
import numpy as np

from locad_jax.workflows import measures


def test_step_length_asymmetry_conventions():
    th = jnp.asarray([[np.arcsin(0.3), np.arcsin(0.2)]])   # odd longer than even
    D = measures.step_lengths(th)
    # Default rtol 1e-7 here and below: sin(arcsin x) and one quotient, a few eps.
    np.testing.assert_allclose(D, [[0.6, 0.4]])
    release = measures.step_length_asymmetry(th)            # (D_even - D_odd)/(sum)
    np.testing.assert_allclose(release, [-0.2])
    belt1_fast = measures.step_length_asymmetry(th, jnp.asarray([[-0.5, -0.25]]))
    belt2_fast = measures.step_length_asymmetry(th, jnp.asarray([[-0.25, -0.5]]))
    np.testing.assert_allclose(belt1_fast, [-0.2])
    np.testing.assert_allclose(belt2_fast, [0.2])


def test_step_time_asymmetry_is_eq9():
    stance = jnp.asarray([[0.6, 0.9]])      # stance on belt 1 (fast) shorter
    # Default rtol 1e-7: one difference and one quotient (a few eps).
    np.testing.assert_allclose(measures.step_time_asymmetry(stance, jnp.asarray([[-0.5, -0.25]])),
                               [(0.6 - 0.9) / 1.5])
    np.testing.assert_allclose(measures.stride_frequency(stance), [1 / 1.5])


def test_calorimetry_step_response_is_exponential():
    t = jnp.arange(0.0, 600.0, 1.0)
    rate = jnp.where(t >= 100.0, 2.0, 1.0)
    x = measures.calorimetry(rate, t, tau=50.0, n_start=30)
    assert float(x[50]) == 1.0
    # Input ramps from 1 to 2 over [99, 100], then holds: exact solution afterwards.
    tt = np.asarray(t[200:])
    ramp_end = 2.0 - 50.0 * (1 - np.exp(-1 / 50.0)) * 1.0  # value at t=100 after unit ramp
    expected = 2.0 + (ramp_end - 2.0) * np.exp(-(tt - 100.0) / 50.0)
    # The exact recursion multiplies up to 500 rounded factors exp(-1/50) (~k eps on the
    # decaying part, <= 1e-13) and damps its own rounding (~tau eps); 1e-12 is ~10x that.
    np.testing.assert_allclose(np.asarray(x[200:]), expected, rtol=1e-12)


def test_calorimetry_constant_input_stays():
    t = jnp.cumsum(jnp.full(100, 3.5))
    x = measures.calorimetry(jnp.full(100, 0.07), t, tau=141.0)
    # x0 is a 30-term mean of 0.07 (a few eps) which u1 + (x - u0) a keeps; 1e-14 = 45 eps.
    np.testing.assert_allclose(np.asarray(x), 0.07, rtol=1e-14)
