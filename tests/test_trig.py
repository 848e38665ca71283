"""The model's sine, cosine, arctangent, arcsine (numerics/trig.py) and power
(numerics/portable.py) against extended-precision references."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from locad_jax.numerics import portable, trig

EXTENDED = np.finfo(np.longdouble).eps < np.finfo(np.float64).eps / 100
needs_extended = pytest.mark.skipif(not EXTENDED, reason="no extended-precision long double here")


def _ulps(y, reference):
    """Errors of float64 ``y`` in units in the last place of the float64 nearest ``reference``."""
    ref64 = reference.astype(np.float64)
    return np.abs((y.astype(np.longdouble) - reference) / np.spacing(np.abs(ref64)).astype(np.longdouble))


@needs_extended
@pytest.mark.parametrize("bound", [1.0, 4.0, 100.0, 1e5])
def test_sine_and_cosine_are_within_one_ulp(bound):
    """Within one unit in the last place: the reduction keeps its rounding as a tail and
    the series' truncation is below 1e-19, so what is left is the final roundings."""
    x = np.random.default_rng(0).uniform(-bound, bound, 200_000)
    s, c = map(np.asarray, jax.jit(trig.sincos)(x))
    xl = x.astype(np.longdouble)
    assert _ulps(s, np.sin(xl)).max() <= 1.0
    assert _ulps(c, np.cos(xl)).max() <= 1.0


@needs_extended
@pytest.mark.parametrize("bound", [1.0, 10.0, 1e6])
def test_arctangent_is_within_one_and_a_half_ulp_and_arcsine_within_three(bound):
    """arctan: the table's values are exact to 2^-106 and the series' remainder below
    1e-19; the reduced argument's division and the final sum round (measured: 1.34 ulp
    at most); arcsin = 2 arctan(s / (1 + sqrt((1 - s)(1 + s)))) adds the argument's
    roundings (a product, a square root, a division; measured: 2.6 ulp at most)."""
    rng = np.random.default_rng(1)
    x = rng.uniform(-bound, bound, 200_000)
    assert _ulps(np.asarray(jax.jit(trig.arctan)(x)), np.arctan(x.astype(np.longdouble))).max() <= 1.5
    s = np.concatenate([rng.uniform(-1, 1, 200_000), 1 - rng.uniform(0, 1e-6, 10_000)])
    assert _ulps(np.asarray(jax.jit(trig.arcsin)(s)), np.arcsin(s.astype(np.longdouble))).max() <= 3.0


def test_special_values_and_derivatives():
    inf, nan = np.inf, np.nan
    np.testing.assert_array_equal(trig.sin(jnp.array([0.0, -0.0])), [0.0, -0.0])
    assert float(trig.cos(0.0)) == 1.0
    assert np.isnan(np.asarray(trig.sincos(jnp.array([inf, -inf, nan])))).all()
    np.testing.assert_array_equal(trig.arctan(jnp.array([inf, -inf, 0.0])), [math.pi / 2, -math.pi / 2, 0.0])
    np.testing.assert_array_equal(trig.arcsin(jnp.array([1.0, -1.0])), [math.pi / 2, -math.pi / 2])
    assert np.isnan(float(trig.arcsin(1.5))) and np.isnan(float(trig.arctan(nan)))
    # the functions' own derivatives (custom JVP), not their polynomials'
    x = 0.3
    assert float(jax.grad(trig.sin)(x)) == float(trig.cos(x))
    assert float(jax.grad(trig.cos)(x)) == -float(trig.sin(x))
    assert float(jax.grad(trig.arctan)(2.0)) == 1.0 / 5.0
    assert float(jax.grad(trig.arcsin)(0.6)) == 1.0 / math.sqrt((1 - 0.6) * (1 + 0.6))
    # second derivatives go through the rules too
    assert float(jax.grad(jax.grad(trig.sin))(x)) == -float(trig.sin(x))


def test_other_dtypes_use_jax_s_functions():
    x = jnp.linspace(-1.0, 1.0, 5, dtype=jnp.float32)
    for ours, theirs in ((trig.sin, jnp.sin), (trig.cos, jnp.cos), (trig.arctan, jnp.arctan),
                         (trig.arcsin, jnp.arcsin)):
        assert ours(x).dtype == jnp.float32
        np.testing.assert_array_equal(ours(x), theirs(x))


@needs_extended
@pytest.mark.parametrize("lo, p", [(0.5, 10.0), (0.5, 10.3), (0.01, 2.0), (1e-6, 2.0), (1e-3, 0.5)])
def test_power_error_grows_with_p_log_x_only(lo, p):
    """exp(p log x): log x's ~1 ulp relative error and the product's rounding become an
    absolute error of ~(1 + |p log x|) ulp in the exponent, a relative one in the result,
    plus exp's own ~1.5: 2 + 2 |p log x| ulp bounds it (measured: 10.6 ulp at
    [0.5, 1] ** 10, 15.6 at [1e-6, 1] ** 2)."""
    x = np.random.default_rng(2).uniform(lo, 1.0, 200_000)
    y = np.asarray(jax.jit(portable.power)(x, p))
    err = _ulps(y, np.power(x.astype(np.longdouble), np.longdouble(p)))
    assert err.max() <= 2.0 + 2.0 * abs(p * math.log(lo))


def test_power_special_values_and_derivatives():
    np.testing.assert_array_equal(portable.power(jnp.array([0.0, 0.0, 1.0, 4.0]), jnp.array([0.0, 2.0, 7.5, 0.5])),
                                  [1.0, 0.0, 1.0, 2.0])
    assert np.isnan(float(portable.power(-1.0, 2.0)))
    dx, dp = jax.grad(portable.power, argnums=(0, 1))(0.5, 10.0)
    assert float(dx) == pytest.approx(10 * 0.5 ** 9, rel=1e-14)
    assert float(dp) == pytest.approx(0.5 ** 10 * math.log(0.5), rel=1e-14)
    np.testing.assert_array_equal(jax.grad(portable.power, argnums=(0, 1))(0.0, 10.0), [0.0, 0.0])


def test_inverse_error_function_is_within_eight_ulp_of_scipy_s():
    """Giles's double-precision polynomials are accurate to about 2 ulp over their three
    ranges; Horner's rule in ``w`` adds up to about one rounding per significant term and
    the logarithm's ulp enters ``w`` (relative), of which erfinv takes at most half: a few
    ulp, against scipy's (Boost's) erfinv, itself within about 2 ulp. Measured: 5."""
    from scipy import special

    x = np.concatenate([np.linspace(-1, 1, 200_001)[1:-1], 1 - np.logspace(-16, -1, 2000),
                        np.logspace(-300, -1, 2000)])
    got = np.asarray(portable.erf_inv(jnp.asarray(x)))
    want = special.erfinv(x)
    assert np.max(np.abs(got - want) / np.spacing(np.abs(want))) <= 8


def test_inverse_error_function_special_values_and_symmetry():
    got = np.asarray(portable.erf_inv(jnp.asarray([-1.0, 1.0, 1.5, -2.0, 0.0, np.nan])))
    np.testing.assert_array_equal(got, [-np.inf, np.inf, np.nan, np.nan, 0.0, np.nan])
    x = jnp.asarray(np.linspace(0, 1, 1001)[1:-1])
    np.testing.assert_array_equal(np.asarray(portable.erf_inv(-x)), -np.asarray(portable.erf_inv(x)))


def test_normal_draws_are_jax_s_uniforms_through_the_portable_inverse():
    """The same uniform draws as ``jax.random.normal`` (a seed keeps its meaning): each
    draw within XLA's own erf_inv error of JAX's (up to ~6,000 ulp near the tails, where
    XLA forms 1 - x^2 before its log1p), and standard normal in distribution: mean and
    variance of 200,000 draws within 5 standard errors."""
    key = jax.random.key(7)
    z = np.asarray(portable.normal(key, (200_000,)))
    ref = np.asarray(jax.random.normal(key, (200_000,)))
    assert np.max(np.abs(z - ref) / np.maximum(np.abs(ref), 1e-3)) < 1e-11
    assert abs(z.mean()) < 5 / math.sqrt(z.size)
    assert abs(z.var() - 1) < 5 * math.sqrt(2 / z.size)
    t = np.asarray(portable.truncated_normal(key, -0.5, 2.0, (20_000,)))
    assert t.min() > -0.5 and t.max() < 2.0 and np.isfinite(t).all()
    assert portable.normal(key, (3,), jnp.float32).dtype == jnp.float32
