"""The periodic exoskeleton (device ``exo_periodic``, paper Fig. 2d): brief propulsive
impulses at fixed times.

Impulses come at the times ``t_k = t_on + (phi_0 + k) T``, ``k = 0, 1, ...``
(``T``: period, ``phi_0``: initial phase as a fraction of the period,
``t_on``: start time), whatever the walker does. Each impulse is an
instantaneous push of the body in parallel to the stance leg (an ankle torque
impulse, "forward forces, or equivalently, ankle torques", Methods): it adds
``m`` to the stance angular speed of whichever leg is in stance at ``t_k``::

    omega(t_k+) = omega(t_k-) + m          (theta continuous)

``m`` is the angular impulse ``int tau dt`` in units of ``M g^0.5 L^1.5``
(= a jump of ``m`` in ``d theta/dt``, units ``sqrt(g/L)``). The device does
the work ``omega m + m^2/2`` (per unit mass), the human pays nothing for it:
the step's metabolic cost keeps pricing only the push-off, heel strike and
swing. The half step handles the impulse as an event, like a belt knot
(:mod:`locad_jax.model.halfstep`). An impulse landing exactly at the instant of
push-off and heel strike (measure zero) is applied to the second half.

The impulse's phase is an extra input of the controller (Methods: "used the
perturbation as an additional input state in the controller"). At the
mid-stance of the odd step (time ``t``; the odd step's stance leg is the
exoskeleton's reference leg), the controller sees when the next impulse
comes, as a phase deviation from its nominal time ``t + tau_n`` (``tau_n``:
nominal lead, about the first half of stance, so nominally the impulse
arrives at the heel strike)::

    e   = (t_next - t - tau_n) / T                          (mod 1)
    f(e) = sin(2 pi e) (1 + cos(2 pi e)) / (4 pi)            (= e near 0; 0, flat, at e = 1/2)
    theta_end += k_theta f(e),   P += k_P f(e)

``f`` is smooth and periodic (no jump where the phase wraps) and vanishes
with zero slope half a period away from the nominal. The even step gets no
phase feedback, nor does any step before the first impulse (the phase is
sensed from the impulses felt). With the gains at 0 the impulse is only a mechanical
perturbation.

Component ``exo_periodic_learned`` (the same parameters, group ``exo_periodic``) wires the
phase into the learner as well (Methods: the perturbation is "an additional input state in
the controller", and the learner tunes ``p = [u_nominal; s_nominal]``): it appends to the
learner's state the phase ``phi = ((t_next - t) / T) mod 1`` at each stride's mid-stance
(the time to the next impulse as a fraction of the period; 0 before the first impulse) and
to its controller the nominal lead, ``c = tau_n / lead_unit`` (starting at
``nominal_lead / lead_unit``), explored with the learner's sigma and moved by its steps;
the controller's ``e`` uses the lead tried, ``lead_unit c_try``. Recorded per stride
(``impulse_lead``): the nominal lead after the stride, ``lead_unit c / T``, as a fraction
of the period.

Recorded per stride (``impulse_phase``): the impulse's time after the
stride's odd-step heel strike ``t_HS`` (the first step transition of the
stride: the reference leg's push-off, the other foot landing) as a fraction
of the stride period ``T_s``, for the impulse within half a stride of it:
``(t_imp - t_HS) / T_s`` in [-0.5, 0.5); NaN where there is none (magnitude 0,
before the start, or a period longer than the stride leaving a gap).
"""

from typing import Annotated, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ....numerics import trig
from ... import constants as C
from ...component import Column, Component, Record
from ...forces import magnitude_active
from ...spec import Spec

_TIME = "time unit sqrt(L/g) (0.311 s)"
#: Shortest period allowed (time units): bounds the impulses a half step can hold.
PERIOD_MIN = 0.5


class PeriodicExoskeleton(NamedTuple):
    """Parameters of the periodic exoskeleton (magnitude 0: none; walker unchanged)."""

    magnitude: Annotated[float, Spec("jump m of the stance angular speed per impulse (angular impulse of the ankle torque)", "sqrt(g/L) (angular impulse M g^0.5 L^1.5)", 0.0, 0.3)] = 0.0
    period: Annotated[float, Spec("time T between impulses", _TIME, PERIOD_MIN, 100.0)] = 3.68
    phase: Annotated[float, Spec("initial phase phi_0: the first impulse is at start_time + phase * period", "fraction of the period", 0.0, 1.0)] = 0.0
    start_time: Annotated[float, Spec("time t_on of the impulse train's origin (no impulse before)", _TIME, lo=0.0)] = 0.0
    phase_gain: Annotated[np.ndarray, Spec("controller gains (k_theta, k_P) on the impulse phase deviation f(e) (odd steps)", "(rad, push-off units) per period", shape=(2,))] = np.zeros(2)
    nominal_lead: Annotated[float, Spec("tau_n: nominal time from the odd step's mid-stance to the impulse (its first half of stance: heel strike); exo_periodic_learned: its initial value", _TIME, 0.0, 10.0)] = 0.92
    lead_unit: Annotated[float, Spec("exo_periodic_learned: time units of the lead per unit of the learner's control c = tau_n / lead_unit (its exploration is lead_unit sigma)", _TIME, 1e-3, 1e3)] = 1.0


class ImpulseTrain(NamedTuple):
    """Stance force of the periodic exoskeleton (see :mod:`locad_jax.model.forces`).

    No torque; an impulse of ``size`` at ``first + k period`` (k >= 0).
    """

    size: jnp.ndarray
    period: jnp.ndarray
    first: jnp.ndarray
    switch_on: jnp.ndarray

    def torque(self, theta):
        return jnp.zeros_like(theta)

    def potential(self, theta):
        return jnp.zeros_like(theta)

    def kinks(self):
        return jnp.zeros((0,), dtype=jnp.asarray(self.first).dtype)

    def next_impulse(self, t):
        """``(time, size)`` of the first impulse strictly after ``t`` (time inf if none)."""
        k = jnp.maximum(jnp.floor((t - self.first) / self.period) + 1.0, 0.0)
        t_k = self.first + k * self.period
        return jnp.where(self.size != 0, t_k, jnp.inf), self.size


def train(dev: PeriodicExoskeleton) -> ImpulseTrain:
    """The device's stance force (the same every step)."""
    dt = jnp.asarray(dev.period)
    return ImpulseTrain(jnp.asarray(dev.magnitude), dt, dev.start_time + dev.phase * dt,
                        jnp.asarray(-jnp.inf, dtype=dt.dtype))


def first_at_or_after(dev: PeriodicExoskeleton, t):
    """Time of the first impulse at or after ``t`` (inf when magnitude is 0)."""
    f = train(dev)
    k = jnp.maximum(jnp.ceil((t - f.first) / f.period), 0.0)
    return jnp.where(f.size != 0, f.first + k * f.period, jnp.inf)


def phase_input(e):
    """``f(e) = sin(2 pi e)(1 + cos(2 pi e)) / (4 pi)``: periodic, ``~ e`` near 0."""
    a = 2.0 * jnp.pi * e
    return trig.sin(a) * (1.0 + trig.cos(a)) / (4.0 * jnp.pi)


def _sensed(dev: PeriodicExoskeleton, t):
    """``(t_next - t, on)``: the time from ``t`` to the next impulse (0 where not on), and
    whether it is sensed: impulses on and one felt already (``t`` at or after the first)."""
    f = train(dev)
    t_next, _ = f.next_impulse(t)
    on = jnp.isfinite(t_next) & (dev.magnitude != 0) & (t >= f.first)
    return jnp.where(on, t_next - t, 0.0), on


def feedback(dev: PeriodicExoskeleton, state, t, step_odd: bool, lead=None):
    """Additive (theta_end, P) change of a step starting at mid-stance time ``t``: (2,)
    (``lead``: the nominal lead tau_n, default ``dev.nominal_lead``)."""
    gain = jnp.asarray(dev.phase_gain)
    if not step_odd:
        return jnp.zeros_like(gain)
    ahead, on = _sensed(dev, t)
    e = (ahead - (dev.nominal_lead if lead is None else lead)) / dev.period
    return gain * jnp.where(on, phase_input(jnp.where(on, e, 0.0)), 0.0)


def phase(dev: PeriodicExoskeleton, t):
    """``((t_next - t) / T) mod 1``: the next impulse's phase seen from time ``t``, 0 before
    the first impulse (or without impulses)."""
    ahead, on = _sensed(dev, t)
    return jnp.where(on, jnp.mod(ahead / dev.period, 1.0), 0.0)


def impulse_phase(dev: PeriodicExoskeleton, t_hs, stride_time):
    """Phase of the impulse within half a stride of the heel strike ``t_hs`` (NaN if none)."""
    t_imp = first_at_or_after(dev, t_hs - 0.5 * stride_time)
    ph = (t_imp - t_hs) / stride_time
    return jnp.where(ph < 0.5, ph, jnp.nan)


def events(dev: PeriodicExoskeleton) -> int:
    """Impulses a half step (at most ``constants.MAX_HALF_STEP`` long) can hold (concrete)."""
    traced = isinstance(dev.period, jax.core.Tracer)
    period = PERIOD_MIN if traced else float(np.min(np.asarray(dev.period)))
    return int(C.MAX_HALF_STEP // period) + 1


def _feedback(state, inputs, params):
    return state, feedback(params.exo_periodic, state, inputs.t, inputs.step_odd)


def _record(state, inputs, params):
    dev = params.exo_periodic
    return state, {"impulse_phase": impulse_phase(dev, inputs.outs.t_end_of_stance[0],
                                                  inputs.t_end - inputs.t_start)}


class Lead(NamedTuple):
    """State of ``exo_periodic_learned``: the nominal lead's control ``c`` and the one tried
    this stride (units of ``lead_unit``)."""

    good: jnp.ndarray
    tried: jnp.ndarray


def _init_lead(params, start):
    dev = params.exo_periodic
    c = jnp.asarray(dev.nominal_lead / dev.lead_unit, jnp.float64)
    return Lead(c, c)


def _tune(state: Lead, inputs, params):
    good = state.good + inputs.step[0]
    tried = good + inputs.explore[0]
    return Lead(good, tried), jnp.reshape(tried, (1,))


def _learned_feedback(state: Lead, inputs, params):
    dev = params.exo_periodic
    return state, feedback(dev, state, inputs.t, inputs.step_odd, dev.lead_unit * state.tried)


def _learner_state(state: Lead, inputs, params):
    return state, jnp.reshape(phase(params.exo_periodic, inputs.t), (1,))


def _learned_record(state: Lead, inputs, params):
    dev = params.exo_periodic
    return state, {**_record(state, inputs, params)[1],
                   "impulse_lead": dev.lead_unit * state.good / dev.period}


_PHASE_RECORD = Record(
    "impulse_phase", (), "fraction of the stride", "the impulse's phase relative to the "
    "stride's first heel strike", (
        Column("impulse_phase", "periodic exoskeleton: the impulse's time after the stride's "
               "first heel strike (end of the odd step's stance, the foot landing on belt 2) as "
               "a fraction of the stride period, for the impulse within half a stride of it, in "
               "[-0.5, 0.5); NaN where there is no impulse"),))

COMPONENT = Component(
    "exo_periodic", "device", params=PeriodicExoskeleton,
    hooks={"stance": lambda state, inputs, params: (state, train(params.exo_periodic)),
           "feedback": _feedback, "record": _record},
    records=(_PHASE_RECORD,),
    events=events, active=magnitude_active,
    doc="brief propulsive impulses at fixed times, their phase a controller input (Fig. 2d)",
)

#: The periodic exoskeleton with its phase in the learner's state and the nominal lead in
#: the controller the learner tunes (Methods: "an additional input state in the controller").
LEARNED = Component(
    "exo_periodic_learned", "device", params=PeriodicExoskeleton, group="exo_periodic",
    hooks={"stance": lambda state, inputs, params: (state, train(params.exo_periodic)),
           "feedback": _learned_feedback, "tune": _tune, "learner_state": _learner_state,
           "record": _learned_record},
    init=_init_lead, learner_states=1, learner_controls=1,
    records=(_PHASE_RECORD, Record(
        "impulse_lead", (), "fraction of the period", "the controller's nominal impulse lead "
        "as the learner tuned it", (
            Column("impulse_lead", "periodic exoskeleton with the lead learned: the nominal "
                   "time from the odd step's mid-stance to the impulse after the stride, as a "
                   "fraction of the impulse period"),))),
    events=events, active=magnitude_active,
    doc="the periodic exoskeleton with its phase in the learner's state and the nominal lead "
        "tuned by the learner (Fig. 2d, Methods)",
)
