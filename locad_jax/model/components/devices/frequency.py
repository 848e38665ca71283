"""An exoskeleton whose assistance depends on step frequency (device ``exo_freq``, paper
Fig. 4e), with an optional action-to-device delay (Supp. Fig. 7).

Like the state-dependent exoskeleton (:mod:`locad_jax.model.components.devices.exoskeleton`)
it applies a torque triangle in the leg angle (start angle ``q``, half-width
``w``, from time ``t_on``), but its peak torque depends on the step
frequency::

    a(f) = magnitude * exp(-(f - target_frequency)^2 / (2 width^2))

The device senses the step frequency from the step length at the treadmill
speed ``speed``: ``f = speed / (2 sin theta_ref)`` (steps per time unit
sqrt(L/g); the walker's nominal gait at speed 0.35 has ``theta_e = 0.328``,
``f = 0.543``). At a fixed treadmill speed a step's length sets its frequency,
so ``a`` peaked at a frequency away from the walker's moves the energy
optimum toward it.

``theta_ref`` is the end-of-stance angle of the step the device reads:
``delay`` (steps, in [0, 4]) interpolates over the current step ``k`` and the
four before it (``theta_e[k]``, ``theta_e[k-1]``, ..., ``theta_e[k-4]``); 0
(the default) is the current step (no delay), 1 the previous step (the
release's delay of one step), 2 the previous stride's step on the same leg,
4 two strides back. Its state is the last four steps' end-of-stance angles
(rad), newest first, starting at the default controller's.
"""

from typing import Annotated, NamedTuple

import jax.numpy as jnp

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


def step_frequency(dev: FrequencyExoskeleton, theta_end):
    """Step frequency the device senses from an end-of-stance angle (rad)."""
    return dev.speed / (2.0 * jnp.sin(jnp.maximum(theta_end, 1e-6)))


def assistance(dev: FrequencyExoskeleton, f):
    """Peak torque at step frequency ``f``."""
    return dev.magnitude * jnp.exp(-0.5 * ((f - dev.target_frequency) / dev.width) ** 2)


def reference_angle(dev: FrequencyExoskeleton, history, theta_end):
    """End-of-stance angle the device reads: ``[theta_e[k], history...]`` at ``delay``."""
    seq = jnp.concatenate([jnp.reshape(theta_end, (1,)), jnp.reshape(history, (MAX_DELAY,))])
    d = jnp.clip(dev.delay, 0.0, float(MAX_DELAY))
    k = jnp.clip(jnp.floor(d), 0, MAX_DELAY - 1).astype(jnp.int32)
    frac = d - k
    return (1.0 - frac) * seq[k] + frac * seq[k + 1]


def stance(dev: FrequencyExoskeleton, history, theta_end) -> Triangle:
    f = step_frequency(dev, reference_angle(dev, history, theta_end))
    return Triangle(assistance(dev, f), dev.half_width, dev.start_angle, dev.start_time)


def update(dev: FrequencyExoskeleton, history, theta_end):
    return jnp.concatenate([jnp.reshape(theta_end, (1,)), jnp.reshape(history, (MAX_DELAY,))[:-1]])


def _stance(history, inputs, params):
    dev = params.exo_freq
    return update(dev, history, inputs.theta_end), stance(dev, history, inputs.theta_end)


COMPONENT = Component(
    "exo_freq", "device", params=FrequencyExoskeleton,
    hooks={"stance": _stance},
    init=lambda params, start: jnp.full((MAX_DELAY,), start.p_default[0]),
    events=one_event, active=magnitude_active,
    doc="an exoskeleton whose assistance depends on the sensed step frequency (Fig. 4e)",
)
