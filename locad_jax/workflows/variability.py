"""Per-participant parameter distributions: participants who differ like people.

A distribution is written as text, ``KIND:ARGS``, and is centred on the
parameter's nominal value (its value in the experiment, after settings,
overrides and a sweep point's changes):

``lognormal:CV``
    log-normal with coefficient of variation ``CV`` (> 0) and **mean at the
    nominal value** (as the release's ``learning_rate_spread``, whose mean is
    the nominal): ``x = nominal exp(s z - s^2/2)``, ``s^2 = log(1 + CV^2)``,
    ``z ~ N(0, 1)``. Positive values only: allowed where the parameter's range
    is ``[lo, inf]`` with ``lo <= 0`` and the nominal value is > 0; rejected
    otherwise.
``normal:SD`` or ``normal:PCT%``
    normal with mean at the nominal value and standard deviation ``SD`` in the
    parameter's unit, or ``PCT`` percent of the nominal value's magnitude. It
    can reach any value, so it is **rejected** for a parameter with a finite
    bound (``lo`` or ``hi``); use ``truncnormal`` there.
``truncnormal:SD[:LO:HI]`` (``SD`` also as ``PCT%``)
    the normal above **truncated** to ``[LO, HI]`` (default: the parameter's
    own range; given bounds must lie inside it and around the nominal value).
    Its mean is the nominal value only when the truncation is symmetric.
``uniform:LO:HI``
    uniform on ``[LO, HI)`` (absolute values, in the parameter's unit);
    rejected unless inside the parameter's range.
``none`` (or ``lognormal:0``, ``normal:0``)
    no variation.

Each draw uses the participant's own key folded with a constant of the
parameter's name (:func:`draw_key`), apart from its simulation noise, the
belt noise, the release's learning-rate spread and the other parameters'
draws: a participant's values depend only on the seed, its index and the
distribution, not on the population size, the chunking or which other
parameters vary.
"""

from __future__ import annotations

import math
import zlib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..model.params import specs
from ..numerics import compiler, portable
from ..population.streams import stream_key

KINDS = ("lognormal", "normal", "truncnormal", "uniform")
SYNTAX = ("lognormal:CV, normal:SD (or normal:PCT%), truncnormal:SD[:LO:HI], uniform:LO:HI "
          "or none")


class Dist(NamedTuple):
    """A parsed distribution (see the module's docstring).

    Attributes:
      kind: one of :data:`KINDS` or "none".
      scale: CV (lognormal) or SD (normal, truncnormal); 0 for uniform.
      relative: the SD is a fraction of the nominal value (``PCT%``).
      lo, hi: uniform's bounds; truncnormal's (None: the parameter's range).
      text: the text it was parsed from (recorded in run.json, tables).
    """

    kind: str
    scale: float = 0.0
    relative: bool = False
    lo: float | None = None
    hi: float | None = None
    text: str = "none"

    @property
    def none(self) -> bool:
        return self.kind == "none" or (self.kind != "uniform" and self.scale == 0.0)


def _num(name, text, what, item):
    try:
        v = float(item)
    except ValueError:
        raise ValueError(f"vary {name}: {text!r}: {what} {item!r} is not a number "
                         f"(syntax: {SYNTAX})") from None
    if not math.isfinite(v):
        raise ValueError(f"vary {name}: {text!r}: {what} must be finite")
    return v


def parse(name: str, text) -> Dist:
    """``"lognormal:0.25"`` (and the other forms) to a :class:`Dist`.

    A number alone means a log-normal CV (``0.25`` is ``lognormal:0.25``).
    ValueError names the parameter and the syntax.
    """
    if isinstance(text, Dist):
        return text
    if isinstance(text, bool):
        raise ValueError(f"vary {name}: {text!r} is not a distribution ({SYNTAX})")
    if isinstance(text, (int, float)):
        text = f"lognormal:{text!r}"
    if not isinstance(text, str):
        raise ValueError(f"vary {name}: {text!r} is not a distribution ({SYNTAX})")
    raw = text.strip()
    if raw.lower() == "none":
        return Dist("none", text="none")
    kind, _, rest = raw.partition(":")
    kind = kind.strip().lower()
    if kind not in KINDS:
        raise ValueError(f"vary {name}: unknown distribution {kind!r} in {text!r}; "
                         f"known: {SYNTAX}")
    args = [a.strip() for a in rest.split(":")] if rest else []

    def sd(item):
        rel = item.endswith("%")
        v = _num(name, text, "the SD" if kind != "lognormal" else "the CV",
                 item[:-1] if rel else item)
        if v < 0:
            raise ValueError(f"vary {name}: {text!r}: the {'CV' if kind == 'lognormal' else 'SD'}"
                             f" must be >= 0")
        return (v / 100.0 if rel else v), rel

    if kind == "lognormal":
        if len(args) != 1 or args[0].endswith("%"):
            raise ValueError(f"vary {name}: {text!r}: expected lognormal:CV (e.g. lognormal:0.25)")
        cv, _ = sd(args[0])
        return Dist(kind, cv, text=raw)
    if kind == "normal":
        if len(args) != 1:
            raise ValueError(f"vary {name}: {text!r}: expected normal:SD or normal:PCT%")
        s, rel = sd(args[0])
        return Dist(kind, s, rel, text=raw)
    if kind == "truncnormal":
        if len(args) not in (1, 3):
            raise ValueError(f"vary {name}: {text!r}: expected truncnormal:SD or "
                             "truncnormal:SD:LO:HI")
        s, rel = sd(args[0])
        lo = hi = None
        if len(args) == 3:
            lo, hi = (_num(name, text, "bound", a) for a in args[1:])
            if not lo < hi:
                raise ValueError(f"vary {name}: {text!r}: needs LO < HI")
        return Dist(kind, s, rel, lo, hi, raw)
    if len(args) != 2:
        raise ValueError(f"vary {name}: {text!r}: expected uniform:LO:HI")
    lo, hi = (_num(name, text, "bound", a) for a in args)
    if not lo < hi:
        raise ValueError(f"vary {name}: {text!r}: needs LO < HI")
    return Dist(kind, 0.0, False, lo, hi, raw)


def parse_items(items, flag: str = "--vary") -> dict:
    """``["NAME=DIST", ...]`` to ``{name: Dist}`` (scalar parameters of the tree only)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"{flag} {item!r}: expected NAME=DIST ({SYNTAX})")
        name, text = (x.strip() for x in item.split("=", 1))
        check_name(name, flag)
        out[name] = parse(name, text)
    return out


def check_name(name: str, where: str = "vary") -> None:
    """ValueError unless ``name`` is a scalar traced parameter."""
    known = specs()
    if name not in known:
        scalars = [n for n, leaf in known.items() if leaf.spec.shape == ()]
        raise ValueError(f"{where} {name}: unknown parameter; known (scalar): {', '.join(scalars)}")
    if known[name].spec.shape != ():
        raise ValueError(f"{where} {name}: has shape {known[name].spec.shape}; only scalar "
                         "parameters can vary per participant")


def bounds(dist: Dist, spec) -> tuple:
    """The support ``(lo, hi)`` of the distribution's values (None: unbounded)."""
    if dist.kind == "truncnormal":
        return (spec.lo if dist.lo is None else dist.lo, spec.hi if dist.hi is None else dist.hi)
    if dist.kind == "uniform":
        return dist.lo, dist.hi
    if dist.kind == "lognormal":
        return 0.0, None
    return None, None


def validate(name: str, dist: Dist, nominal) -> None:
    """Reject a distribution that could leave the parameter's range ``[lo, hi]``.

    lognormal: needs ``lo <= 0``, no finite ``hi`` and a nominal value > 0;
    normal: needs an unbounded parameter; truncnormal: is truncated to the
    range (its own bounds, if given, must lie inside it and around the nominal
    value); uniform: needs ``[LO, HI)`` inside the range. ValueError names the
    parameter and its range.
    """
    check_name(name)
    if dist.none:
        return
    spec = specs()[name].spec
    rng = spec.range_text()
    nominal = float(np.asarray(nominal))
    where = f"vary {name}={dist.text!r}"
    if dist.kind == "lognormal":
        if (spec.lo is not None and spec.lo > 0) or spec.hi is not None:
            raise ValueError(f"{where}: a log-normal takes any positive value, outside "
                             f"{name}'s allowed range {rng}; use truncnormal or uniform")
        if not nominal > 0:
            raise ValueError(f"{where}: a log-normal needs a positive nominal value, "
                             f"{name} is {nominal:g} (allowed range {rng})")
    elif dist.kind == "normal":
        if spec.lo is not None or spec.hi is not None:
            raise ValueError(f"{where}: a normal can cross the bounds of {name}'s allowed range "
                             f"{rng}; use truncnormal:SD (truncated to the range) instead")
    else:
        lo, hi = bounds(dist, spec)
        for v, side in ((lo, "lower"), (hi, "upper")):
            if v is None or (spec.lo is not None and v < spec.lo) or (
                    spec.hi is not None and v > spec.hi):
                if v is None and dist.kind == "truncnormal":
                    continue
                raise ValueError(f"{where}: the {side} bound {v} is outside {name}'s allowed "
                                 f"range {rng}")
        if dist.kind == "truncnormal" and not (
                (lo is None or lo <= nominal) and (hi is None or nominal <= hi)):
            raise ValueError(f"{where}: the nominal value {nominal:g} of {name} is outside the "
                             f"truncation [{lo}, {hi}]")


def draw_key(key, name: str):
    """The key of parameter ``name``'s draw for one participant's key."""
    return stream_key(key, "distributions", zlib.crc32(name.encode()) & 0x7FFFFFFF)


def draw(keys, name: str, dist: Dist, nominal):
    """(P,) values of ``name`` for participants with ``keys``, float64.

    Not validated here (see :func:`validate`); ``nominal`` is a scalar. One
    compiled program per distribution and population size; every value is
    computed from its own key alone (elementwise), so a participant's value
    does not depend on the population.
    """
    spec = specs()[name].spec
    return _draw(keys, jnp.asarray(nominal, jnp.float64), name, dist, spec.lo, spec.hi)


@compiler.jit(static_argnums=(2, 3, 4, 5))
def _draw(keys, nominal, name, dist, spec_lo, spec_hi):
    n = keys.shape[0]
    ks = jax.vmap(lambda k: draw_key(k, name))(keys)
    if dist.none:
        return jnp.broadcast_to(nominal, (n,))
    if dist.kind == "uniform":
        u = jax.vmap(lambda k: jax.random.uniform(k, dtype=jnp.float64))(ks)
        return dist.lo + (dist.hi - dist.lo) * u
    z = jax.vmap(portable.normal)(ks)
    if dist.kind == "lognormal":
        s = math.sqrt(math.log1p(dist.scale ** 2))
        return nominal * jnp.exp(s * z - 0.5 * s * s)
    sd = dist.scale * jnp.abs(nominal) if dist.relative else jnp.asarray(dist.scale, jnp.float64)
    if dist.kind == "normal":
        return nominal + sd * z
    lo = spec_lo if dist.lo is None else dist.lo
    hi = spec_hi if dist.hi is None else dist.hi
    safe = jnp.where(sd > 0, sd, 1.0)
    a = -jnp.inf if lo is None else (lo - nominal) / safe
    b = jnp.inf if hi is None else (hi - nominal) / safe
    t = jax.vmap(lambda k: portable.truncated_normal(k, a, b))(ks)
    x = jnp.clip(nominal + sd * t, -jnp.inf if lo is None else lo,
                 jnp.inf if hi is None else hi)
    return jnp.where(sd > 0, x, nominal)


def describe(varied: dict) -> str:
    """``"learning_rate ~ lognormal:0.25, ..."`` ("none" when empty)."""
    if not varied:
        return "none"
    return ", ".join(f"{k} ~ {text(v)}" for k, v in sorted(varied.items()))


def text(v) -> str:
    """A varied entry as text: a Dist's text, ``uniform:LO:HI`` for a ``(lo, hi)`` pair."""
    if isinstance(v, Dist):
        return v.text
    lo, hi = v
    return f"uniform:{lo:g}:{hi:g}"


__all__ = ["Dist", "KINDS", "SYNTAX", "bounds", "check_name", "describe", "draw", "draw_key",
           "parse", "parse_items", "text", "validate"]
