"""Sine, cosine, arctangent and arcsine from XLA's arithmetic, not the C library's.

XLA's CPU code calls the C library for float64 ``sin``, ``cos`` and ``atan2`` (and
so for ``arctan`` and ``arcsin``): one scalar call per element (docs/PERFORMANCE.md
for the cost), and bits that are the C library's (another glibc version, musl or
macOS may round differently). These are polynomials in XLA's
own operations (vectorised, the same bits wherever XLA's arithmetic is): sine and
cosine within one unit in the last place of the exact value, arctangent within 1.5 and
arcsine within 3 (``tests/test_trig.py``; a good C library: 0.5 to 1). Derivatives are
the functions' own (custom JVP), not the polynomials'. Other dtypes than float64 use
JAX's functions.

* ``sin``/``cos``: ``x = k pi/2 + r`` (Cody-Waite: ``pi/2`` in three parts, the first
  two of 33 bits, so that ``k`` times them is exact for ``|k| < 2^20``, i.e. ``|x|``
  up to ~1.6e6), ``|r| <= pi/4`` kept with its rounding error as a tail, then the
  Taylor series of ``sin r`` to ``r^17`` and of ``cos r`` to ``r^18`` (the next
  terms are below 1e-19).
* ``arctan``: ``|x| > 1`` by ``pi/2 - arctan(1/x)``; then ``t`` in [0, 1] from the
  table point below it, ``c = j/8``, by ``arctan t = arctan c + arctan u`` with
  ``u = (t - c)/(1 + t c)`` in [0, 1/8), Taylor to ``u^21``; ``arctan(j/8)`` in two
  parts, summed at import in exact rational arithmetic.
* ``arcsin s = 2 arctan(s / (1 + sqrt((1 - s)(1 + s))))``.
"""

import math
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np


def _split(value: Fraction, bits: int):
    """``value`` rounded to ``bits`` significant bits (a float), and the remainder."""
    e = math.floor(math.log2(abs(value))) if value else 0
    q = Fraction(round(value / Fraction(2) ** (e - bits + 1))) * Fraction(2) ** (e - bits + 1)
    return float(q), value - q


def _atan_exact(c: Fraction, terms: int = 60) -> Fraction:
    """arctan(c) for 0 <= c <= 1/2 by its series (60 terms: error < 4^-60)."""
    return sum(Fraction((-1) ** k, 2 * k + 1) * c ** (2 * k + 1) for k in range(terms))


#: pi to 60 digits (for the reduction constants).
_PI = Fraction("3.14159265358979323846264338327950288419716939937510582097494")
_P1, _rest = _split(_PI / 2, 33)
_P2, _rest = _split(_rest, 33)
_P3 = float(_rest)
_HALF_PI_HI, _HALF_PI_LO = float(_PI / 2), float(_PI / 2 - Fraction(float(_PI / 2)))


def _atan_table():
    hi, lo = [], []
    for j in range(9):
        c = Fraction(j, 8)      # above 1/2: arctan(1/2) + arctan((c - 1/2)/(1 + c/2))
        v = _atan_exact(c) if c <= Fraction(1, 2) else (
            _atan_exact(Fraction(1, 2)) + _atan_exact((c - Fraction(1, 2)) / (1 + c / 2)))
        hi.append(float(v))
        lo.append(float(v - Fraction(float(v))))
    return np.array(hi), np.array(lo)


_ATAN_HI, _ATAN_LO = _atan_table()
_SIN = [(-1) ** k / math.factorial(2 * k + 1) for k in range(1, 9)]      # r^3 ... r^17
_COS = [(-1) ** k / math.factorial(2 * k) for k in range(2, 10)]          # r^4 ... r^18
_ATAN = [(-1) ** k / (2 * k + 1) for k in range(1, 11)]                   # u^3 ... u^21


def _horner(coefficients, z):
    acc = coefficients[-1]
    for c in coefficients[-2::-1]:
        acc = acc * z + c
    return acc


def _sincos(x):
    k = jnp.round(x * (2.0 / math.pi))
    t = x - k * _P1                       # exact (Sterbenz; k * P1 exact)
    w = k * _P2                           # exact
    r = t - w
    tail = ((t - r) - w) - k * _P3        # the rounding of r, and pi/2's third part
    z = r * r
    s = r + (r * z * _horner(_SIN, z) + tail * (1.0 - 0.5 * z))
    hz = 0.5 * z
    one = 1.0 - hz
    c = one + (((1.0 - one) - hz) + (z * z * _horner(_COS, z) - r * tail))
    q = k.astype(jnp.int32) & 3
    sin = jnp.where(q == 0, s, jnp.where(q == 1, c, jnp.where(q == 2, -s, -c)))
    cos = jnp.where(q == 0, c, jnp.where(q == 1, -s, jnp.where(q == 2, -c, s)))
    return sin, cos


@jax.custom_jvp
def sincos(x):
    """``(sin x, cos x)`` elementwise for float64 ``x`` (accurate for ``|x| < 1.6e6``)."""
    return _sincos(x)


sincos.defjvps(lambda dx, sc, x: (sc[1] * dx, -sc[0] * dx))


def _is_f64(x):
    return jnp.result_type(x) == jnp.float64


def sin(x):
    """``sin x`` elementwise (:func:`sincos`; other dtypes than float64: ``jnp.sin``)."""
    return sincos(x)[0] if _is_f64(x) else jnp.sin(x)


def cos(x):
    """``cos x`` elementwise (:func:`sincos`; other dtypes than float64: ``jnp.cos``)."""
    return sincos(x)[1] if _is_f64(x) else jnp.cos(x)


def _arctan(x):
    a = jnp.abs(x)
    big = a > 1.0
    t = jnp.where(big, 1.0 / jnp.where(big, a, 1.0), a)        # in [0, 1]
    j = jnp.floor(t * 8.0)                                      # c <= t: no cancellation
    c = j * 0.125
    u = (t - c) / (1.0 + t * c)
    ji = j.astype(jnp.int32)
    hi, lo = jnp.asarray(_ATAN_HI)[ji], jnp.asarray(_ATAN_LO)[ji]
    small = u * (u * u) * _horner(_ATAN, u * u)
    near = hi + (u + (small + lo))                                   # arctan t
    far = (_HALF_PI_HI - hi) + ((_HALF_PI_LO - lo) - (u + small))     # pi/2 - arctan t
    return jnp.where(x < 0, -1.0, 1.0) * jnp.where(big, far, near)


_arctan64 = jax.custom_jvp(_arctan)
_arctan64.defjvps(lambda dx, _, x: dx / (1.0 + x * x))
_arcsin64 = jax.custom_jvp(lambda s: 2.0 * _arctan(s / (1.0 + jnp.sqrt((1.0 - s) * (1.0 + s)))))
_arcsin64.defjvps(lambda ds, _, s: ds / jnp.sqrt((1.0 - s) * (1.0 + s)))


def arctan(x):
    """``arctan x`` elementwise (``arctan(+-inf) = +-pi/2``; not float64: ``jnp.arctan``)."""
    return _arctan64(x) if _is_f64(x) else jnp.arctan(x)


def arcsin(s):
    """``arcsin s`` elementwise for ``|s| <= 1``, NaN outside (not float64: ``jnp.arcsin``)."""
    return _arcsin64(s) if _is_f64(s) else jnp.arcsin(s)
