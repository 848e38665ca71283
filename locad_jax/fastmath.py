"""Sine and cosine in element-wise arithmetic that XLA's CPU backend vectorises.

``jnp.sin``/``jnp.cos`` in float64 lower to a scalar library call per
element on CPU (~8 ns each here); these evaluate the same functions with a
Cody-Waite reduction to ``[-pi/4, pi/4]`` and Taylor polynomials (degree
17/18, truncation < 1e-17 there), fused and vectorised with the arithmetic
around them (~2 ns a pair). Accuracy: a few ulp for ``|x| < 1e5`` (the
walker's angles are below 2 rad). Derivatives follow from the arithmetic
(``d sin = cos`` to rounding).
"""

import math

import jax.numpy as jnp

# pi/2 in three parts (Cody-Waite): the first two with trailing zero bits.
_PIO2_1 = 1.5707963267341256e+00
_PIO2_2 = 6.0771005065061922e-11
_PIO2_3 = 2.0222662487959506e-21
_SIN = [(-1) ** k / math.factorial(2 * k + 1) for k in range(9)]   # x, x^3, ..., x^17
_COS = [(-1) ** k / math.factorial(2 * k) for k in range(10)]      # 1, x^2, ..., x^18


def _horner(coefs, x2):
    p = coefs[-1]
    for c in reversed(coefs[:-1]):
        p = p * x2 + c
    return p


def _reduce(x):
    k = jnp.round(x * (2.0 / math.pi))
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    q = k.astype(jnp.int32) & 3
    return r, q


def sincos(x):
    """``(sin x, cos x)`` for a float64 array ``x``."""
    r, q = _reduce(x)
    r2 = r * r
    s = r * _horner(_SIN, r2)
    c = _horner(_COS, r2)
    # quadrant q: (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s)
    sin = jnp.where(q == 0, s, jnp.where(q == 1, c, jnp.where(q == 2, -s, -c)))
    cos = jnp.where(q == 0, c, jnp.where(q == 1, -s, jnp.where(q == 2, -c, s)))
    return sin, cos


def sin(x):
    return sincos(x)[0]


def cos(x):
    return sincos(x)[1]
