"""Pacing (slot ``pacing``): an external cue the walker tracks, e.g. a metronome (Fig. 4e).

A pacing component's ``command`` hook gives a change of the controller
``p_good`` (8,), applied after the learner's and the memory's steps (so that
the learner and the memory keep running on the paced controller); its
``update`` hook runs after the stride. ``Config.pacing=()`` (the default)
selects none.

The metronome beats at step frequency ``f_b(t) = center_frequency (1 + depth
sin(2 pi cycles (t - start_time) / (end_time - start_time)))`` between
``start_time`` and ``end_time`` (silent otherwise; the sweep starts and ends
at ``center_frequency``). Tracking it, the walker corrects both steps'
nominal end-of-stance angles (``p[0]``, ``p[3]``) in proportion to the last
stride's timing error: ``dp = -gain (T_last - 1 / f_b)`` with ``T_last`` the
mean step time of the last stride (longer steps take longer, so a late step
shortens the next ones).
"""

import math
from typing import Annotated, NamedTuple

import jax.numpy as jnp
from ...numerics import trig
from ..component import Component
from ..spec import Spec

_T = "time unit sqrt(L/g) (0.311 s)"


class Metronome(NamedTuple):
    """Metronome parameters (gain 0: the walker ignores it)."""

    gain: Annotated[float, Spec("tracking gain: change of the nominal end-of-stance angles per unit of step-timing error, per stride", "rad per time unit sqrt(L/g)", lo=0.0)] = 0.0
    start_time: Annotated[float, Spec("time the metronome starts", _T)] = 0.0
    end_time: Annotated[float, Spec("time the metronome stops", _T, finite=False)] = math.inf
    center_frequency: Annotated[float, Spec("step frequency at the sweep's start and end", "steps per time unit sqrt(L/g)", lo=1e-9)] = 0.543
    depth: Annotated[float, Spec("sweep amplitude as a fraction of center_frequency (negative: the sweep goes down first)", "fraction", -0.9, 0.9)] = 0.1
    cycles: Annotated[float, Spec("sweep cycles between start_time and end_time", "", lo=0.0)] = 1.0


def beat_frequency(m: Metronome, t):
    """Beat step frequency at time ``t`` (during the metronome's window)."""
    span = jnp.where(jnp.isfinite(m.end_time), m.end_time - m.start_time, 1.0)
    phase = 2.0 * jnp.pi * m.cycles * (t - m.start_time) / jnp.maximum(span, 1e-12)
    return m.center_frequency * (1.0 + m.depth * trig.sin(phase))


def beating(m: Metronome, t):
    """Whether the metronome beats at time ``t``."""
    return (t >= m.start_time) & (t < m.end_time)


def _command(last_step_time, t, p_good, params):
    m = params.metronome
    err = last_step_time - 1.0 / beat_frequency(m, t)
    on = beating(m, t) & jnp.isfinite(last_step_time)
    d = jnp.where(on, -m.gain * err, 0.0)
    return jnp.zeros_like(p_good).at[0].set(d).at[3].set(d)


def _pace(state, inputs, params):
    return state, _command(state, inputs.t, inputs.p_good, params)


def _update(state, inputs, params):
    return jnp.mean(inputs.outs.step_time), ()


#: The metronome of Fig. 4e; its state is the last stride's mean step time (NaN at first).
METRONOME = Component(
    "metronome", "pacing", params=Metronome,
    hooks={"command": _pace, "update": _update},
    init=lambda params, start: jnp.asarray(jnp.nan, jnp.float64),
    doc="a metronome the walker tracks by correcting its nominal step lengths",
)
