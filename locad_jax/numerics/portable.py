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

And XLA's CPU code calls the C library for float64 ``log`` and ``pow`` (and through
``log1p`` in ``erf_inv``, so in JAX's normal draws): :func:`power`, :func:`erf_inv`,
:func:`normal` and :func:`truncated_normal` compute them in XLA's own operations.
"""

import math
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np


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


#: Giles, "Approximating the erfinv function" (GPU Computing Gems Jade Edition, 2011),
#: double precision: ``erfinv(x) / x`` as a polynomial in ``w - 3.125`` (``w < 6.25``),
#: ``sqrt(w) - 3.25`` (``w < 16``) or ``sqrt(w) - 5``, ``w = -log((1 - x)(1 + x))``; the
#: coefficients from the highest degree.
_ERF_INV = (
    (6.25, 3.125, False, (
        -3.6444120640178196996e-21, -1.685059138182016589e-19, 1.2858480715256400167e-18,
        1.115787767802518096e-17, -1.333171662854620906e-16, 2.0972767875968561637e-17,
        6.6376381343583238325e-15, -4.0545662729752068639e-14, -8.1519341976054721522e-14,
        2.6335093153082322977e-12, -1.2975133253453532498e-11, -5.4154120542946279317e-11,
        1.051212273321532285e-09, -4.1126339803469836976e-09, -2.9070369957882005086e-08,
        4.2347877827932403518e-07, -1.3654692000834678645e-06, -1.3882523362786468719e-05,
        0.0001867342080340571352, -0.00074070253416626697512, -0.0060336708714301490533,
        0.24015818242558961693, 1.6536545626831027356)),
    (16.0, 3.25, True, (
        2.2137376921775787049e-09, 9.0756561938885390979e-08, -2.7517406297064545428e-07,
        1.8239629214389227755e-08, 1.5027403968909827627e-06, -4.013867526981545969e-06,
        2.9234449089955446044e-06, 1.2475304481671778723e-05, -4.7318229009055733981e-05,
        6.8284851459573175448e-05, 2.4031110387097893999e-05, -0.0003550375203628474796,
        0.00095328937973738049703, -0.0016882755560235047313, 0.0024914420961078508066,
        -0.0037512085075692412107, 0.005370914553590063617, 1.0052589676941592334,
        3.0838856104922207635)),
    (math.inf, 5.0, True, (
        -2.7109920616438573243e-11, -2.5556418169965252055e-10, 1.5076572693500548083e-09,
        -3.7894654401267369937e-09, 7.6157012080783393804e-09, -1.4960026627149240478e-08,
        2.9147953450901080826e-08, -6.7711997758452339498e-08, 2.2900482228026654717e-07,
        -9.9298272942317002539e-07, 4.5260625972231537039e-06, -1.9681778105531670567e-05,
        7.5995277030017761139e-05, -0.00021503011930044477347, -0.00013871931833623122026,
        1.0103004648645343977, 4.8499064014085844221)),
)


def erf_inv(x):
    """Inverse error function, elementwise, float64, in XLA's operations: Giles's
    polynomials (:data:`_ERF_INV`) with this module's logarithm (XLA's own ``erf_inv``
    calls the C library's ``log`` through ``log1p`` for half its range). ``±inf`` at
    ``±1``, NaN beyond. Other dtypes: ``jax.scipy.special.erfinv``."""
    x = jnp.asarray(x)
    if x.dtype != jnp.float64:
        return jax.scipy.special.erfinv(x)
    inside = jnp.abs(x) < 1.0
    w = -_log(jnp.where(inside, (1.0 - x) * (1.0 + x), 0.5))
    p = jnp.zeros_like(x)
    for bound, shift, root, coefficients in reversed(_ERF_INV):
        t = (jnp.sqrt(w) if root else w) - shift
        q = jnp.full_like(x, coefficients[0])
        for c in coefficients[1:]:
            q = q * t + c
        p = jnp.where(w < bound, q, p)
    return jnp.where(inside, p * x, jnp.where(jnp.abs(x) == 1.0, x * jnp.inf, jnp.nan))


def normal(key, shape=(), dtype=jnp.float64):
    """Standard normal draws of ``shape`` from ``key``: ``jax.random.normal``'s recipe
    (a uniform draw on (-1, 1), ``sqrt(2) erf_inv(u)``) with :func:`erf_inv`, so the same
    bits on every machine. Other dtypes: ``jax.random.normal``."""
    if jnp.dtype(dtype) != jnp.float64:
        return jax.random.normal(key, shape, dtype)
    return _through_erf_inv(key, shape, np.nextafter(-1.0, 0.0), 1.0)


def _through_erf_inv(key, shape, lo, hi):
    """``sqrt(2) erf_inv(u)`` of uniform draws ``u`` on [``lo``, ``hi``), float64."""
    return math.sqrt(2.0) * erf_inv(jax.random.uniform(key, shape, jnp.float64, lo, hi))


def truncated_normal(key, lower, upper, shape=None, dtype=jnp.float64):
    """Standard normal draws truncated to (``lower``, ``upper``): ``jax.random.truncated_normal``'s
    recipe with :func:`erf_inv`. Other dtypes: ``jax.random.truncated_normal``."""
    if jnp.dtype(dtype) != jnp.float64:
        return jax.random.truncated_normal(key, lower, upper, shape, dtype)
    lower, upper = jnp.asarray(lower, jnp.float64), jnp.asarray(upper, jnp.float64)
    if shape is None:
        shape = jnp.broadcast_shapes(lower.shape, upper.shape)
    a = jax.scipy.special.erf(lower / math.sqrt(2.0))
    b = jax.scipy.special.erf(upper / math.sqrt(2.0))
    z = _through_erf_inv(key, shape, a, b)
    return jnp.clip(z, jnp.nextafter(jax.lax.stop_gradient(lower), jnp.inf),
                    jnp.nextafter(jax.lax.stop_gradient(upper), -jnp.inf))
