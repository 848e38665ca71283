"""Smooth relaxations of the model's hard switches (``Config.relax``; 0 = exact).

One temperature ``T`` (``Config.relax``, static, >= 0) relaxes every hard
switch of a stride; each switch compares a quantity with its threshold on a
natural scale, so that one temperature means the same for all: the switch
goes from 12% to 88% over ``x`` in ``[-2 T scale, 2 T scale]``.

==================================  ==========================  ==============================
switch                              quantity ``x`` (> 0: on)    natural scale
==================================  ==========================  ==============================
memory formation, cost comparison   ``J_mem - J``               ``|J0|`` (``nominal_energy``; 1 if 0)
memory formation, memory away       ``-cos``                    1 (a cosine)
cosine truncation of memory use     ``cos``                     1
energy gate of memory use           ``last_J - J_mem``          ``|J0|`` (1 if 0)
prediction-error gate (learner)     ``thr - |residual|``        ``thr`` (``prediction_error_threshold``)
trust-region clip (learner)         ``|step| / radius``         1 (relative to the radius)
==================================  ==========================  ==============================

At ``T = 0`` every caller keeps the release's exact expression (a static
branch: bitwise the release). Steps are logistic sigmoids; the clip
``min(1, radius/|d|)`` becomes ``1 / smooth_max(1, |d|/radius)`` with
``smooth_max(a, b) = b + T softplus((a - b)/T)``.
"""

import jax
import jax.numpy as jnp

#: Temperatures are compared with 0 as Python floats (static): 0 keeps the exact switch.
EXACT = 0.0


def validate(temperature) -> float:
    """``temperature`` as a float, or a ValueError naming ``relax``."""
    try:
        t = float(temperature)
    except (TypeError, ValueError):
        raise ValueError(f"config relax={temperature!r}: must be a number >= 0 (0: exact)") from None
    if not t >= 0.0 or t == float("inf"):
        raise ValueError(f"config relax={temperature!r}: must be a finite number >= 0 (0: exact)")
    return t


def step(x, temperature: float, scale=1.0):
    """Heaviside ``x > 0`` (1.0 / 0.0), relaxed to ``sigmoid(x / (T scale))`` at ``T > 0``."""
    if temperature == EXACT:
        return jnp.where(x > 0, 1.0, 0.0)
    return jax.nn.sigmoid(x / (temperature * scale))


def cost_scale(J0):
    """The natural scale of a cost comparison: ``|J0|``, or 1 where ``J0 = 0``."""
    a = jnp.abs(J0)
    return jnp.where(a > 0, a, 1.0)


def soft_or(a, b):
    """``a or b`` for weights in [0, 1] (exact for 0/1 inputs)."""
    return a + b - a * b


def smooth_max(a, b, temperature: float):
    """``max(a, b)``, relaxed to ``b + T softplus((a - b) / T)`` at ``T > 0``."""
    if temperature == EXACT:
        return jnp.maximum(a, b)
    return b + temperature * jax.nn.softplus((a - b) / temperature)


def clip_factor(norm, radius, temperature: float):
    """Trust-region factor ``min(1, radius / norm)``, relaxed as ``1 / smooth_max(1, norm/radius)``.

    Only used at ``T > 0`` (the exact site keeps the release's expression);
    a zero radius gives 0 (no step).
    """
    ok = radius > 0
    u = norm / jnp.where(ok, radius, 1.0)
    return jnp.where(ok, 1.0 / smooth_max(1.0, u, temperature), 0.0)
