"""An exoskeleton whose assistance depends on step frequency (device ``exo_freq``, paper
Fig. 4e), with an optional action-to-device delay (Supp. Fig. 7).

Like the state-dependent exoskeleton (:mod:`locad_jax.model.components.devices.exoskeleton`)
it applies a torque triangle in the leg angle (start angle ``q``, half-width
``w``, from time ``t_on``), but its peak torque depends on the step
frequency::

    a(f) = magnitude * exp(-(f - target_frequency)^2 / (2 width^2))

Step frequency ``f`` is in steps per time unit sqrt(L/g) (the walker's nominal
gait at speed 0.35 has ``theta_e = 0.328``, ``f = 0.543``); at a fixed
treadmill speed a step's length sets its frequency, so ``a`` peaked at a
frequency away from the walker's moves the energy optimum toward it.

What the device senses is ``sense``:

* ``sense = 1`` (the default): the **measured duration** of earlier steps, as
  real step-frequency exoskeletons time them (the paper: assistance "based on
  the participant's previous walking step"). Step ``j`` lasts from its
  mid-stance to the next, ``T_j = t_{j+1} - t_j``, and ``f_j = 1 / T_j``;
  ``delay`` d (steps, in [0, 4]) reads ``f_{k-d}`` for step ``k``. A
  duration is known only once its step has ended, so delay 0 (the current
  step) is the ideal device of the paper's "no delay" condition: it reads the
  current step's frequency from its commanded length, as ``sense = 0`` does.
  Fractional delays interpolate the frequencies of the whole steps around them.
  Step durations are not among the learner's regressors (its mid-stance state
  holds the previous step's second-half time only inside ``v_sw``).
* ``sense = 0``: the step **length** turned into a frequency through the
  assumed treadmill speed ``speed``, ``f = speed / (2 sin theta_ref)``, where
  ``theta_ref`` is the end-of-stance angle of step ``k - delay`` (interpolated
  in angle). At delay 1 that angle is in the learner's state (the swing-foot
  speed ``v_sw = D/T2 + v_belt`` carries the previous step's length ``D``).
  The device before version 0.4.

The state holds the last four steps' end-of-stance angles (rad), the last
four steps' durations (time units) and the current step's start time, newest
first, starting at the default controller's gait at speed ``speed``.
"""

from typing import Annotated, NamedTuple

import jax.numpy as jnp

from ....numerics import trig
from ...component import Component
from ...forces import magnitude_active
from ...spec import Spec
from .exoskeleton import Triangle, one_event

#: Steps of history the state keeps (the largest delay).
MAX_DELAY = 4


class FrequencyExoskeleton(NamedTuple):
    """Parameters of the step-frequency-dependent exoskeleton (magnitude 0: none)."""

    magnitude: Annotated[float, Spec("peak torque a at the target frequency (negative resists)", "M g L (body weight x leg length)")] = 0.0
    target_frequency: Annotated[float, Spec("step frequency f* of the largest assistance", "steps per time unit sqrt(L/g) (1/0.311 s)", lo=1e-9)] = 0.543
    width: Annotated[float, Spec("standard deviation of the Gaussian tuning of the assistance in step frequency", "steps per time unit sqrt(L/g)", lo=1e-9)] = 0.05
    speed: Annotated[float, Spec("treadmill speed the device assumes to turn step length into step frequency", "sqrt(g L)", lo=1e-9)] = 0.35
    half_width: Annotated[float, Spec("half-width w of the torque triangle", "rad", lo=1e-9)] = 0.1
    start_angle: Annotated[float, Spec("leg angle q where the torque starts to rise", "rad")] = 0.1
    start_time: Annotated[float, Spec("time t_on from which the torque acts", "time unit sqrt(L/g) (0.311 s)")] = 0.0
    delay: Annotated[float, Spec("steps between the step whose frequency sets the assistance and the step it acts on (interpolated between whole steps)", "steps", 0.0, 4.0)] = 0.0
    sense: Annotated[float, Spec("what the device senses: 1 the measured duration of earlier steps (as real devices do), 0 the step length at the assumed speed (the device before version 0.4)", "0/1", 0.0, 1.0)] = 1.0


class FrequencyState(NamedTuple):
    """The device's memory of the last steps, newest first.

    Attributes:
      angles: (4,) end-of-stance angles of steps k-1 ... k-4 (rad).
      durations: (4,) durations of steps k-2 ... k-5 (time units; step k-1's is
        ``t_k - last_start``).
      last_start: () start time of step k-1.
    """

    angles: jnp.ndarray
    durations: jnp.ndarray
    last_start: jnp.ndarray


def step_frequency(dev: FrequencyExoskeleton, theta_end):
    """Step frequency the device senses from an end-of-stance angle (rad)."""
    return dev.speed / (2.0 * trig.sin(jnp.maximum(theta_end, 1e-6)))


def assistance(dev: FrequencyExoskeleton, f):
    """Peak torque at step frequency ``f``."""
    return dev.magnitude * jnp.exp(-0.5 * ((f - dev.target_frequency) / dev.width) ** 2)


def _interpolate(seq, delay):
    """``seq[delay]`` with linear interpolation between whole steps; seq is (5,)."""
    d = jnp.clip(delay, 0.0, float(MAX_DELAY))
    k = jnp.clip(jnp.floor(d), 0, MAX_DELAY - 1).astype(jnp.int32)
    frac = d - k
    return (1.0 - frac) * seq[k] + frac * seq[k + 1]


def reference_angle(dev: FrequencyExoskeleton, history, theta_end):
    """End-of-stance angle the length-sensing device reads: ``[theta_e[k], history...]`` at ``delay``."""
    seq = jnp.concatenate([jnp.reshape(theta_end, (1,)), jnp.reshape(history, (MAX_DELAY,))])
    return _interpolate(seq, dev.delay)


def sensed_frequency(dev: FrequencyExoskeleton, state: FrequencyState, theta_end, t):
    """Step frequency the device reads at the start ``t`` of a step commanding ``theta_end``."""
    by_length = step_frequency(dev, reference_angle(dev, state.angles, theta_end))
    durations = update(state, theta_end, t).durations   # steps k-1 ... k-4
    seq = jnp.concatenate([jnp.reshape(step_frequency(dev, theta_end), (1,)),
                           1.0 / jnp.maximum(durations, 1e-6)])
    return jnp.where(dev.sense > 0.5, _interpolate(seq, dev.delay), by_length)


def stance(dev: FrequencyExoskeleton, state: FrequencyState, theta_end, t) -> Triangle:
    f = sensed_frequency(dev, state, theta_end, t)
    return Triangle(assistance(dev, f), dev.half_width, dev.start_angle, dev.start_time)


def update(state: FrequencyState, theta_end, t) -> FrequencyState:
    """The state after step k (end-of-stance angle ``theta_end``, start time ``t``)."""
    shift = lambda new, old: jnp.concatenate([jnp.reshape(new, (1,)), old[:-1]])
    return FrequencyState(shift(theta_end, state.angles),
                          shift(t - state.last_start, state.durations), jnp.asarray(t))


def init(dev: FrequencyExoskeleton, p_default) -> FrequencyState:
    """Before the first step: the default controller's gait at the assumed speed."""
    duration = 1.0 / step_frequency(dev, p_default[0])
    return FrequencyState(jnp.full((MAX_DELAY,), p_default[0]), jnp.full((MAX_DELAY,), duration),
                          -duration)


def _stance(state, inputs, params):
    dev = params.exo_freq
    return update(state, inputs.theta_end, inputs.t), stance(dev, state, inputs.theta_end, inputs.t)


COMPONENT = Component(
    "exo_freq", "device", params=FrequencyExoskeleton,
    hooks={"stance": _stance},
    init=lambda params, start: init(params.exo_freq, start.p_default),
    events=one_event, active=magnitude_active,
    doc="an exoskeleton whose assistance depends on the sensed step frequency (Fig. 4e)",
)
