"""Belt schedules: piecewise-linear speeds, piecewise-constant accelerations.

A schedule is a table of knots ``(t_k, v1_k, v2_k)``. Speed is the linear
interpolation, extrapolated linearly outside the table; acceleration is the
slope of the segment ``[t_k, t_{k+1})``, 0 after the last knot and the first
slope before the first knot. Belt index 0 is belt 1, index 1 is belt 2.
"""

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

#: Time used to pad schedules of a batch to the same number of knots.
PAD_TIME = 1.0e9


class BeltSchedule(NamedTuple):
    """Knot table of a belt schedule.

    Attributes:
      t: (K,) knot times, non-decreasing, non-dimensional.
      v: (K, 2) belt speeds at the knots (negative: belts move backwards).
    """

    t: jnp.ndarray
    v: jnp.ndarray


def make_schedule(knots) -> BeltSchedule:
    """Build a schedule from rows ``[t, v1, v2]`` (at least one row).

    Raises:
      ValueError: on a bad shape, non-finite values or decreasing times.
    """
    k = np.asarray(knots, dtype=np.float64)
    if k.ndim != 2 or k.shape[1] != 3 or k.shape[0] < 1:
        raise ValueError(f"schedule: expected rows [t, v1, v2], got shape {k.shape}")
    if not np.all(np.isfinite(k)):
        raise ValueError("schedule: knots must be finite")
    if np.any(np.diff(k[:, 0]) < 0):
        raise ValueError("schedule: knot times must be non-decreasing")
    if k.shape[0] == 1:
        k = np.vstack([k, [k[0, 0] + PAD_TIME, k[0, 1], k[0, 2]]])
    return BeltSchedule(t=jnp.asarray(k[:, 0]), v=jnp.asarray(k[:, 1:]))


def pad_schedule(schedule: BeltSchedule, n_knots: int) -> BeltSchedule:
    """Append flat knots far in the future so that the table has ``n_knots`` rows."""
    t = np.asarray(schedule.t)
    v = np.asarray(schedule.v)
    extra = n_knots - t.shape[0]
    if extra < 0:
        raise ValueError(f"schedule: has {t.shape[0]} knots, more than {n_knots}")
    t_pad = max(PAD_TIME, t[-1] + 1.0) + np.arange(extra, dtype=np.float64)
    return BeltSchedule(
        t=jnp.asarray(np.concatenate([t, t_pad])),
        v=jnp.asarray(np.concatenate([v, np.repeat(v[-1:], extra, axis=0)])),
    )


def _search(knots, t, side):
    """searchsorted with a method suited to the (static) table size."""
    method = "compare_all" if knots.shape[-1] <= 64 else "scan"
    return jnp.searchsorted(knots, t, side=side, method=method)


def _segment(schedule: BeltSchedule, t):
    """Index of the segment holding ``t``, clipped to the table: shape ()."""
    i = _search(schedule.t, t, "right") - 1
    return jnp.clip(i, 0, schedule.t.shape[0] - 2)


def _slope(schedule: BeltSchedule, i, belt: int):
    dt = schedule.t[i + 1] - schedule.t[i]
    dv = schedule.v[i + 1, belt] - schedule.v[i, belt]
    return jnp.where(dt > 0, dv / jnp.where(dt > 0, dt, 1.0), 0.0)


def speed(schedule: BeltSchedule, t, belt: int):
    """Speed of belt ``belt`` (0 or 1) at time ``t``."""
    i = _segment(schedule, t)
    return schedule.v[i, belt] + _slope(schedule, i, belt) * (t - schedule.t[i])


def speeds(schedule: BeltSchedule, t):
    """Both belt speeds at time ``t``: shape (2,) (or t.shape + (2,))."""
    return jnp.stack([speed(schedule, t, 0), speed(schedule, t, 1)], axis=-1)


def accel(schedule: BeltSchedule, t, belt: int):
    """Acceleration of belt ``belt`` at time ``t`` (0 after the last knot)."""
    i = _segment(schedule, t)
    return jnp.where(t >= schedule.t[-1], 0.0, _slope(schedule, i, belt))


def next_knot(schedule: BeltSchedule, t):
    """First knot time strictly after ``t`` (``inf`` if none)."""
    i = _search(schedule.t, t, "right")
    n = schedule.t.shape[0]
    return jnp.where(i < n, schedule.t[jnp.minimum(i, n - 1)], jnp.inf)


def min_knot_gap(schedule: BeltSchedule) -> float:
    """Smallest positive gap between knot times of one or a batch of schedules (``inf``: flat)."""
    t = np.asarray(schedule.t)
    t = t.reshape(-1, t.shape[-1])   # one row per schedule of a batch
    gaps = np.diff(t, axis=-1)
    gaps = gaps[(gaps > 0) & (t[:, 1:] < PAD_TIME)]
    return float(gaps.min()) if gaps.size else float("inf")
