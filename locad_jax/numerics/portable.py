"""Forms that compute the same bits on every machine and in every program.

XLA's algebraic simplifier rewrites some expressions before code generation, and
what they become can depend on the CPU or on the program around them:

* ``a / sqrt(b)`` becomes ``a * rsqrt(b)``; on a CPU with AVX-512, XLA's float64
  ``rsqrt`` is the hardware estimate refined by two Newton steps, on an AVX2 CPU
  it is ``1 / sqrt``: different last bits. :func:`kept_sqrt` keeps the square
  root out of reach of that rewrite (an optimisation barrier: a select that
  changes no value is not enough, XLA proves it away where the argument is a
  ``maximum`` with a positive number), so the division stays a correctly
  rounded division.
* ``x / broadcast(d)`` becomes ``x * broadcast(1 / d)`` in a one-device program
  but not in a multi-device (``shard_map``) one. Divide by a broadcast vector by
  multiplying with its reciprocals, written out (``x * (1 / d)[:, None]``).
"""

from fractions import Fraction

import jax
import jax.numpy as jnp


def kept_sqrt(x):
    """``sqrt(x)`` that a following division cannot turn into ``rsqrt``; differentiable."""
    return jax.lax.optimization_barrier(jnp.sqrt(x))


def recip_sqrt(x):
    """``1 / sqrt(x)``, correctly rounded twice (square root, then division), on every CPU."""
    return 1.0 / kept_sqrt(x)


#: ln 2 in two parts, the first of 32 bits (``e`` times it is exact for ``|e| < 2^21``).
_LN2 = Fraction("0.693147180559945309417232121458176568075500134360255254120680009")
_LN2_HI = float(Fraction(round(_LN2 * 2**32), 2**32))
_LN2_LO = float(_LN2 - Fraction(_LN2_HI))
#: the series of log(1 + f) - f + f^2/2 - s (f^2/2) in s = f / (2 + f): 2/(2k + 1) s^2k, k = 1..11
_LOG = [2.0 / (2 * k + 1) for k in range(1, 12)]


def _log(x):
    """``log x`` for finite ``x > 0`` (float64) in XLA's operations (XLA calls the C
    library's ``log``): ``x = 2^e (1 + f)`` with ``1 + f`` in [sqrt(1/2), sqrt(2)),
    ``log(1 + f) = f - f^2/2 + s (f^2/2 + R(s^2))``, ``s = f / (2 + f)``, ``|s| < 0.172``,
    the series R to ``s^22`` (remainder below 1e-18 relative); within ~1 ulp."""
    m, e = jnp.frexp(x)                      # x = m 2^e, m in [0.5, 1)
    low = m < 0.7071067811865476
    m = jnp.where(low, 2.0 * m, m)
    e = (e - low.astype(e.dtype)).astype(x.dtype)
    f = m - 1.0                              # exact
    s = f / (2.0 + f)
    z = s * s
    r = _LOG[-1]
    for c in _LOG[-2::-1]:
        r = r * z + c
    hf = 0.5 * f * f
    return e * _LN2_HI + ((f - (hf - s * (hf + z * r))) + e * _LN2_LO)


def power(x, p):
    """``x ** p`` for ``x >= 0`` (``0 ** 0 = 1``; NaN for ``x < 0``), elementwise, float64:
    ``exp(p log x)`` in XLA's operations (XLA calls the C library's ``pow`` and ``log``;
    its ``exp`` is its own). The log's rounding is multiplied by ``|p log x|``: up to
    ~2 + 2 |p log x| ulp (``tests/test_trig.py``; 11 ulp over the memory's
    ``[0.5, 1] ** 10``), against the C library's 0.5, and far below the model's
    sensitivity. The derivative is ``x ** p``'s own. Other dtypes: ``x ** p``."""
    if jnp.result_type(x, p) != jnp.float64:
        return jnp.asarray(x) ** p
    return _power64(x, p)


@jax.custom_jvp
def _power64(x, p):
    pos = x > 0
    y = jnp.exp(p * _log(jnp.where(pos, x, 1.0)))
    return jnp.where(pos, y, jnp.where(x == 0, jnp.where(p == 0, 1.0, 0.0), jnp.nan))


_power64.defjvps(lambda dx, y, x, p: p * _power64(x, p - 1.0) * dx,
                 lambda dp, y, x, p: jnp.where(x > 0, y * _log(jnp.where(x > 0, x, 1.0)), 0.0) * dp)
