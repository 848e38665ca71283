import jax
import jax.numpy as jnp
import numpy as np

from locad_jax import fastmath


def test_sincos_within_two_ulp_of_libm():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-3.5, 3.5, 20000), rng.uniform(-1e4, 1e4, 20000),
                        np.linspace(-1e-6, 1e-6, 11), [0.0, np.pi / 4, np.pi / 2, -np.pi]])
    s, c = (np.asarray(v) for v in fastmath.sincos(jnp.asarray(x)))
    assert s.dtype == np.float64
    assert np.max(np.abs(s - np.sin(x))) <= 2 * np.spacing(1.0)
    assert np.max(np.abs(c - np.cos(x))) <= 2 * np.spacing(1.0)
    small = np.abs(x) < 1e-5
    np.testing.assert_allclose(s[small], np.sin(x[small]), rtol=4e-16, atol=0)


def test_sincos_derivative():
    d = jax.grad(fastmath.sin)(0.3)
    assert abs(float(d) - np.cos(0.3)) < 1e-15
