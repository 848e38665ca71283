"""Derived measures per stride, computed from the simulation's records.

Conventions (docs/MODEL.md "Outputs"):

* Step length of step k: ``D = 2 |sin theta_end|``. Odd steps end on belt 2,
  even steps on belt 1.
* ``step_length_asymmetry_belt1fast``: the release's
  ``(D_even - D_odd) / (D_even + D_odd)``, eq. 9 when belt 1 is fast.
  ``step_length_asymmetry``: eq. 9 relative to the belt that is actually
  fast at the stride's start (sign flipped when belt 2 is faster; the
  release's convention on tied belts).
* ``step_time_asymmetry``: eq. 9, ``(T_fast - T_slow) / (T_fast + T_slow)``
  with stance times (odd stances on belt 1). The release's code uses the
  opposite sign; ``step_time_asymmetry_release`` keeps it.
* Stride frequency: ``1 / (stance_odd + stance_even)`` (per time unit).
* Metabolic rate seen by indirect calorimetry: the stride energy rate
  through a first-order lag (44 s), started at the mean of the first 30
  strides, input linear between stride end times.
"""

import jax
import jax.numpy as jnp

from ..numerics import trig
from ..model import constants as C
from ..model.walker import energy_rate

CALORIMETRY_TAU_S = 44.0


def step_lengths(theta_end):
    """(..., 2) step lengths of the odd and even step."""
    return 2.0 * jnp.abs(trig.sin(theta_end))


def _asym(a, b):
    return (a - b) / (a + b)


def relative_to_fast_belt(x, v_belt):
    """An asymmetry in the belt-1-fast convention, made relative to the belt that is
    actually faster (sign flipped where |v2| > |v1|; tied belts keep the sign)."""
    return jnp.where(jnp.abs(v_belt[..., 1]) > jnp.abs(v_belt[..., 0]), -x, x)


def step_length_asymmetry(theta_end, v_belt=None):
    """Step length asymmetry (eq. 9) per stride.

    Args:
      theta_end: (..., 2) end-of-stance angles of the odd and even step.
      v_belt: (..., 2) belt speeds; if given, relative to the faster belt.
    """
    D = step_lengths(theta_end)
    sla = _asym(D[..., 1], D[..., 0])
    return sla if v_belt is None else relative_to_fast_belt(sla, v_belt)


def step_time_asymmetry(stance_time, v_belt=None):
    """Step time asymmetry (eq. 9, stance on fast minus slow) per stride."""
    sta = _asym(stance_time[..., 0], stance_time[..., 1])
    return sta if v_belt is None else relative_to_fast_belt(sta, v_belt)


def stride_frequency(stance_time):
    """Strides per non-dimensional time unit, 1 / (stance_odd + stance_even)."""
    return 1.0 / jnp.sum(stance_time, axis=-1)


def calorimetry(rate, t_end, tau, n_start: int = 30):
    """First-order lag of the stride energy rate, as calorimetry measures it.

    ``x' = (u(t) - x) / tau`` with ``u`` linear between stride end times,
    solved exactly on each interval, ``x`` starting at the mean of the
    first ``n_start`` strides.

    Args:
      rate: (N,) energy rate per stride (NaN after a fall is held).
      t_end: (N,) stride end times (same time unit as ``tau``).
      tau: lag time constant (non-dimensional: 44 s / time unit).
      n_start: strides averaged for the initial value.

    Returns:
      (N,) lagged rate at the stride end times.
    """
    x0 = jnp.nanmean(rate[:n_start])

    def body(x, inp):
        u0, u1, dt = inp
        ok = jnp.isfinite(u0) & jnp.isfinite(u1) & jnp.isfinite(dt) & (dt > 0)
        dt = jnp.where(ok, dt, 1.0)
        a = jnp.exp(-dt / tau)
        slope = (u1 - u0) / dt
        # Exact solution for a linear input u0 + slope s on [0, dt].
        x_new = u1 - slope * tau + (x - u0 + slope * tau) * a
        x_new = jnp.where(ok, x_new, x)
        return x_new, x_new

    u_prev = jnp.concatenate([rate[:1], rate[:-1]])
    dt = jnp.concatenate([jnp.zeros(1), jnp.diff(t_end)])
    _, xs = jax.lax.scan(body, x0, (u_prev, rate, dt))
    return xs.at[0].set(x0)


def per_stride(records: dict, leg_length: float = C.LEG_LENGTH) -> dict:
    """Derived measures of one participant's records (needs theta_end,
    stance_time, v_belt, step_energy, step_time, t_end).

    Returns a dict of (N,) arrays: ``step_length_odd``, ``step_length_even``,
    ``step_length_asymmetry`` (faster belt), ``step_length_asymmetry_belt1fast``,
    ``step_time_asymmetry`` (eq. 9), ``step_time_asymmetry_release``,
    ``stride_frequency_hz``, ``stride_period`` (s), ``energy_rate``,
    ``metabolic_rate_calorimetry``.
    """
    th, vb, st = records["theta_end"], records["v_belt"], records["stance_time"]
    D = step_lengths(th)
    rate = energy_rate(records["step_energy"], records["step_time"])
    unit = C.time_unit(leg_length)
    sta = step_time_asymmetry(st, vb)
    return {
        "step_length_odd": D[..., 0],
        "step_length_even": D[..., 1],
        "step_length_asymmetry": step_length_asymmetry(th, vb),
        "step_length_asymmetry_belt1fast": step_length_asymmetry(th),
        "step_time_asymmetry": sta,
        "step_time_asymmetry_release": -sta,
        "stride_frequency_hz": stride_frequency(st) / unit,
        "stride_period": jnp.sum(records["step_time"], axis=-1) * unit,
        "energy_rate": rate,
        "metabolic_rate_calorimetry": calorimetry(rate, records["t_end"],
                                                  CALORIMETRY_TAU_S / unit),
    }
