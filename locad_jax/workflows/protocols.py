"""Protocols as data: belt schedules built from phases in people's units.

A protocol is a list of phases, each a duration in seconds at two belt
speeds, joined by linear ramps (``ramp_s`` seconds before each phase; the
protocol's default, the release's ``transitionTime``, unless the phase gives
its own). Speeds are non-dimensional as the release writes them (belt 1
first, negative) or m/s (``speeds_in="m/s"``). A phase of 0 s is a pure ramp
(gradual protocols). Belt-noise recipes (paper Fig. 7) add noise to one
stretch of the noiseless schedule, drawn from a JAX key per participant.
JAX is imported only where a schedule is built, so that listing protocols
and experiments stays fast.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from ..model import constants as C


class Phase(NamedTuple):
    """A phase of constant belt speeds.

    Attributes:
      seconds: duration at these speeds (s, >= 0; 0: the ramp's end point only).
      v1, v2: belt speeds (non-dimensional, or m/s per the protocol).
      label: name of the phase (e.g. "baseline", "adaptation").
      ramp_s: ramp into this phase (s), or None for the protocol's default.
    """

    seconds: float
    v1: float
    v2: float
    label: str = ""
    ramp_s: float | None = None


def minutes(m: float) -> float:
    """Seconds in ``m`` minutes."""
    return 60.0 * m


class BeltNoise(NamedTuple):
    """A belt-noise recipe (PROTOCOLS.md), applied between two noiseless knots.

    Attributes:
      first_knot, last_knot: 0-based indices of the noiseless knots that
        bound the noisy stretch.
      sd_mps: standard deviation of the noise added to belt 1 (m/s).
      dt_s: spacing of the noise knots (s).
      max_accel: clip successive differences to this belt acceleration
        (m/s^2, times L/g as the release does), or None.
      floor_mps: belt 1 never faster than this (m/s), or None.
      scale_belt2: belt 2 keeps its ratio to belt 1 (else it gets no noise).
    """

    first_knot: int
    last_knot: int
    sd_mps: float
    dt_s: float
    max_accel: float | None = None
    floor_mps: float | None = None
    scale_belt2: bool = False


class Protocol(NamedTuple):
    """Phases joined by ramps, optionally with belt noise.

    Attributes:
      phases: the phases in order.
      ramp_s: default duration of the ramp before each phase (s, >= 0).
      leg_length: leg length for non-dimensionalisation (m).
      speeds_in: "nondim" or "m/s".
      noise: a :class:`BeltNoise` recipe, or None.
    """

    phases: Sequence[Phase]
    ramp_s: float = 10.0
    leg_length: float = C.LEG_LENGTH
    speeds_in: str = "nondim"
    noise: BeltNoise | None = None

    def knots(self) -> np.ndarray:
        """(K, 3) rows ``[t, v1, v2]`` of the noiseless schedule, non-dimensional."""
        if not self.phases:
            raise ValueError("protocol: needs at least one phase")
        if self.speeds_in not in ("nondim", "m/s"):
            raise ValueError(f"protocol speeds_in={self.speeds_in!r}: 'nondim' or 'm/s'")
        tu = C.time_unit(self.leg_length)
        su = C.speed_unit(self.leg_length) if self.speeds_in == "m/s" else 1.0
        rows, t = [], 0.0
        for j, ph in enumerate(self.phases):
            ramp = self.ramp_s if ph.ramp_s is None else ph.ramp_s
            if not (ph.seconds >= 0 and ramp >= 0):
                raise ValueError(f"protocol phase {j + 1}: seconds={ph.seconds} and ramp_s={ramp} "
                                 "must be >= 0")
            if j > 0:
                t += ramp
            v = [ph.v1 / su, ph.v2 / su]
            for tt in ([t, t + ph.seconds] if ph.seconds > 0 else [t]):
                row = [tt / tu, *v]
                if not rows or rows[-1] != row:
                    rows.append(row)
            t += ph.seconds
        return np.asarray(rows)

    def schedule(self, key=None) -> BeltSchedule:
        """The belt schedule; with belt noise, one realization drawn from ``key``."""
        from ..model.schedule import BeltSchedule, make_schedule   # JAX: not at import

        if self.noise is None:
            return make_schedule(self.knots())
        if key is None:
            raise ValueError("protocol with belt noise: a key is required")
        t, v = noisy_knots(self, key)
        return BeltSchedule(t=t, v=v)

    def phase_bounds(self) -> list:
        """``[(label, t_start, t_end)]`` of each phase, non-dimensional.

        A 0-second phase (a gradual change) spans the ramp that leads to it.
        """
        tu = C.time_unit(self.leg_length)
        out, t = [], 0.0
        for j, ph in enumerate(self.phases):
            ramp = 0.0 if j == 0 else (self.ramp_s if ph.ramp_s is None else ph.ramp_s)
            t += ramp
            start = t - ramp if ph.seconds == 0 else t
            out.append((ph.label, start / tu, (t + ph.seconds) / tu))
            t += ph.seconds
        return out

    def span(self, label: str):
        """``(t_start, t_end)`` (non-dimensional) of the phases labelled ``label``, or None
        if none is. They must be consecutive phases joined without a ramp (so the
        table labels every stride between them ``label``); ValueError otherwise."""
        idx = [j for j, ph in enumerate(self.phases) if ph.label == label]
        if not idx:
            return None
        if idx != list(range(idx[0], idx[-1] + 1)):
            raise ValueError(f"protocol: the phases labelled {label!r} (phases "
                             f"{[j + 1 for j in idx]}) must be "
                             "consecutive")
        for j in idx[1:]:
            ramp = self.ramp_s if self.phases[j].ramp_s is None else self.phases[j].ramp_s
            if ramp != 0 or self.phases[j].seconds == 0:
                raise ValueError(f"protocol phase {j + 1}: a {label!r} phase after another one "
                                 "must have ramp_s=0 and seconds > 0")
        bounds = self.phase_bounds()
        # After the last phase the belts keep its speeds and its label (phase_labels).
        end = math.inf if idx[-1] == len(self.phases) - 1 else bounds[idx[-1]][2]
        return bounds[idx[0]][1], end

    def duration(self) -> float:
        """Total duration, non-dimensional."""
        return float(self.knots()[-1, 0])


def _noise_times(base: np.ndarray, recipe: BeltNoise, leg_length: float) -> np.ndarray:
    t0, t1 = base[recipe.first_knot, 0], base[recipe.last_knot, 0]
    dt = recipe.dt_s / C.time_unit(leg_length)
    n = int(np.floor((t1 - t0) / dt - 1.0 + 1e-9)) + 1   # t0 + k dt with one full dt to spare
    return np.concatenate([t0 + dt * np.arange(n), [t1]])


def noisy_knots(protocol: Protocol, key):
    """Belt-noise realization: ``(t (K,), v (K, 2))`` with a fixed K (vmappable over keys)."""
    import jax
    import jax.numpy as jnp

    from ..numerics import portable

    rec = protocol.noise
    base = protocol.knots()
    L = protocol.leg_length
    su = C.speed_unit(L)
    tn = _noise_times(base, rec, L)
    b1 = np.interp(tn, base[:, 0], base[:, 1])
    b2 = np.interp(tn, base[:, 0], base[:, 2])
    z = portable.normal(key, tn.shape) * (rec.sd_mps / su)
    z = z.at[:2].set(0.0).at[-2:].set(0.0)
    v1 = jnp.asarray(b1) + z
    if rec.max_accel is not None:
        amax = rec.max_accel * L / C.GRAVITY
        steps = jnp.asarray(np.diff(tn))

        def clip(prev, inp):
            target, dt = inp
            nxt = prev + jnp.clip(target - prev, -amax * dt, amax * dt)
            return nxt, nxt

        _, rest = jax.lax.scan(clip, v1[0], (v1[1:], steps))
        v1 = jnp.concatenate([v1[:1], rest])
    if rec.floor_mps is not None:
        v1 = jnp.maximum(v1, -rec.floor_mps / su)
    v2 = jnp.asarray(b2) * (v1 / jnp.asarray(b1)) if rec.scale_belt2 else jnp.asarray(b2)
    before, after = base[:rec.first_knot], base[rec.last_knot + 1:]
    t = np.concatenate([before[:, 0], tn, after[:, 0]])
    v = jnp.concatenate([jnp.asarray(before[:, 1:]), jnp.stack([v1, v2], axis=1),
                         jnp.asarray(after[:, 1:])])
    return jnp.asarray(t), v


def schedules(protocol: Protocol, keys) -> BeltSchedule:
    """One schedule per key: batched (P, K) for a noisy protocol, else shared."""
    import jax

    from ..model.schedule import BeltSchedule   # JAX: not at import

    if protocol.noise is None:
        return protocol.schedule()
    t, v = jax.vmap(lambda k: noisy_knots(protocol, k))(keys)
    return BeltSchedule(t=t, v=v)


def phase_codes(protocol: Protocol, t) -> tuple:
    """:func:`phase_labels` as codes: ``(codes (int16, t's shape), labels)``, the label
    of time ``t[i]`` being ``labels[codes[i]]`` (``labels[0]`` is "ramp")."""
    t = np.asarray(t)
    bounds = protocol.phase_bounds()
    labels = ["ramp"] + list(dict.fromkeys(label for label, _, _ in bounds))
    code = {label: i for i, label in enumerate(labels)}
    out = np.zeros(t.shape, np.int16)
    for label, a, b in bounds:
        out[(t >= a) & (t <= b)] = code[label]
    out[t > bounds[-1][2]] = code[bounds[-1][0]]
    return out, labels


def phase_labels(protocol: Protocol, t) -> np.ndarray:
    """Label of the phase (or "ramp") at each non-dimensional time in ``t``; after
    the protocol's end the belts keep their last speeds, so the last label."""
    codes, labels = phase_codes(protocol, t)
    return np.asarray(labels, dtype=object)[codes]


# --- The release's protocols ---------------------------------------------------

TIED, FAST, SLOW = -0.375, -0.5, -0.25


def _P(seconds, v1, v2=None, label="", ramp_s=None):
    return Phase(seconds, v1, v1 if v2 is None else v2, label, ramp_s)


CLASSIC_SPLIT_BELT = Protocol([
    _P(540, TIED, label="baseline"), _P(50, TIED, label="baseline"),
    _P(1790, FAST, SLOW, "adaptation"), _P(1790, TIED, label="post-adaptation"),
])

#: Explicit feedback (paper Fig. 10a; the paper gives no timing, these are chosen): the
#: classic protocol with visual feedback on step length asymmetry from 2 to 7 min of
#: the adaptation (protocol 1) or from 0.5 to 2.5 min of the de-adaptation (protocol
#: 2); the phase is split at unchanged speeds (ramp 0), so the belts are the classic's.
EXPLICIT_FEEDBACK_ADAPTATION = Protocol([
    _P(540, TIED, label="baseline"), _P(50, TIED, label="baseline"),
    _P(120, FAST, SLOW, "adaptation"), _P(300, FAST, SLOW, "explicit-feedback", ramp_s=0.0),
    _P(1370, FAST, SLOW, "adaptation after feedback", ramp_s=0.0),
    _P(1790, TIED, label="post-adaptation"),
])
EXPLICIT_FEEDBACK_DEADAPTATION = Protocol([
    _P(540, TIED, label="baseline"), _P(50, TIED, label="baseline"),
    _P(1790, FAST, SLOW, "adaptation"), _P(30, TIED, label="post-adaptation"),
    _P(120, TIED, label="explicit-feedback", ramp_s=0.0),
    _P(1640, TIED, label="post-adaptation after feedback", ramp_s=0.0),
])

_PAGLIARA_SPEEDS = [-0.35, -0.2625, -0.35, -0.4375, -0.35, -0.525, -0.35, -0.175, -0.35]
PAGLIARA_TIED = Protocol(
    [_P(120 if i == 0 else 117, v, label=("baseline" if i == 0 else f"speed {i}"))
     for i, v in enumerate(_PAGLIARA_SPEEDS)], ramp_s=3.0)

SAVINGS_TATA = Protocol([
    _P(540, TIED, label="baseline"), _P(50, TIED, label="baseline"),
    _P(2690, FAST, SLOW, "adaptation 1"), _P(1190, TIED, label="washout"),
    _P(1790, FAST, SLOW, "adaptation 2"),
])


def _interference(second_a_belt2_fast: bool):
    b = (SLOW, FAST) if second_a_belt2_fast else (FAST, SLOW)
    return Protocol([
        _P(300, TIED, label="baseline"), _P(890, FAST, SLOW, "A1"), _P(890, SLOW, label="washout 1"),
        _P(890, *b, "B" if second_a_belt2_fast else "A2"), _P(890, SLOW, label="washout 2"),
        _P(890, FAST, SLOW, "A3"),
    ])


MALONE_BASTIAN_TATATA = _interference(False)
MALONE_BASTIAN_TATBTA = _interference(True)

_MPS = dict(speeds_in="m/s", ramp_s=20.0)
NEW_INTERFERENCE_TA = Protocol([
    _P(60, -0.9, label="baseline"), _P(40, -0.9, label="baseline"),
    _P(580, -0.6, -1.2, "A"), _P(280, -0.6, label="post-adaptation"),
], **_MPS)
NEW_INTERFERENCE_TBA = Protocol([
    _P(60, -0.9, label="baseline"), _P(40, -0.9, label="baseline"),
    _P(580, -1.2, -0.6, "B"), _P(580, -0.6, -1.2, "A"), _P(280, -0.6, label="post-adaptation"),
], **_MPS)

SPLIT_ABRUPT_NO_NOISE = Protocol([
    _P(120, TIED, label="baseline"), _P(110, TIED, label="baseline"),
    _P(590, FAST, SLOW, "adaptation"), _P(590, SLOW, label="post-adaptation"),
])
SPLIT_ABRUPT_NOISY = Protocol([
    _P(120, -0.9, label="baseline"), _P(110, -0.9, label="baseline"),
    _P(590, -1.2, -0.6, "adaptation"), _P(590, -0.6, label="post-adaptation"),
], speeds_in="m/s", noise=BeltNoise(4, 5, sd_mps=0.04, dt_s=1.2, max_accel=0.1, floor_mps=1.5))

GELSY_ABRUPT = Protocol([
    _P(120, -0.4, label="baseline"), _P(110, -0.4, label="baseline"),
    _P(590, -0.5, -0.3, "adaptation"), _P(230, -0.3, label="post-adaptation"),
])
GELSY_GRADUAL = Protocol([
    _P(120, -0.4, label="baseline"), _P(120, -0.4, label="baseline", ramp_s=0.0),
    _P(0, -0.5, -0.3, "adaptation", ramp_s=600.0), _P(180, -0.3, label="post-adaptation"),
    _P(60, -0.3, label="post-adaptation", ramp_s=0.0),
])
GELSY_GRADUAL_NOISY = GELSY_GRADUAL._replace(
    noise=BeltNoise(2, 4, sd_mps=0.03, dt_s=3.0, scale_belt2=True))

GEN_SMALL = (-0.4375, -0.3125)
GENERALIZATION_AWB = Protocol([
    _P(300, TIED, label="baseline"), _P(50, TIED, label="baseline"),
    _P(1490, FAST, SLOW, "A"), _P(1490, TIED, label="washout"), _P(590, *GEN_SMALL, "B"),
])
GENERALIZATION_B = Protocol([
    _P(300, TIED, label="baseline"), _P(50, TIED, label="baseline"), _P(1490, *GEN_SMALL, "B"),
])
GENERALIZATION_BWB = Protocol([
    _P(300, TIED, label="baseline"), _P(50, TIED, label="baseline"),
    _P(1490, *GEN_SMALL, "B1"), _P(1490, TIED, label="washout"), _P(590, *GEN_SMALL, "B2"),
])


def _leech(fast):
    return Protocol([
        _P(360, -0.35, label="baseline"), _P(1497, fast, -0.35, "adaptation 1"),
        _P(1497, -0.35, label="washout"), _P(597, fast, -0.35, "adaptation 2"),
    ], ramp_s=3.0, leg_length=0.9)


LEECH_LARGE = _leech(-0.55)
LEECH_SMALL = _leech(-0.416666)

#: Tied belts; the exoskeleton (an experiment setting) switches on at 50 s, in phase 3.
EXO_TIED = Protocol([_P(15, -0.35, label="baseline"), _P(12, -0.35, label="baseline"),
                     _P(27, -0.35, label="exo on at 50 s"), _P(117, -0.35, label="exoskeleton")],
                    ramp_s=3.0)

#: Tied belts at the default speed (paper Fig. 2b): the added foot mass (an experiment
#: setting, ``body.added_*``) is worn during "adaptation". No ramps (the belts never change).
FOOT_MASS_TIED = Protocol([_P(300, -0.35, label="baseline"), _P(900, -0.35, label="adaptation"),
                           _P(900, -0.35, label="post-adaptation")], ramp_s=0.0)

#: The release's Roemmich ramps last 3 time units, 3 sqrt(L/g)^-1 s (about 9.64 s).
ROEMMICH_RAMP_S = 3.0 / C.time_unit()
_R = dict(ramp_s=ROEMMICH_RAMP_S)
_RR = ROEMMICH_RAMP_S
ROEMMICH_ABRUPT = Protocol([
    _P(120, SLOW, label="baseline"), _P(600 - _RR, FAST, SLOW, "adaptation"),
    _P(300 - _RR, SLOW, label="washout"), _P(600 - _RR, FAST, SLOW, "readaptation"),
], **_R)
ROEMMICH_GRADUAL = Protocol([
    _P(120, SLOW, label="baseline"), _P(0, FAST, SLOW, "adaptation", ramp_s=600.0),
    _P(300 - _RR, SLOW, label="washout"), _P(600 - _RR, FAST, SLOW, "readaptation"),
], **_R)
ROEMMICH_GRADUAL_WASHOUT = Protocol([
    _P(120, SLOW, label="baseline"), _P(600 - _RR, FAST, SLOW, "adaptation"),
    _P(0, SLOW, label="washout", ramp_s=300.0), _P(600 - _RR, FAST, SLOW, "readaptation"),
], **_R)
ROEMMICH_EXTENDED_GRADUAL = Protocol([
    _P(120, SLOW, label="baseline"), _P(600, FAST, SLOW, "adaptation", ramp_s=600.0),
    _P(300 - _RR, SLOW, label="washout"), _P(600 - _RR, FAST, SLOW, "readaptation"),
], **_R)
ROEMMICH_SHORT_ABRUPT = Protocol([
    _P(120, SLOW, label="baseline"), _P(150 - _RR, FAST, SLOW, "adaptation"),
    _P(300 - _RR, SLOW, label="washout"), _P(600 - _RR, FAST, SLOW, "readaptation"),
], **_R)


def safety_split(d: float) -> Protocol:
    """The follow-up's manuscript protocol (Kang, Mitra & Seethapathi; invLocAd's
    matlab/manuscript/README.md): 60 s tied at 1 m/s, then 45 min split, the first 25 s a
    ramp, belt 1 at (1 + d/2) and belt 2 at (1 - d/2) m/s, every speed halved as their
    engine does (``speed_divisor`` 2: the m/s value x 0.5 in units of sqrt(g L)), leg
    length 1 m (their time unit sqrt(1 m / g))."""
    v = lambda x: -0.5 * x  # noqa: E731   (the model's sign: belts move backward)
    return Protocol([_P(60, v(1.0), label="baseline"),
                     _P(2675, v(1 + d / 2), v(1 - d / 2), "adaptation")],
                    ramp_s=25.0, leg_length=1.0)
