"""Pacing: an external cue the walker tracks, e.g. a metronome (paper Fig. 4e).

A pacing component is registered by name (``Config.pacing``) as a
:class:`Pacing`: ``init(params) -> state``, ``command(state, t, p_good,
params) -> dp`` (a change of the controller ``p_good`` (8,), applied after the
learner's and the memory's steps, so that the learner and the memory keep
running on the paced controller), and ``update(state, outs, params) ->
state`` after the stride (``outs``: the stride's
:class:`~locad_jax.walker.StepOut` of (2,) arrays). ``"none"`` (the default)
adds nothing and is not called.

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
from typing import Annotated, Callable, NamedTuple

import jax.numpy as jnp

from .spec import Spec

_T = "time unit sqrt(L/g) (0.311 s)"


class Metronome(NamedTuple):
    """Metronome parameters (gain 0: the walker ignores it)."""

    gain: Annotated[float, Spec("tracking gain: change of the nominal end-of-stance angles per unit of step-timing error, per stride", "rad per time unit sqrt(L/g)", lo=0.0)] = 0.0
    start_time: Annotated[float, Spec("time the metronome starts", _T)] = 0.0
    end_time: Annotated[float, Spec("time the metronome stops", _T, finite=False)] = math.inf
    center_frequency: Annotated[float, Spec("step frequency at the sweep's start and end", "steps per time unit sqrt(L/g)", lo=1e-9)] = 0.543
    depth: Annotated[float, Spec("sweep amplitude as a fraction of center_frequency (negative: the sweep goes down first)", "fraction", -0.9, 0.9)] = 0.1
    cycles: Annotated[float, Spec("sweep cycles between start_time and end_time", "", lo=0.0)] = 1.0


class Pacing(NamedTuple):
    """A registered pacing component (static)."""

    name: str
    init: Callable
    command: Callable
    update: Callable


def beat_frequency(m: Metronome, t):
    """Beat step frequency at time ``t`` (during the metronome's window)."""
    span = jnp.where(jnp.isfinite(m.end_time), m.end_time - m.start_time, 1.0)
    phase = 2.0 * jnp.pi * m.cycles * (t - m.start_time) / jnp.maximum(span, 1e-12)
    return m.center_frequency * (1.0 + m.depth * jnp.sin(phase))


def beating(m: Metronome, t):
    """Whether the metronome beats at time ``t``."""
    return (t >= m.start_time) & (t < m.end_time)


def _command(last_step_time, t, p_good, params):
    m = params.metronome
    err = last_step_time - 1.0 / beat_frequency(m, t)
    on = beating(m, t) & jnp.isfinite(last_step_time)
    d = jnp.where(on, -m.gain * err, 0.0)
    return jnp.zeros_like(p_good).at[0].set(d).at[3].set(d)


METRONOME = Pacing(
    "metronome",
    init=lambda params: jnp.asarray(jnp.nan, jnp.float64),
    command=_command,
    update=lambda state, outs, params: jnp.mean(outs.step_time),
)

#: Registered pacing components ("none" adds nothing).
REGISTRY = {"none": None, "metronome": METRONOME}
